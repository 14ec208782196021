"""Track model of the in-plane vehicle (trackjax/vehicles/track.py): loop length and its
gradient, tension, pad contact and gap, the shoe-pitch filter, and the road-wheel
stations (trackjax/vehicles/stations.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.road import wheel_inputs
from trackjax.vehicles import track as trk
from trackjax.vehicles.inplane import inplane_inputs, inplane_preset
from trackjax.vehicles.stations import check_stations, station_offsets

DT = 1e-3


def test_track_pieces():
    tr = inplane_preset("han2017_vehicle").track
    x = jnp.asarray([1.95, 1.17, 0.39, -0.39, -1.17, -1.95])
    f = jnp.asarray([0.08, 0.095, 0.07, 0.09, 0.1, 0.085])
    length, grad = trk.loop_length_gradient(tr, x, f)
    np.testing.assert_allclose(grad, jax.grad(lambda ff: trk.loop_length(tr, x, ff))(f),
                               rtol=1e-12)
    assert float(trk.static_tension(tr)) == pytest.approx(6.2e6 * 2.0e-3)
    assert 0.0 < float(trk.tension(tr, -0.2, 0.0)) < 1.0  # slack: softplus keeps T > 0
    const = trk.constant_tension(tr)
    assert float(trk.tension(const, 0.05, 3.0)) == pytest.approx(39e3, rel=1e-12)
    # the shoe-pitch filter removes a wavelength equal to its window, keeps a constant
    dx = 0.01
    xs = dx * np.arange(2001)
    z = 0.02 * np.sin(2 * np.pi * xs / 0.15) + 0.01
    zf = trk.filter_profile(jnp.asarray(z), dx, 0.14)  # window 15 samples = 0.15 m
    np.testing.assert_allclose(zf[20:-20], 0.01, atol=1e-12)
    p = inplane_preset("han2017_vehicle")
    z = jnp.asarray(0.03 * np.sin(2 * np.pi * xs / 0.9) + 0.01 * np.sin(2 * np.pi * xs / 0.1))
    u = inplane_inputs(p, z, dx, 8.0, DT, 100)
    assert u.q.shape == (201, 6)
    zf = trk.filter_profile(z, dx, 0.15)
    ref = wheel_inputs(zf, dx, 8.0, DT, 100, offsets=tuple(1.95 - np.asarray(p.stations)))
    np.testing.assert_allclose(u.q, ref.q, rtol=1e-12)
    cp = p.contact
    assert float(trk.contact_force(cp, -0.05, -1.0)) == pytest.approx(0.0, abs=1e-12)  # lift-off
    assert float(trk.track_gap(cp, -0.01)) == pytest.approx(0.01, rel=1e-9)


def test_validation_names_the_field():
    tr = inplane_preset("han2017_vehicle").track
    for path, value in (("tension_pressure", -1.0), ("tensioner_area", 0.0),
                        ("tension_width", 0.0), ("span_mass", 0.0), ("span_damping", -1.0)):
        with pytest.raises(ValueError, match=f"track.{path}"):
            trk.TrackParams(**{**{k: getattr(tr, k) for k in tr.__dataclass_fields__},
                               path: value})
    with pytest.raises(ValueError, match="contact.pad_stiffness"):
        trk.ContactParams(pad_stiffness=0.0, pad_damping=1.0)
    # per-station pad arrays validate elementwise
    trk.ContactParams(pad_stiffness=jnp.full(6, 1e6), pad_damping=jnp.full(6, 1e3))
    with pytest.raises(ValueError, match="contact.pad_damping"):
        trk.ContactParams(pad_stiffness=jnp.full(6, 1e6),
                          pad_damping=jnp.asarray([1e3, 1e3, -1.0, 1e3, 1e3, 1e3]))


def test_stations_order_and_offsets():
    check_stations(np.array([1.0, 0.2, -1.3]))
    assert station_offsets(np.array([1.0, 0.2, -1.3])) == pytest.approx((0.0, 0.8, 2.3))
    with pytest.raises(ValueError, match=r"stations out of order: stations\[2\] = 0.5 m is not "
                                         r"behind stations\[1\] = 0.2 m.*strictly decreasing"):
        check_stations(np.array([1.0, 0.2, 0.5]))
    for bad in (np.array([1.0]), np.array([[1.0, 0.0]]), np.array([1.0, np.nan])):
        with pytest.raises(ValueError, match="allowed: 1-D, >= 2 finite values"):
            check_stations(bad)
