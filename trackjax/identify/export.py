"""Back into design: a calibration as a preset file (TOML) for the vehicles and studies.

``export_calibration(path, rig, theta, names, cov, meta)`` writes a calibrated strut rig
(trackjax.identify.rig GasDamperRig / HanUnitRig: base parameters, effects, a discovered
term if the rig carries one) with the covariance of its fitted parameters;
``load_calibration(path)`` reads it back as a :class:`Calibration`; ``sample_parameters``
draws parameter sets from that covariance, for propagating the calibration's uncertainty
into vehicle metrics (scripts/calibrated_design.py, docs/calibrated_design.md).

File layout (every value SI; written by the small TOML writer ``dumps_toml`` below, read by
``tomllib``; the write is atomic, trackjax._io.write_text, and the text is re-read and
compared before it replaces the file)::

    format = "trackjax.calibration"          version = 1
    [calibration]      rig_class, effects (on in the rig), quasi_static (effects a
                       force(s, v) strut carries), dropped = {effect: why} (sensor delay
                       and the dynamic effects, which rig.quasi_static_force leaves out)
    [calibration.rig]  rig.to_config() (class, effects, constructor arguments, the
                       discovered term's dict); trackjax.identify.rig.rig_from_config
                       rebuilds the rig
    [calibration.meta] sources, NRMSE, stroke_ref_m / stroke_range_m (the record's mean
                       and range of the stroke [m]) ... (whatever the caller gives)
    [parameters]       name = value, every parameter of rig.param_spec() [SI]
    [covariance]       names = [fitted parameters], matrix = k rows of k values [SI^2]

Sampling (``sample_parameters``). The covariance is that of the fitted values theta (the
delta method of trackjax.identify.fit: cov_theta = G cov_u G, G = diag(dtheta/du)); draws
are made in the fit's unconstrained variables u of each ParamSpec (params.py: log for
positive parameters, logit for bounded ones, none for free-sign ones)::

    u_hat = u(theta_hat),  cov_u = G^-1 cov_theta G^-1,  u ~ N(u_hat, cov_u),  theta = theta(u)

so a positive parameter is log-normal and a bounded one stays strictly inside its bounds
(logit-normal); to first order (small relative spread) the draws have mean theta_hat and
covariance cov_theta. A parameter whose spread in u exceeds ``max_sd_u`` (for a "none"
parameter: ``max_sd_u`` of its ParamSpec scale), e.g. a log parameter run off towards 0
with a standard error many times its value (a valve's high-speed slope at chi -> 0), is
not identified by the fit, and the linearisation is meaningless for it:
``sample_parameters`` refuses it (ValueError naming it) unless it is in ``hold``; held
parameters stay at their fitted values and the others are drawn from the conditional
Gaussian given them (Schur complement cov_rr - cov_rh cov_hh^+ cov_hr), since a direction
the data do not see carries no force and so no real spread of its partners along it
(``unidentified(cal)`` lists the candidates). Eigenvalues of cov_u below 0 by rounding
(the file's covariance is checked positive semi-definite on its correlation scale, to
-1e-10 of the largest eigenvalue) count as 0.

Into the vehicles: ``Calibration.strut`` gives the quarter car's
trackjax.hydraulics.calibrated.CalibratedDamperStrut (coil spring + calibrated damper);
``calibrated_quarter_car`` loads a file into a quarter-car preset; ``unit_overrides``
maps a calibrated seed-001 unit (HanUnitRig) onto the fields of the vehicles' HPSUnit
(trackjax.hydraulics.strut) as {parameter path: value} for
``inplane_preset(..., overrides=...)``, listing what is carried and what is not (see its
doc for the mapping of each parameter).
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from trackjax._io import json_ready, write_text
from trackjax.hydraulics.calibrated import CalibratedDamperStrut, calibrated_strut
from trackjax.hydraulics.strut import HPSUnit
from trackjax.identify import rig as rigs
from trackjax.identify.fit import from_unconstrained, to_unconstrained
from trackjax.vehicles.quarter_car import quarter_car_preset

__all__ = ["Calibration", "export_calibration", "load_calibration", "sample_parameters",
           "unidentified", "stack_parameters", "unit_overrides", "calibrated_quarter_car",
           "record_ranges", "dumps_toml", "DROPPED_EFFECTS", "FORMAT", "VERSION", "MAX_SD_U"]

FORMAT = "trackjax.calibration"
VERSION = 1
MAX_SD_U = 3.0
"""Largest standard deviation of a sampled parameter in its unconstrained variable (a factor
e^3 = 20 per sigma for a log parameter); beyond it sample_parameters asks for ``hold``."""
PSD_TOL = 1e-10  # eigenvalues of D^-1 C D^-1 (D = sd) >= -PSD_TOL x the largest (rounding)
SYM_TOL = 1e-8  # |C - C^T| <= SYM_TOL sd_i sd_j

DROPPED_EFFECTS = {
    "sensor_delay": "a lag between the record's channels, not a property of the strut",
    "oil_compressibility": "a compliance state in series with the restriction: a force(s, v) "
                           "strut has no state (its quasi-static limit, the base law, is kept)",
    "series_compliance": "a mount spring in series with the damper, a state (its quasi-static "
                         "limit, the base law, is kept)",
    "gas_heat_transfer": "the gas temperature is a state (the gas law is polytropic with the "
                         "rig's fixed n)",
    "gas_temperature": "needs the measured temperature history (the gas is at T0)",
    "fluid_inertia": "F = m a needs the stroke acceleration",
    "dahl_friction": "the presliding (bristle) state is dropped; its steady curve is kept",
    "breakaway_friction": "the presliding (bristle) state is dropped; its steady curve is kept",
}
"""Why each effect of trackjax.identify.rig.DYNAMIC_EFFECTS (the ones whose dynamic part
rig.quasi_static_force leaves out) is not (or only in part) in a force(s, v) strut. The
file's [calibration] dropped table names those the calibrated rig has on."""


