"""MAP priors of fit_least_squares and the campaign rig (identify/campaign.py) on a model
whose answer is known by hand: y = p A x, where one record determines only the product
p A, and K records with declared p_i (priors of relative width w) determine A to about
w / sqrt(K) (the mean of K independent log-normal pieces of information)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.identify.campaign import Campaign, record_weights, split_name
from trackjax.identify.fit import fit_least_squares
from trackjax.identify.params import ParamSpec

jax.config.update("jax_enable_x64", True)

A_TRUE = 2.0e-4


class ProductRig:
    """y = p A x + c v (a gas force on an unknown area, a viscous term): the Rig protocol."""

    def __init__(self, p_start=8e5, effects=()):
        self.p_start, self.effects = p_start, tuple(effects)

    def param_spec(self, data=None):
        return {"p": ParamSpec(self.p_start, "log", unit="Pa"),
                "A": ParamSpec(1.27e-4, "logit", 2e-5, 1e-3, unit="m^2"),
                "c": ParamSpec(100.0, "log", unit="N s/m")}

    def predict(self, theta, data):
        x, v = data
        return theta["p"] * theta["A"] * x + theta["c"] * v

    def with_effect(self, name):
        return ProductRig(self.p_start, self.effects + (name,))

    def check_data(self, data):
        pass


def _data(p, seed, n=400):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)
    x = 1.0 + 0.02 * np.sin(2 * np.pi * 1.3 * t + seed)
    v = np.gradient(x, t)
    y = p * A_TRUE * x + 150.0 * v + 2.0 * rng.standard_normal(n)
    return (jnp.asarray(x), jnp.asarray(v)), y


def test_one_record_determines_only_the_product():
    """No prior: the data Jacobian has the null direction (p up, A down); both named
    singular and unidentifiable, the product p A recovered to 1 %."""
    rig = ProductRig()
    data, y = _data(8e5, 0)
    f = fit_least_squares(rig.predict, data, y, rig.param_spec(), np.arange(y.size),
                          n_starts=1)
    assert {"p", "A"} <= set(f.singular) and not f.identifiable
    assert f.theta["p"] * f.theta["A"] == pytest.approx(8e5 * A_TRUE, rel=0.01)
    assert f.theta["c"] == pytest.approx(150.0, rel=0.05)


def test_declared_prior_identifies_the_area_with_the_prior_width():
    """A prior p ~ logN(8e5, 5 %) makes A identifiable, with stderr_eff(A)/A about the
    prior width (the data fix p A far better than 5 %), interval inside the bounds."""
    data, y = _data(8e5, 1)
    spec = ProductRig().param_spec()
    spec["p"] = ParamSpec(8e5, "log", prior_mean=8e5, prior_sd=0.05, unit="Pa")
    f = fit_least_squares(ProductRig().predict, data, y, spec, np.arange(y.size), n_starts=1)
    assert f.identifiable and not f.singular
    assert f.theta["A"] == pytest.approx(A_TRUE, rel=0.15)
    rel = f.stderr_eff["A"] / f.theta["A"]
    assert 0.04 < rel < 0.065
    lo, hi = f.interval["A"]
    assert 2e-5 < lo < f.theta["A"] < hi < 1e-3
    # the cost carries the prior rows, rss_train the data only
    assert f.cost >= 0.5 * f.rss_train and f.n_prior == 1 and f.prior_scale > 0


def test_campaign_shares_the_area_and_separates_the_charges():
    """Three records (declared charges 3.5 / 8 / 11 bar, priors 10 %), A shared, p per
    record: A within 3 sigma of the truth, its relative stderr close to 0.1/sqrt(3)
    (not the single record's unidentifiable), one p per record."""
    charges = (3.5e5, 8e5, 1.1e6)
    datas, ys = zip(*[_data(p, 10 + i) for i, p in enumerate(charges)], strict=True)
    camp = Campaign([ProductRig(p) for p in charges], per_record=("p",),
                    priors=[{"p": (p, 0.1)} for p in charges])
    spec = camp.param_spec(datas)
    assert set(spec) == {"A", "c", "p@0", "p@1", "p@2"} and spec["p@1"].prior_sd == 0.1
    y = np.concatenate(ys)
    f = fit_least_squares(camp.predict, tuple(datas), y, spec, np.arange(y.size),
                          weights=record_weights(ys), n_starts=1)
    assert f.identifiable
    rel = f.stderr_eff["A"] / f.theta["A"]
    assert rel == pytest.approx(0.1 / math.sqrt(3), rel=0.25)
    assert abs(f.theta["A"] - A_TRUE) < 3 * f.stderr_eff["A"]
    for i, p in enumerate(charges):
        assert camp.record_theta(f.theta, i)["p"] * f.theta["A"] == pytest.approx(
            p * A_TRUE, rel=0.01)
    assert split_name("p@2") == ("p", 2) and split_name("A") == ("A", None)


def test_campaign_refuses_mixed_rigs_and_bad_priors():
    with pytest.raises(ValueError, match="one class and one effect set"):
        Campaign([ProductRig(), ProductRig().with_effect("x")])
    with pytest.raises(ValueError, match="one per record"):
        Campaign([ProductRig()], priors=[{}, {}])
    with pytest.raises(ValueError, match="prior_sd"):
        ParamSpec(1.0, "log", prior_mean=1.0, prior_sd=-0.1)
    with pytest.raises(ValueError, match="both given"):
        ParamSpec(1.0, "log", prior_mean=1.0)
