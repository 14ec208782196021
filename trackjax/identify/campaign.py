"""Calibration campaigns: one model fitted jointly to several rig records.

A :class:`Campaign` is itself a rig (trackjax.protocols.Rig): it holds one rig per
record (same class, same effects; each may carry its own start values, e.g. the gas charge
declared in the record's file name) and predicts the concatenation of the records'
channels. Parameters are **shared** unless named in ``per_record``: a per-record name
``p0`` becomes ``p0@0``, ``p0@1``, ... (one per record), everything else is one value for
the campaign (rod area, valve law, sensor delay, mount compliance ...). A single record is
a campaign of one.

Priors: ``priors[i]`` = {name: (mean, sd)} for record i's per-record parameters (the
declared charge with a relative width, e.g. 0.1 = 10 %, on log p0; params.py and fit.py
"Priors"), ``shared_priors`` = {name: (mean, sd)} for shared ones. Why a campaign
identifies what one record cannot: on one record only p0 A_rod is identifiable (the gas
force at the dyno's strokes), so p0 and A_rod are a singular pair; with K records whose
charges are declared (priors on p0@i) and A_rod shared, the K products p0_i A_rod pin A_rod
to within the priors' width / sqrt(K). A lag and a series spring, collinear on one
sinusoid, separate when the records span several frequencies (speed settings) and share
the same rig delay and compliance.

Weights (:func:`record_weights`): record i's samples carry 1/var(measured_i), so the cost
is the sum over records of their squared NRMSE (records of different force levels count
alike; a record with more samples counts more, as it carries more cycles).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from trackjax.identify.params import ParamSpec

__all__ = ["Campaign", "record_weights", "record_slices", "split_name"]

SEP = "@"


def split_name(name: str) -> tuple[str, int | None]:
    """'p0@2' -> ('p0', 2); 'a_rod' -> ('a_rod', None)."""
    if SEP in name:
        base, i = name.rsplit(SEP, 1)
        return base, int(i)
    return name, None


def record_slices(sizes) -> list[slice]:
    """Slices of each record's rows in the concatenated vector."""
    edges = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def record_weights(measured: list) -> np.ndarray:
    """Concatenated per-sample weights 1/var(measured_i) (see the module doc)."""
    out = []
    for m in measured:
        m = np.asarray(m, float)
        var = float(np.var(m[np.isfinite(m)]))
        if not var > 0:
            raise ValueError("a record's measured channel is constant; allowed: a record "
                             "with variation (var > 0)")
        out.append(np.full(m.size, 1.0 / var))
    return np.concatenate(out)


class Campaign:
    """Joint rig over several records (module doc). rigs: one rig per record (same class
    and effects); per_record: base names of the per-record parameters; priors: per record
    {name: (mean, sd)}; shared_priors: {name: (mean, sd)}; sources: record names."""

    def __init__(self, rigs, per_record=(), priors=None, shared_priors=None, sources=None):
        rigs = list(rigs)
        if not rigs:
            raise ValueError("rigs is empty; allowed: at least one rig (one per record)")
        kinds = {type(r).__name__ for r in rigs}
        effs = {tuple(r.effects) for r in rigs}
        if len(kinds) > 1 or len(effs) > 1:
            raise ValueError(f"rigs differ in class {sorted(kinds)} or effects {sorted(effs)}; "
                             "allowed: one class and one effect set for the campaign")
        self.rigs = rigs
        self.per_record = tuple(dict.fromkeys(per_record))
        for nm in self.per_record:
            if SEP in nm:
                raise ValueError(f"per_record name {nm!r} contains {SEP!r}")
        self.priors = [dict(p) for p in (priors or [{} for _ in rigs])]
        if len(self.priors) != len(rigs):
            raise ValueError(f"priors has {len(self.priors)} entries; allowed: one per record "
                             f"({len(rigs)})")
        self.shared_priors = dict(shared_priors or {})
        self.sources = list(sources) if sources is not None else [f"record {i}"
                                                                   for i in range(len(rigs))]

    # -- Rig protocol
    @property
    def effects(self) -> tuple[str, ...]:
        return tuple(self.rigs[0].effects)

    @property
    def n_records(self) -> int:
        return len(self.rigs)

    def _new(self, rigs) -> Campaign:
        return Campaign(rigs, self.per_record, self.priors, self.shared_priors, self.sources)

    def with_effect(self, name: str) -> Campaign:
        """The campaign with one more effect on every record's rig."""
        return self._new([r.with_effect(name) for r in self.rigs])

    def with_discovered(self, term) -> Campaign:
        """Every record's rig with the discovered term (coefficients shared)."""
        return self._new([r.with_discovered(term) for r in self.rigs])

    def without_effect(self, name: str, base_rigs) -> Campaign:
        """The campaign rebuilt from ``base_rigs`` with every current effect but ``name``."""
        rigs = []
        for r0, r in zip(base_rigs, self.rigs, strict=True):
            out = r0
            for e in r.effects:
                if e != name and e not in r0.effects:
                    out = out.with_effect(e)
            term = getattr(r, "discovered", None)
            if term is not None and name != "discovered":
                out = out.with_discovered(term)
            rigs.append(out)
        return self._new(rigs)

    def check_data(self, data) -> None:
        if not isinstance(data, (tuple, list)) or len(data) != self.n_records:
            raise ValueError(f"data: a tuple of {self.n_records} records' data expected")
        for r, d in zip(self.rigs, data, strict=True):
            r.check_data(d)

    def param_spec(self, data=None) -> dict[str, ParamSpec]:
        """Shared specs (from record 0), then ``name@i`` for each per-record name."""
        data = data if data is not None else [None] * self.n_records
        specs = [r.param_spec(d) for r, d in zip(self.rigs, data, strict=True)]
        out = {}
        for nm, s in specs[0].items():
            if nm not in self.per_record:
                if nm in self.shared_priors:
                    mu, sd = self.shared_priors[nm]
                    s = dataclasses.replace(s, prior_mean=float(mu), prior_sd=float(sd))
                out[nm] = s
        for i, sp in enumerate(specs):
            for nm in self.per_record:
                if nm in sp:
                    s = sp[nm]
                    if nm in self.priors[i]:
                        mu, sd = self.priors[i][nm]
                        s = dataclasses.replace(s, prior_mean=float(mu), prior_sd=float(sd))
                    out[f"{nm}{SEP}{i}"] = s
        return out

    def initial_theta(self, data=None) -> dict[str, float]:
        return {k: s.value for k, s in self.param_spec(data).items()}

    def record_theta(self, theta: dict, i: int) -> dict:
        """Record i's parameter dict (shared values + its own per-record ones)."""
        out = {k: v for k, v in theta.items() if SEP not in k}
        for k, v in theta.items():
            base, j = split_name(k)
            if j == i:
                out[base] = v
        return out

    def predict(self, theta: dict, data) -> jax.Array:
        """Concatenated predictions of the records."""
        return jnp.concatenate([jnp.asarray(r.predict(self.record_theta(theta, i), d))
                                for i, (r, d) in enumerate(zip(self.rigs, data, strict=True))])

    def sub(self, idx) -> Campaign:
        """The campaign of the records ``idx`` (per-record parameters renumbered)."""
        idx = list(idx)
        return Campaign([self.rigs[i] for i in idx], self.per_record,
                        [self.priors[i] for i in idx], self.shared_priors,
                        [self.sources[i] for i in idx])