# ----------------------------------------------------------------------------- TOML writer
def _key(k) -> str:
    k = str(k)
    if k and all(c.isascii() and (c.isalnum() or c in "_-") for c in k):
        return k
    return _string(k)


def _string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v, where: str, indent: str | None = "") -> str:
    """TOML text of one value; ``indent`` None: single-line (inside inline tables)."""
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"{where} = {x!r}; allowed: finite numbers (no NaN or inf is "
                             "written)")
        return repr(x)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, list | tuple):
        inner = None if indent is None else indent + "  "
        items = [_value(x, f"{where}[{i}]", inner) for i, x in enumerate(v)]
        if inner is not None and v and all(isinstance(x, list | tuple) for x in v):
            return "[\n" + "".join(f"{inner}{x},\n" for x in items) + f"{indent}]"
        return "[" + ", ".join(items) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x, f'{where}.{k}', None)}"
                               for k, x in v.items()) + "}"
    if v is None:
        raise ValueError(f"{where} = None; allowed: a TOML value (str, bool, int, finite float, "
                         "list, table): leave the entry out instead")
    if hasattr(v, "shape") and hasattr(v, "dtype"):  # a jax array
        return _value(np.asarray(v), where, indent)
    raise ValueError(f"{where}: {type(v).__name__} is not a TOML value; allowed: str, bool, "
                     "int, finite float, list, table")


def _table(lines: list[str], path: list[str], d: dict) -> None:
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
    tables = {k: v for k, v in d.items() if isinstance(v, dict)}
    where = ".".join(path)
    if path and (scalars or not tables):
        lines.append(f"[{'.'.join(_key(p) for p in path)}]")
    for k, v in scalars.items():
        lines.append(f"{_key(k)} = {_value(v, f'{where}.{k}' if where else str(k))}")
    for k, v in tables.items():
        lines.append("")
        _table(lines, [*path, str(k)], v)


def dumps_toml(doc: dict, header: str = "") -> str:
    """``doc`` (nested dicts of str, bool, int, finite float, lists, dicts) as TOML text:
    scalars of a table first, then its sub-tables as [a.b] headers; lists of lists one row
    per line; dicts inside lists as inline tables. ``header``: comment lines put on top.
    ValueError names the key of a value TOML cannot hold (None, NaN, inf, objects)."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    _table(lines, [], doc)
    return "\n".join(lines).strip("\n") + "\n"


# ----------------------------------------------------------------------------- calibration
@dataclasses.dataclass(frozen=True, eq=False)
class Calibration:
    """A calibration read by ``load_calibration`` (or made by ``Calibration.of``).

    rig: the rig (rebuilt with rig_from_config); theta: every parameter {name: value} [SI];
    names: the fitted ones (order of ``cov``); cov: (k, k) covariance [SI^2]; meta: the
    [calibration.meta] table; quasi_static: effects the strut force carries; dropped:
    {effect: why} left out of it; path: the file (None when built in memory).
    """

    rig: Any
    theta: dict
    names: tuple
    cov: np.ndarray
    meta: dict
    quasi_static: tuple
    dropped: dict
    path: Path | None = None

    @classmethod
    def of(cls, rig, theta, names, cov, meta=None, path=None) -> Calibration:
        """Checked Calibration from a rig and its fit (``_check``: ValueError naming the
        field)."""
        theta, names, cov = _check(rig, theta, names, cov, "theta", "names", "cov")
        q, dropped = _split_effects(rig)
        return cls(rig, theta, names, cov, dict(meta or {}), q, dropped, path)

    @property
    def stderr(self) -> dict:
        """1-sigma of the fitted parameters {name: sd} [SI]."""
        return {n: float(math.sqrt(max(self.cov[i, i], 0.0))) for i, n in enumerate(self.names)}

    @property
    def effects(self) -> tuple:
        """The effects on in the calibrated rig (canonical order)."""
        return tuple(self.rig.effects)

    def gas_geometry(self, theta: dict | None = None) -> tuple:
        """(A, V_x0): the gas law's area [m^2] and the gas volume at the record's stroke
        zero x = 0 [m^3] (volume V(x) = V_x0 - A x; with an unknown zero, the fitted x_off
        is folded in: V_x0 = V0 - A x_off)."""
        th = self.theta if theta is None else theta
        rig, cfg = self.rig, self.rig.to_config()
        if type(rig).__name__ == "GasDamperRig":
            area = th.get("a_rod", cfg.get("a_rod"))
            v0 = cfg.get("v0") if "v0" not in th else th["v0"]
        elif type(rig).__name__ == "HanUnitRig":
            area, v0 = rig.unit.area, th.get("v0", rig.unit.v0)
        else:
            raise ValueError(f"rig {type(rig).__name__}; allowed: GasDamperRig, HanUnitRig")
        return area, v0 - area * th.get("x_off", 0.0)

    def stroke_ref(self) -> float:
        """The record's stroke at the strut's static position [m]: meta["stroke_ref_m"]
        (the record's mean stroke, ``record_ranges``), 0 when the file has none."""
        return float(self.meta.get("stroke_ref_m", 0.0))

    def strut(self, spring_stiffness, damping_scale=1.0, theta: dict | None = None,
              x_ref=None) -> CalibratedDamperStrut:
        """The quarter car's CalibratedDamperStrut with this damper (trackjax.hydraulics.
        calibrated): coil spring ``spring_stiffness`` [N/m], damping scale [-], the
        parameters ``theta`` (default: the calibrated values; e.g. a draw of
        ``sample_parameters``), static position ``x_ref`` [m] (default ``stroke_ref()``)."""
        th = {k: float(v) for k, v in (self.theta if theta is None else theta).items()}
        if set(th) != set(self.theta):
            raise ValueError(f"theta names {sorted(set(th) ^ set(self.theta))} differ from the "
                             f"calibration's; allowed: {sorted(self.theta)}")
        x_ref = self.stroke_ref() if x_ref is None else float(x_ref)
        area, v_x0 = self.gas_geometry(th)
        v_ref = v_x0 - area * x_ref
        if not v_ref > 0:
            raise ValueError(f"x_ref = {x_ref!r} m leaves no gas volume ({v_ref!r} m^3); "
                             f"allowed: x_ref < {v_x0 / area!r} m")
        return calibrated_strut(self.rig, {k: th[k] for k in self.theta}, spring_stiffness,
                                x_ref=x_ref, v0=v_ref, a2=area, damping_scale=damping_scale)


def _split_effects(rig) -> tuple[tuple, dict]:
    dyn = rigs.DYNAMIC_EFFECTS
    dropped = {e: DROPPED_EFFECTS.get(e, "dynamic (trackjax.identify.rig.DYNAMIC_EFFECTS)")
               for e in rig.effects if e in dyn}
    return tuple(e for e in rig.effects if e not in dropped), dropped


def _check(rig, theta, names, cov, k_theta, k_names, k_cov):
    """Validated (theta, names, cov): theta holds exactly rig.param_spec()'s names, each
    finite and inside its transform's domain; names are distinct parameters of theta; cov
    is (k, k), finite, symmetric and positive semi-definite."""
    spec = rig.param_spec()
    theta = dict(theta)
    missing, extra = sorted(set(spec) - set(theta)), sorted(set(theta) - set(spec))
    if missing or extra:
        raise ValueError(f"{k_theta}: missing {missing}, unknown {extra}; allowed: the rig's "
                         f"parameters {sorted(spec)}")
    out = {}
    for n in spec:
        try:
            v = float(theta[n])
        except (TypeError, ValueError):
            raise ValueError(f"{k_theta}.{n} = {theta[n]!r}; allowed: a number") from None
        s = spec[n]
        ok = math.isfinite(v) and (s.transform != "log" or v > 0) and (
            s.transform != "logit" or s.lower < v < s.upper)
        if not ok:
            rng = {"log": "(0, inf)", "logit": f"({s.lower}, {s.upper})", "none": "finite"}
            raise ValueError(f"{k_theta}.{n} = {v!r}; allowed: {rng[s.transform]} "
                             f"({s.transform} parameter)")
        out[n] = v
    names = tuple(str(n) for n in names)
    if len(set(names)) != len(names) or set(names) - set(out):
        raise ValueError(f"{k_names} = {list(names)}; allowed: distinct names of the "
                         f"parameters {sorted(out)}")
    try:
        c = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{k_cov}: not a numeric matrix; allowed: {len(names)} rows of "
                         f"{len(names)} numbers") from None
    k = len(names)
    if k == 0 and c.size == 0:
        c = np.zeros((0, 0))
    if c.shape != (k, k):
        raise ValueError(f"{k_cov}: shape {c.shape}; allowed: ({k}, {k}) (one row and column "
                         f"per name in {k_names})")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{k_cov}: not finite; allowed: finite values")
    if k and np.any(np.diag(c) < 0):
        raise ValueError(f"{k_cov}: negative variance on the diagonal; allowed: a covariance "
                         "matrix")
    # checks on the correlation scale D^-1 C D^-1 (the parameters' units differ by decades)
    d = np.sqrt(np.diag(c)) if k else np.zeros(0)
    d = np.where(d > 0, d, 1.0)
    r = c / np.outer(d, d)
    if k and float(np.max(np.abs(r - r.T))) > SYM_TOL:
        raise ValueError(f"{k_cov}: not symmetric (max |C - C^T| / (sd sd) = "
                         f"{float(np.max(np.abs(r - r.T))):.3g}); allowed: a covariance matrix")
    if k:
        w = np.linalg.eigvalsh(0.5 * (r + r.T))
        if w[0] < -PSD_TOL * max(float(w[-1]), 1.0):
            raise ValueError(f"{k_cov}: not positive semi-definite (smallest eigenvalue of the "
                             f"correlation-scaled matrix {float(w[0]):.3g}); allowed: a "
                             "covariance matrix")
    return out, names, 0.5 * (c + c.T)


def record_ranges(data) -> dict:
    """meta entries of a rig record (RigData): stroke_ref_m (mean stroke, where the strut is
    mounted at rest by default), stroke_range_m and velocity_range_m_s ([min, max])."""
    x, v = np.asarray(data.x, float), np.asarray(data.v, float)
    return {"stroke_ref_m": float(np.mean(x)), "stroke_range_m": [float(x.min()), float(x.max())],
            "velocity_range_m_s": [float(v.min()), float(v.max())]}


def export_calibration(path, rig, theta, names, cov, meta=None) -> Path:
    """Write the calibration file (module doc) atomically; returns the path.

    rig: the calibrated strut rig (``to_config``, ``param_spec``, ``effects``); theta: every
    parameter {name: value} [SI]; names: the fitted ones, in the order of ``cov`` (k, k)
    [SI^2] (however it was computed: the writer only checks it is a covariance); meta:
    {key: TOML value} (sources, NRMSE, record_ranges(data), ...). ValueError names a bad
    field. The written text is parsed back and must reproduce every value exactly."""
    cal = Calibration.of(rig, theta, names, cov, meta)
    cfg = rig.to_config()
    doc = {
        "format": FORMAT, "version": VERSION,
        "calibration": {
            "rig_class": type(rig).__name__, "effects": list(cal.effects),
            "quasi_static": list(cal.quasi_static), "dropped": dict(cal.dropped),
            "rig": cfg, "meta": dict(cal.meta)},
        "parameters": dict(cal.theta),
        "covariance": {"names": list(cal.names), "matrix": cal.cov.tolist()},
    }
    text = dumps_toml(doc, header=(
        "trackjax calibration (trackjax.identify.export): a calibrated strut rig, its\n"
        "parameters [SI] and the covariance of the fitted ones. load_calibration(path) reads it;\n"
        "trackjax simulate quarter-car --strut calibrated --calibrated FILE uses it."))
    if tomllib.loads(text) != json_ready(doc):
        raise ValueError("export_calibration: the TOML text does not reproduce the values "
                         "(a key or value TOML cannot hold)")
    return write_text(path, text, relative_paths=False)


def _table_of(doc, key, where):
    v = doc.get(key)
    if not isinstance(v, dict):
        raise ValueError(f"{where}: [{key}] is missing or not a table; allowed: a calibration "
                         f"file written by trackjax.identify.export.export_calibration")
    return v


def load_calibration(path) -> Calibration:
    """Read a calibration file (module doc). ValueError naming the key for a missing or bad
    entry (format, version, calibration.rig, parameters, covariance.names,
    covariance.matrix ...), or a file that is not TOML."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"calibration = {str(path)!r} is not a file; allowed: a .toml file "
                         "written by export_calibration")
    try:
        doc = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p.name}: not valid TOML ({exc}); allowed: a calibration file") from None
    if doc.get("format") != FORMAT:
        raise ValueError(f"{p.name}: format = {doc.get('format')!r}; allowed: {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ValueError(f"{p.name}: version = {doc.get('version')!r}; allowed: {VERSION}")
    calib = _table_of(doc, "calibration", p.name)
    cfg = _table_of(calib, "rig", f"{p.name}: calibration")
    try:
        rig = rigs.rig_from_config(cfg)
    except (ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"{p.name}: calibration.rig: {exc}") from None
    params = _table_of(doc, "parameters", p.name)
    cov_t = _table_of(doc, "covariance", p.name)
    for key in ("names", "matrix"):
        if not isinstance(cov_t.get(key), list):
            raise ValueError(f"{p.name}: covariance.{key} is missing or not a list; allowed: "
                             + ("the fitted parameters' names" if key == "names" else
                                "k rows of k numbers"))
    meta = calib.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{p.name}: calibration.meta is not a table; allowed: a table")
    theta, names, cov = _check(rig, params, cov_t["names"], cov_t["matrix"], "parameters",
                               "covariance.names", "covariance.matrix")
    q, dropped = _split_effects(rig)
    if calib.get("rig_class", type(rig).__name__) != type(rig).__name__:
        raise ValueError(f"{p.name}: calibration.rig_class = {calib['rig_class']!r} differs from "
                         f"calibration.rig's class {type(rig).__name__!r}; allowed: the same")
    if "effects" in calib and list(calib["effects"]) != list(rig.effects):
        raise ValueError(f"{p.name}: calibration.effects = {calib['effects']} differs from "
                         f"calibration.rig's effects {list(rig.effects)}; allowed: the same")
    return Calibration(rig, theta, names, cov, dict(meta), q, dropped, p)


# ----------------------------------------------------------------------------- sampling
def _u_and_gain(cal: Calibration):
    spec = cal.rig.param_spec()
    u_hat = np.zeros(len(cal.names))
    gain = np.zeros(len(cal.names))
    for i, n in enumerate(cal.names):
        u = to_unconstrained({n: jnp.asarray(cal.theta[n])}, spec)[n]
        u_hat[i] = float(u)
        gain[i] = float(jax.grad(lambda uu, n=n: from_unconstrained({n: uu}, spec)[n])(u))
    return spec, u_hat, gain


def _cov_u(cal: Calibration):
    spec, u_hat, g = _u_and_gain(cal)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c = cal.cov / np.outer(g, g)
    return spec, u_hat, c


def _spread(cal: Calibration, spec, c) -> np.ndarray:
    """Standard deviation of each fitted parameter in u, in units of its ParamSpec scale
    for "none" parameters (u = theta there carries the parameter's unit)."""
    sd = np.sqrt(np.clip(np.diag(c), 0.0, None)) if c.size else np.zeros(0)
    scale = np.array([spec[n].scale if spec[n].transform == "none" else 1.0 for n in cal.names])
    return sd / scale


def unidentified(cal: Calibration, max_sd_u: float = MAX_SD_U) -> list[str]:
    """Fitted parameters whose standard deviation in the unconstrained variable exceeds
    ``max_sd_u`` (for "none" parameters: that many ParamSpec scales), or is not finite:
    the ones ``sample_parameters`` needs in ``hold``."""
    spec, _, c = _cov_u(cal)
    return [n for n, s in zip(cal.names, _spread(cal, spec, c), strict=True)
            if not (math.isfinite(s) and s <= max_sd_u)]


def sample_parameters(cal: Calibration, n: int, seed: int = 0, hold=(),
                      max_sd_u: float = MAX_SD_U) -> list[dict]:
    """``n`` parameter sets {name: value} drawn from N(theta_hat, cov) in the
    unconstrained variables (module doc, "Sampling"); parameters not fitted, and those in
    ``hold``, keep their calibrated values. numpy.random.default_rng(seed) draws.
    ValueError for n < 1, an unknown name in hold, or a fitted parameter whose spread in u
    exceeds ``max_sd_u`` and is not held (named)."""
    if int(n) != n or n < 1:
        raise ValueError(f"n = {n!r}; allowed: an integer >= 1")
    hold = tuple(hold)
    if set(hold) - set(cal.names):
        raise ValueError(f"hold names {sorted(set(hold) - set(cal.names))}; allowed: fitted "
                         f"parameters {list(cal.names)}")
    spec, u_hat, c = _cov_u(cal)
    free = [i for i, nm in enumerate(cal.names) if nm not in hold]
    held = [i for i, nm in enumerate(cal.names) if nm in hold]
    sd = _spread(cal, spec, c)
    bad = [cal.names[i] for i in free if not (math.isfinite(sd[i]) and sd[i] <= max_sd_u)]
    if bad:
        raise ValueError(f"parameters {bad} spread by more than max_sd_u = {max_sd_u} in their "
                         "unconstrained variable (not identified); allowed: hold them "
                         f"(hold={bad}) or raise max_sd_u")
    c_ff = c[np.ix_(free, free)]
    if held:
        c_fh, c_hh = c[np.ix_(free, held)], c[np.ix_(held, held)]
        c_ff = c_ff - c_fh @ np.linalg.pinv(c_hh, hermitian=True) @ c_fh.T
    rng = np.random.default_rng(int(seed))
    z = rng.standard_normal((int(n), len(free)))
    if free:
        w, V = np.linalg.eigh(0.5 * (c_ff + c_ff.T))
        L = V * np.sqrt(np.clip(w, 0.0, None))  # rounding negatives count as 0 (module doc)
        du = z @ L.T
    else:
        du = z
    u = {cal.names[i]: jnp.asarray(u_hat[i] + du[:, j]) for j, i in enumerate(free)}
    drawn = {k: np.asarray(v, dtype=float) for k, v in from_unconstrained(u, spec).items()}
    return [dict(cal.theta) | {k: float(v[r]) for k, v in drawn.items()} for r in range(int(n))]


def stack_parameters(thetas: list[dict]) -> dict:
    """[{name: value}, ...] -> {name: (n,) array}, for jax.vmap over draws."""
    if not thetas:
        raise ValueError("thetas is empty; allowed: at least one parameter set")
    return {k: np.array([t[k] for t in thetas], dtype=float) for k in thetas[0]}


# ----------------------------------------------------------------------------- vehicles
def calibrated_quarter_car(preset, calibrated, **overrides):
    """QuarterCarParams of ``preset`` with the calibrated strut of the file (or Calibration)
    ``calibrated``: ``quarter_car_preset(preset, strut="calibrated", calibrated=cal,
    **overrides)`` (spring_stiffness, damping_scale and the vehicle fields by name)."""
    cal = calibrated if isinstance(calibrated, Calibration) else load_calibration(calibrated)
    return quarter_car_preset(preset, strut="calibrated", calibrated=cal, **overrides)


_UNIT_NOT_CARRIED = {
    "fluid_inertia": "the unit's slug mass follows from its tube length, which also sets the "
                     "tube loss; a separate fitted slug length has no unit field",
    "end_stop": "the unit's stops are its stroke_max law (stops.py), not the rig's softplus stop",
    "leakage": "the vehicles' unit has closed relief valves (no bypass field)",
    "temperature_viscosity": "the unit's viscosity nu is that of T0 (the vehicles carry no oil "
                             "temperature)",
    "gas_temperature": "the vehicles carry no measured body temperature",
    "sensor_delay": "a property of the record, not of the unit",
    "series_compliance": "the vehicles' unit has no mount spring field",
}


def unit_overrides(cal: Calibration, unit: HPSUnit, theta: dict | None = None,
                   prefix: str = "suspension.unit.") -> tuple[dict, dict, dict]:
    """The calibrated seed-001 unit (HanUnitRig) on the fields of the vehicles' HPSUnit.

    Returns (overrides {prefix + field: value}, carried {field: from what}, not_carried
    {effect or parameter: why}). ``theta``: the parameters (default the calibrated ones;
    values may be (n,) arrays of draws: every map below is elementwise). Mapping:

    * gas. With a fitted offset, (p0, V0, x_off) is the recharge p0 (V0/(V0 - A x_off))^n at
      V0 - A x_off (rig.py). A polytropic unit (gas_model "polytropic") takes p0, v0, n.
      A thermal unit (the vehicles' default) is isothermal at rest: its charge is set so
      that its isotherm passes through the record's mean state, where the gas sits at the
      wall temperature (a record long against the unit's thermal time constant):
      p0_unit = p0 (V0/V(x_m))^(n - 1), V(x_m) = V0 - A x_m, x_m = meta stroke_ref_m;
      n itself has no thermal field (the unit's dynamic exponent is gamma). With the
      gas_heat_transfer effect the rig's p0 already is the isothermal charge and tau_gas
      -> gas_time_constant.
    * tube_diameter -> tube_diameter.
    * seal_friction (Stribeck F_c + dF_s exp(-(v/v_s)^2)) -> seed 001 eqs. 10-12 with equal
      seals: f_piston = f_rod = (F_c + dF_s)/2 (same breakaway force), mu_d1 = mu_d2 =
      dF_s/(F_c + dF_s) (same sliding force), v_tr1 = v_tr2 = sqrt(pi) v_s (the same area
      under the decay, int_0^inf exp(-(v/v_s)^2) dv = sqrt(pi) v_s/2 = v_tr/2: the same
      friction work per cycle at amplitudes >> v_s).
    * oil_compressibility: only V_c/beta is identified; oil_bulk_modulus = beta_eff
      V_c,unit/V_c,rig (the unit's cylinder_oil_volume, the rig's oil_volume).
    * not carried (named in the third return): _UNIT_NOT_CARRIED, and a discovered term.
    """
    if type(cal.rig).__name__ != "HanUnitRig":
        raise ValueError(f"unit_overrides: calibration of a {type(cal.rig).__name__}; allowed: "
                         "HanUnitRig (the seed-001 unit)")
    th = dict(cal.theta if theta is None else theta)
    rig, area = cal.rig, float(unit.area)
    if abs(float(rig.unit.area) - area) > 1e-12 * area:
        raise ValueError(f"unit.area = {area} m^2 differs from the calibrated unit's "
                         f"{float(rig.unit.area)} m^2; allowed: the same cylinder")
    cfg_n = th["n"] if "n" in th else rig.unit.n
    v0 = th["v0"] if "v0" in th else rig.unit.v0
    p0 = th["p0"]
    carried: dict[str, str] = {}
    if "x_off" in th:
        v_new = v0 - area * th["x_off"]
        p0, v0 = p0 * (v0 / v_new) ** cfg_n, v_new
        carried["x_off"] = "folded into p0, v0 (recharge)"
    out = {"v0": v0, "tube_diameter": th["tube_diameter"]}
    carried.update({"v0": "v0", "tube_diameter": "tube_diameter"})
    thermal_fit = "gas_heat_transfer" in cal.effects
    if unit.gas_model == "polytropic":
        out["p0"] = p0
        if not thermal_fit:
            out["n"] = cfg_n
            carried["n"] = "n"
        carried["p0"] = "p0"
    elif thermal_fit:
        out["p0"], out["gas_time_constant"] = p0, th["tau_gas"]
        carried.update({"p0": "p0 (isothermal charge)", "gas_time_constant": "tau_gas"})
    else:
        if "stroke_ref_m" not in cal.meta:
            raise ValueError("unit_overrides: a thermal unit needs calibration.meta.stroke_ref_m "
                             "(the record's mean stroke, record_ranges); allowed: a calibration "
                             "with it, or a unit with gas_model = 'polytropic'")
        x_m = float(cal.meta["stroke_ref_m"])
        out["p0"] = p0 * (v0 / (v0 - area * x_m)) ** (cfg_n - 1.0)
        carried["p0"] = f"p0 (V0/V(x_m))^(n - 1), isotherm through the record's mean state " \
                        f"(x_m = {x_m:.4g} m)"
    not_carried: dict[str, str] = {}
    if "seal_friction" in cal.effects:
        f_s = th["f_coulomb"] + th["df_stribeck"]
        mu, v_tr = th["df_stribeck"] / f_s, np.sqrt(np.pi) * th["v_stribeck"]
        out.update({"f_piston": 0.5 * f_s, "f_rod": 0.5 * f_s, "mu_d1": mu, "mu_d2": mu,
                    "v_tr1": v_tr, "v_tr2": v_tr})
        carried.update({k: "seal_friction" for k in ("f_piston", "f_rod", "mu_d1", "mu_d2",
                                                      "v_tr1", "v_tr2")})
    else:
        not_carried["friction"] = "no seal_friction effect in the calibration: the unit keeps " \
                                  "its own seal friction"
    if "oil_compressibility" in cal.effects:
        out["oil_bulk_modulus"] = th["beta_eff"] * float(unit.cylinder_oil_volume) / float(
            rig.oil_volume)
        carried["oil_bulk_modulus"] = "beta_eff V_c,unit/V_c,rig"
    for eff in cal.effects:
        if eff in _UNIT_NOT_CARRIED:
            not_carried[eff] = _UNIT_NOT_CARRIED[eff]
    if getattr(rig, "discovered", None) is not None:
        not_carried["discovered"] = "the unit has no slot for a discovered force term"
    if unit.gas_model != "polytropic" and not thermal_fit:
        not_carried["n"] = "a thermal unit has no polytropic exponent (its gas is ideal with " \
                           "gamma and tau)"
    return {prefix + k: v for k, v in out.items()}, carried, not_carried
