"""Measured-data I/O: strut records, loaders and boundary validation (DESIGN.md item 7).

Conventions (SI): ``time_s`` [s]; ``displacement_m`` stroke from full extension,
compression positive [m]; ``force_N`` axial force, positive pushing the strut ends apart
(compressive load, like the gas force) [N], so a passive strut has force ~ k*x + c*v with
k, c > 0; ``temperature_C`` [degC]; ``pressure_Pa`` absolute [Pa].

Native format (``StrutRecord.to_csv``, ``load_native``): CSV whose header holds exactly
``time_s,displacement_m,force_N`` and optionally ``temperature_C``, ``pressure_Pa`` (any
order), in those units. ``#`` lines before the header are comments; ``# trackjax-meta:
<json>`` keeps ``source`` and ``meta`` over a round trip. Extra columns: a DataWarning.

Validation, every loader (rows as "data row r" and "file line L", both 1-based; arrays as
0-based "index"): a missing column, an unparsable/NaN/inf/empty cell (``drop_nan=True``
drops such rows, warning with the count) or a non-increasing time is a ValueError naming
column and row; a step > 1.5x the median is a DataWarning naming the rows, > 10x an error
unless ``allow_gaps=True``. In SI, |displacement| <= 1 m, |force| <= 1e6 N, temperature in
[-60, 250] degC, absolute pressure in [1e3, 1e9] Pa, else an error naming the unit to use.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import re
import warnings
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import NamedTuple

import numpy as np

from trackjax._io import json_ready, write_text

P_ATM, PSI = 101325.0, 6894.757293168  # [Pa], [Pa/psi]
NATIVE_MAP = {"time": "time_s:s", "displacement": "displacement_m:m", "force": "force_N:N",
              "temperature": "temperature_C:C", "pressure": "pressure_Pa:Pa"}
NATIVE = {f: spec.split(":")[0] for f, spec in NATIVE_MAP.items()}
REQUIRED = ("time", "displacement", "force")
# field -> unit -> SI factor (temperature: a function; iso: ISO date-time)
UNITS: dict[str, dict] = {
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "iso": None},
    "displacement": {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "in": 0.0254},
    "force": {"N": 1.0, "kN": 1e3, "lbf": 4.4482216152605},
    "temperature": {"C": lambda v: v, "K": lambda v: v - 273.15,
                    "F": lambda v: (v - 32.0) * 5.0 / 9.0},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "psi": PSI},
}
LIMITS = {"displacement": (-1.0, 1.0, "m", "mm"), "force": (-1e6, 1e6, "N", "N"),
          "temperature": (-60.0, 250.0, "degC", "K"), "pressure": (1e3, 1e9, "Pa", "bar or psi")}
GAP_WARN, GAP_ERROR = 1.5, 10.0
DYNO_COLUMNS = {"time": "Timestamp:iso", "displacement": "Displacement (mm):mm",
                "force": "Force (N):N", "temperature": "Temperature (C):C"}
DYNO_VOLTS = ("Force (V)", "Displacement (V)", "Temperature (V)")
DYNO_NAME = re.compile(r"^t(\d+)_(\d+)_(\d+)_(\d+)_(\d+)_s(\d+)_n(\d+)_(\d+(?:\.\d+)?)psi"
                       r"(_with_heat_gun)?\.csv$")
HALF_CAR_NAME = re.compile(r"^(centre|lhs)_(undamped|damped(\d+))(?:_mass(\d+))?_test(\d+)"
                           r"(?:_(\d+))?\.lvm$")
HALF_CAR_CHANNELS = {f"{m.lower()}_{s}": f"Disp {m} {s} (Filtered)"
                     for m in ("Sprung", "Unsprung") for s in ("LH", "RH")}


class DataWarning(UserWarning):
    """A measured file is usable, but something in it deserves attention."""


def _warn(msg: str) -> None:
    warnings.warn(msg, DataWarning, stacklevel=3)


class _Rows(NamedTuple):
    """1-based data-row numbers of the rows kept; file line = row number + offset."""

    num: np.ndarray
    offset: int

    def at(self, i: int) -> str:
        return f"data row {self.num[i]} (file line {self.num[i] + self.offset})"


def _array(name: str, value, n: int | None = None) -> np.ndarray:
    a = np.array(value, dtype=float)
    bad = np.flatnonzero(~np.isfinite(a.ravel()))
    if a.ndim != 1 or (n is not None and a.shape[0] != n) or bad.size:
        where = f", non-finite at index {bad[0]} (0-based)" if bad.size else ""
        raise ValueError(f"{name} must be a finite 1-D array (length {n or 'any'}); got shape "
                         f"{a.shape}{where}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class StrutRecord:
    """One measured strut test in SI units and trackjax's sign conventions.

    - ``time_s``: sample times [s], shape (n,), strictly increasing, n >= 2
    - ``displacement_m``: stroke from full extension, compression positive [m], (n,)
    - ``force_N``: axial force, positive pushing the ends apart [N], (n,)
    - ``temperature_C`` [degC] and ``pressure_Pa`` (absolute) [Pa]: (n,) or None
    - ``source``: where it came from; ``meta``: test conditions and provenance
    """

    time_s: np.ndarray
    displacement_m: np.ndarray
    force_N: np.ndarray
    temperature_C: np.ndarray | None = None
    pressure_Pa: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        t = _array("time_s", self.time_s)
        d = np.flatnonzero(np.diff(t) <= 0)
        if t.shape[0] < 2 or d.size:
            raise ValueError("time_s must increase strictly with >= 2 samples; got "
                             + (f"{t.shape[0]} samples" if not d.size else
                                f"{t[d[0] + 1]:.9g} s after {t[d[0]]:.9g} s at index {d[0] + 1}"))
        object.__setattr__(self, "time_s", t)
        for name in list(NATIVE.values())[1:]:
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _array(name, getattr(self, name), t.shape[0]))
        object.__setattr__(self, "meta", dict(self.meta))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.time_s.shape[0])

    @property
    def dt(self) -> float:
        """Median time step [s]."""
        return float(np.median(np.diff(self.time_s)))

    def velocity(self) -> np.ndarray:
        """Stroke velocity [m/s], compression positive (``np.gradient`` on ``time_s``)."""
        return np.gradient(self.displacement_m, self.time_s)

    def segment(self, i0: int, i1: int) -> StrutRecord:
        """Samples i0 <= i < i1 (0-based); ``meta["segment"]`` is the slice of the original."""
        if not 0 <= i0 <= i1 - 2 <= self.n - 2:
            raise ValueError(f"segment({i0}, {i1}); allowed: 0 <= i0, i0 + 2 <= i1 <= {self.n}")
        b = self.meta.get("segment", (0, self.n))[0]
        cut = {c: None if getattr(self, c) is None else getattr(self, c)[i0:i1]
               for c in NATIVE.values()}
        return dataclasses.replace(self, **cut, meta={**self.meta, "segment": [b + i0, b + i1]})

    def to_csv(self, path) -> Path:
        """Write the native format (atomically): full float precision, meta as a JSON
        comment line (trackjax._io.json_ready: arrays as lists, non-finite as null)."""
        names = [c for c in NATIVE.values() if getattr(self, c) is not None]
        info = json.dumps(json_ready({"source": self.source, "meta": self.meta}),
                          allow_nan=False)
        buf = io.StringIO()
        np.savetxt(buf, np.column_stack([getattr(self, c) for c in names]), fmt="%.17g",
                   delimiter=",", header=f"# trackjax-meta: {info}\n{','.join(names)}", comments="")
        return write_text(path, buf.getvalue())


@dataclass(frozen=True, eq=False)
class LvmRecord:
    """LabVIEW data: ``time_s`` [s] (n,), ``channels`` name -> (n,) in ``units[name]``."""

    time_s: np.ndarray
    channels: dict
    units: dict
    header: dict
    source: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.time_s.shape[0])

    @property
    def dt(self) -> float:
        """Median time step [s]."""
        return float(np.median(np.diff(self.time_s)))


def _floats(cells: list[str], label: str, rows: _Rows, decimal: str = ".") -> np.ndarray:
    cells = cells if decimal == "." else [c.replace(decimal, ".") for c in cells]
    try:
        return np.array(cells, dtype=float)
    except ValueError:
        out = np.empty(len(cells))
        for i, c in enumerate(cells):
            try:
                out[i] = float(c) if c.strip() else np.nan
            except ValueError:
                raise ValueError(f"column {label!r}: {c!r} at {rows.at(i)}: not a number") from None
        return out


def _finite(cols: dict, raw: dict, rows: _Rows, drop_nan: bool) -> tuple[np.ndarray, _Rows]:
    """Mask of rows to keep: a NaN/inf/empty cell is an error, or dropped with a warning."""
    bad = np.any([~np.isfinite(a) for a in cols.values()], axis=0)
    if bad.any() and not drop_nan:
        i = int(np.flatnonzero(bad)[0])
        name = next(k for k, a in cols.items() if not np.isfinite(a[i]))
        cell = raw[name][i].strip()
        raise ValueError(f"column {name!r} has {repr(cell) if cell else 'an empty cell'} at "
                         f"{rows.at(i)} ({int(bad.sum())} rows with NaN/inf/empty cells); "
                         "allowed: finite numbers (or drop_nan=True: drop with a warning)")
    if bad.any():
        _warn(f"drop_nan=True: dropped {int(bad.sum())} rows with NaN/inf/empty cells (data "
              f"rows {', '.join(map(str, rows.num[bad][:5]))}{' ...' * int(bad.sum() > 5)})")
    return ~bad, _Rows(rows.num[~bad], rows.offset)


def _check_time(t: np.ndarray, label: str, rows: _Rows, allow_gaps: bool) -> None:
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if t.shape[0] < 2 or bad.size:
        i = int(bad[0]) if bad.size else 0
        raise ValueError(f"time column {label!r} must increase strictly with >= 2 samples; " + (
            f"{'duplicated' if d[i] == 0 else 'decreasing'} at {rows.at(i + 1)}: {t[i + 1]:.9g} "
            f"after {t[i]:.9g} at {rows.at(i)} ({bad.size} such steps)" if bad.size else
            f"got {t.shape[0]} samples"))
    med = float(np.median(d))
    gaps = np.flatnonzero(d > GAP_WARN * med)
    if gaps.size:
        msg = (f"time column {label!r} has {gaps.size} gap(s) > {GAP_WARN}x the median step "
               f"{med:.6g}: " + "; ".join(f"{rows.at(i)} to {rows.at(i + 1)}" for i in gaps[:5])
               + f"{' ...' * (gaps.size > 5)}; largest {d.max() / med:.1f}x")
        if d.max() > GAP_ERROR * med and not allow_gaps:
            raise ValueError(f"{msg}; steps > {GAP_ERROR}x the median are errors "
                             "(allow_gaps=True accepts them with a warning; or split the file)")
        _warn(msg)


def _check_plausible(kind: str, label: str, unit: str, v: np.ndarray, gauge: bool = False):
    """Range check of SI values naming the column, the declared unit and a likely one."""
    lo, hi, si, likely = LIMITS[kind]
    if v.min() < lo or v.max() > hi:
        tip = "check the unit" if unit in likely.split(" or ") else f"probably {likely}"
        tip += "; gauge readings need pressure_gauge=True" * (kind == "pressure" and not gauge)
        raise ValueError(f"column {label!r} declared in {unit} spans {v.min():.4g} to "
                         f"{v.max():.4g} {si}; allowed range [{lo:g}, {hi:g}] {si}: {tip}")


def _iso_seconds(cells: list[str], label: str, rows: _Rows) -> tuple[np.ndarray, str]:
    """ISO date-times -> seconds from the first sample (microsecond resolution)."""
    stamps = []
    for i, c in enumerate(cells):
        try:
            stamps.append(datetime.fromisoformat(c.strip()))
        except ValueError:
            raise ValueError(f"column {label!r}: {c!r} at {rows.at(i)}: not ISO") from None
    return (np.array([(s - stamps[0]).total_seconds() for s in stamps]),
            stamps[0].isoformat(sep=" "))


def parse_column_map(text: str) -> dict[str, str]:
    """Parse the command-line form ``time=Time [ms]:ms,displacement=x:mm,force=F:N`` into
    ``{field: "column name:unit"}`` for ``load_csv`` (column names cannot hold commas)."""
    out = {}
    for item in (s for s in text.split(",") if s.strip()):
        key, eq, spec = (s.strip() for s in item.partition("="))
        if not eq or key not in UNITS or key in out:
            raise ValueError(f"column map item {item!r}: allowed form field=column:unit, each "
                             f"field once, field one of {', '.join(UNITS)}")
        out[key] = spec
    return out


def _load_table(path, columns, sign, pressure_gauge, drop_nan, allow_gaps, expected=()):
    """CSV via a column map (None: native) -> SI arrays, meta, header, raw rows, kept rows."""
    text = Path(path).read_text(encoding="utf-8-sig").splitlines()
    k = next((i for i, ln in enumerate(text) if ln.strip() and not ln.lstrip().startswith("#")), -1)
    if k < 0:
        raise ValueError(f"{path}: no header row found")
    header, *body = csv.reader(text[k:])
    header = [h.strip() for h in header]
    if columns is None:
        columns = {f: s for f, s in NATIVE_MAP.items() if NATIVE[f] in header or f in REQUIRED}
    bad = set(columns) - set(UNITS) or {f for f in REQUIRED if f not in columns}
    bad |= {f for f, s in sign.items() if f not in columns or f == "time" or s not in (1, -1)}
    if bad:
        raise ValueError(f"columns/sign wrong for {sorted(bad)}: columns must map "
                         f"{', '.join(REQUIRED)} (optionally temperature, pressure) to 'column "
                         "name:unit'; sign takes +1 or -1 for a mapped field other than time")
    specs = {}
    for f, spec in columns.items():
        name, colon, unit = (s.strip() for s in spec.rpartition(":"))
        if not colon or not name or unit not in UNITS[f]:
            raise ValueError(f"columns[{f!r}] = {spec!r}: allowed form 'column name:unit' with "
                             f"unit one of {', '.join(UNITS[f])}")
        specs[f] = (name, unit)
    names = [n for n, _ in specs.values()]
    for name in names + list(expected):
        if name not in header:
            raise ValueError(f"{path}: required column {name!r} is missing; present: {header}")
    while body and not any(c.strip() for c in body[-1]):
        body.pop()  # trailing blank lines only; a blank line inside is a row of empty cells
    rows = _Rows(np.arange(1, len(body) + 1), k + 1)
    i = next((i for i, r in enumerate(body) if r and len(r) != len(header)), None)
    if i is not None:
        raise ValueError(f"{path}: {rows.at(i)} has {len(body[i])} fields; allowed: {len(header)}")
    extra = [h for h in header if h not in names + list(expected)]
    if extra:
        _warn(f"{path}: columns {extra} are not in the column map (or native format); not loaded")
    raw = {n: [r[header.index(n)] if r else "" for r in body] for n in names}
    vals, meta = {}, {"columns": dict(columns), "sign": dict(sign),
                      "comments": [ln for ln in text[:k] if ln.strip()]}
    for name, unit in specs.values():
        if unit == "iso":
            vals[name], meta["start_time"] = _iso_seconds(raw[name], name, rows)
        else:
            vals[name] = _floats(raw[name], name, rows)
    keep, rows = _finite(vals, raw, rows, drop_nan)
    si = {}
    for f, (name, unit) in specs.items():
        conv, v = UNITS[f][unit], vals[name][keep]
        v = v if conv is None else conv(v) if callable(conv) else v * conv
        v = v + P_ATM if f == "pressure" and pressure_gauge else v
        if f == "time":
            _check_time(v, name, rows, allow_gaps)
        else:
            _check_plausible(f, name, unit, v, pressure_gauge)
        si[f] = v * sign.get(f, 1)
    return si, meta, header, body, rows


def _record(si: dict, path, meta: dict) -> StrutRecord:
    return StrutRecord(si["time"], si["displacement"], si["force"], si.get("temperature"),
                       si.get("pressure"), source=str(path), meta=meta)


def load_csv(path, columns: dict[str, str], sign: dict[str, int] | None = None,
             pressure_gauge: bool = False, drop_nan: bool = False,
             allow_gaps: bool = False) -> StrutRecord:
    """Load any CSV through a column map ``{field: "column name:unit"}``. Units: time s,
    ms, us, iso (ISO date-time -> s from the first sample); displacement m, mm, cm, in;
    force N, kN, lbf; temperature C, K, F; pressure Pa, kPa, MPa, bar, psi (+101325 Pa with
    ``pressure_gauge=True``). ``sign`` (+1/-1 per field) turns the file's directions into
    trackjax's. Unmapped columns are not loaded; a DataWarning names them."""
    si, meta, *_ = _load_table(path, columns, dict(sign or {}), pressure_gauge, drop_nan,
                               allow_gaps)
    return _record(si, path, {"format": "csv", "pressure_gauge": pressure_gauge, **meta})


def load_native(path, drop_nan: bool = False, allow_gaps: bool = False) -> StrutRecord:
    """Load the native format written by ``StrutRecord.to_csv`` (see the module docstring)."""
    si, meta, *_ = _load_table(path, None, {}, False, drop_nan, allow_gaps)
    info: dict = next((json.loads(c.split("trackjax-meta:", 1)[1]) for c in meta["comments"]
                 if c.lstrip("# ").startswith("trackjax-meta:")), {})
    return _record(si, path, {**info.get("meta", {}), "format": "native",
                              "written_from": info.get("source", "")})


def load_damper_dyno(path, drop_nan: bool = False, allow_gaps: bool = False) -> StrutRecord:
    """Load a crank-dyno file of ``LucasDudley/damper_characterization`` (Phase 1).

    ``Timestamp`` (ISO) -> seconds from the first sample. ``Displacement (mm)`` (+9.64 mm/V)
    grows in extension (force opposes its rate; the gas force rises as it falls): stroke =
    -Displacement/1000 from an unknown zero (``meta["displacement_zero_known"] = False``).
    ``Force (N)`` (+198.38 N/V) is positive pushing the rod out (rises with gas charge). A
    column calibrated negatively against its voltage column is flipped back with a
    DataWarning (``meta["<field>_sign_flipped"]``); ``meta["absorbed_energy_J"]`` > 0 checks.
    """
    path = Path(path)
    si, meta, header, body, rows = _load_table(path, DYNO_COLUMNS, {"displacement": -1}, False,
                                               drop_nan, allow_gaps, DYNO_VOLTS)
    meta.update(format="damper_dyno", displacement_zero_known=False)
    for key, volt, unit, to_file in (("force", "Force (V)", "N/V", 1.0),
                                     ("displacement", "Displacement (V)", "mm/V", -1e3)):
        name = DYNO_COLUMNS[key].split(":")[0]
        v = _floats([body[r - 1][header.index(volt)] for r in rows.num], volt, rows)
        eng, ok = si[key] * to_file, np.isfinite(v)
        g, c = np.polyfit(v[ok], eng[ok], 1)
        meta[f"calibration {name}"] = f"{g:.6g} {unit}"
        if np.abs(eng[ok] - g * v[ok] - c).max() > 1e-3 * np.ptp(eng):
            _warn(f"{path}: {name!r} is not linear in {volt!r}; its sign cannot be checked")
        meta[f"{key}_sign_flipped"] = bool(g < 0)
        if g < 0:
            si[key] = -si[key]
            _warn(f"{path}: column {name!r} has a negative calibration {g:.5g} {unit} against "
                  f"{volt!r}; its sign is flipped to match the other dyno files")
    f, x = si["force"], si["displacement"]
    meta["absorbed_energy_J"] = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))
    if meta["absorbed_energy_J"] < 0:
        _warn(f"{path}: the record delivers {-meta['absorbed_energy_J']:.3g} J; a passive "
              "damper absorbs energy, so a force or displacement sign is suspect")
    m = DYNO_NAME.match(path.name)
    if m:
        g, psi = [int(s) for s in m.groups()[:7]], float(m.group(8))
        meta.update(trial=g[0], valving_clicks=g[1:5], speed_setting=g[5], cycles=g[6],
                    gas_charge_psi_gauge=psi, gas_charge_gauge_Pa=psi * PSI,
                    gas_charge_abs_Pa=psi * PSI + P_ATM, heat_gun=m.group(9) is not None)
    else:
        _warn(f"{path.name!r} does not follow t<trial>_<a>_<b>_<c>_<d>_s<speed>_n<cycles>_"
              "<gas>psi[_with_heat_gun].csv; the test conditions are not in meta")
    return _record(si, path, meta)


def _header_block(lines: list[str], k: int, sep: str, path) -> tuple[dict, int]:
    end = next((j for j in range(k, len(lines)) if lines[j].startswith("***End_of_Header***")), 0)
    if not end:
        raise ValueError(f"{path}: a header block has no '***End_of_Header***' line")
    return {key.strip(): [v for v in vals if v.strip()]
            for key, *vals in (ln.split(sep) for ln in lines[k:end]) if key.strip()}, end + 1


def load_lvm(path, drop_nan: bool = False, allow_gaps: bool = False) -> LvmRecord:
    """Load a one-segment LabVIEW ``.lvm`` file (one ``X_Value`` column; separators per
    its header). ``header``: ``file``, ``channel`` (key -> strings), first ``comment``."""
    lines = Path(path).read_text(encoding="utf-8-sig").splitlines()
    if not lines or not lines[0].startswith("LabVIEW Measurement"):
        raise ValueError(f"{path}: not an .lvm file (line 1 must start 'LabVIEW Measurement')")
    fileh, k = _header_block(lines, 1, "\t", path)
    sep = {"Tab": "\t", "Comma": ","}.get((fileh.get("Separator") or ["Tab"])[0])
    dec = (fileh.get("Decimal_Separator") or ["."])[0]
    xcol = (fileh.get("X_Columns") or ["One"])[0]
    if sep is None or dec not in (".", ",") or sep == dec or xcol != "One":
        raise ValueError(f"{path}: Separator {fileh.get('Separator')}, Decimal_Separator {dec!r}, "
                         f"X_Columns {xcol!r}; allowed: Tab or Comma, '.' or ',' (not both), One")
    chan, k = _header_block(lines, k, sep, path)
    if k >= len(lines) or any(ln.startswith("***End_of_Header***") for ln in lines[k:]):
        raise ValueError(f"{path}: no data, or more than one segment; allowed: one segment")
    names = [c.strip() for c in lines[k].split(sep)]
    ncol = len(names) - (names[-1] == "Comment")
    body = lines[k + 1:]
    while body and not body[-1].strip(sep + " "):
        body.pop()
    rows, cells = _Rows(np.arange(1, len(body) + 1), k + 1), [ln.split(sep) for ln in body]
    short = [i for i, c in enumerate(cells) if len(c) < ncol]
    if short:
        raise ValueError(f"{path}: {rows.at(short[0])} has too few fields; allowed: >= {ncol}")
    raw = {nm: [c[j] for c in cells] for j, nm in enumerate(names[:ncol])}
    data = {nm: _floats(v, nm, rows, dec) for nm, v in raw.items()}
    keep, rows = _finite(data, raw, rows, drop_nan)
    data = {nm: v[keep] for nm, v in data.items()}
    t = data.pop(names[0])
    _check_time(t, names[0], rows, allow_gaps)
    dx = [float(v.replace(dec, ".")) for v in chan.get("Delta_X", [])]
    if dx and abs(np.median(np.diff(t)) - dx[0]) > 1e-3 * dx[0]:
        _warn(f"{path}: header Delta_X = {dx[0]} s but the median {names[0]} step is "
              f"{np.median(np.diff(t)):.6g} s")
    if any(int(s) != len(body) for s in chan.get("Samples", [])):
        _warn(f"{path}: header Samples = {chan['Samples']} but the file has {len(body)} rows")
    labels = chan.get("Y_Unit_Label", [])
    units = {nm: labels[j] if j < len(labels) else "" for j, nm in enumerate(data)}
    comment = next((c[ncol] for c in cells if len(c) > ncol and c[ncol].strip()), "")
    return LvmRecord(t, data, units, {"file": fileh, "channel": chan, "comment": comment},
                     source=str(path), meta={"format": "lvm"})


def load_half_car_drop(path, drop_nan: bool = False) -> LvmRecord:
    """Half-car drop test (``DARKMOONlite/DS-C_B-Half-Car-Rig-Analysis``): channels
    ``sprung_LH``, ``sprung_RH``, ``unsprung_LH``, ``unsprung_RH`` [m], positive up (the
    lifted body reads about +40 mm, then falls), zero at the sensor zero, not equilibrium.
    ``meta``: ``lift`` (centre, lhs), ``motion`` (bounce, roll), ``damper_setting`` (0:
    undamped), ``added_mass`` (0: none; units undocumented), ``test``, ``take``, and
    ``drop_index`` (0-based), ``drop_time_s``: first sample 1 mm off its first-50-ms mean.
    """
    path = Path(path)
    lv = load_lvm(path, drop_nan=drop_nan)
    chans = {}
    for key, name in HALF_CAR_CHANNELS.items():
        unit = lv.units.get(name, "")
        if name not in lv.channels or unit not in UNITS["displacement"]:
            raise ValueError(f"{path}: channel {name!r} with a length unit ("
                             f"{', '.join(UNITS['displacement'])}) is required; got {lv.units}")
        chans[key] = lv.channels[name] * UNITS["displacement"][unit]
        _check_plausible("displacement", name, unit, chans[key])
    meta: dict = {"format": "half_car_drop",
                  "displacement_zero": "sensor zero, not equilibrium"}
    m = HALF_CAR_NAME.match(path.name)
    if m:
        meta.update(lift=m.group(1), motion="bounce" if m.group(1) == "centre" else "roll",
                    damper_setting=int(m.group(3) or 0), added_mass=int(m.group(4) or 0),
                    test=int(m.group(5)), take=int(m.group(6)) if m.group(6) else None)
    else:
        _warn(f"{path.name!r} does not follow <centre|lhs>_<undamped|damped<N>>[_mass<M>]"
              "_test<K>[_<take>].lvm; the test conditions are not in meta")
    n0 = max(2, round(0.05 / lv.dt))  # samples in the first 50 ms
    moved = np.flatnonzero(np.max([np.abs(v - v[:n0].mean()) for v in chans.values()], 0) > 1e-3)
    meta["drop_index"] = int(moved[0]) if moved.size else None
    meta["drop_time_s"] = float(lv.time_s[moved[0]]) if moved.size else None
    return LvmRecord(lv.time_s, chans, dict.fromkeys(chans, "m"), lv.header, str(path), meta)


def split_time_segments(record, n_segments: int = 5, holdout: tuple[int, ...] | None = None,
                        holdout_fraction: float | None = None, mode: str = "interleaved"):
    """Cut ``range(record.n)`` (``record`` may be an int n) into ``n_segments`` contiguous,
    near-equal segments; hold out those in ``holdout``, else k = round(holdout_fraction *
    n_segments) (default 0.3; 1 <= k < n_segments): the last k (``mode="tail"``) or
    segments int((j + 1/2) n_segments / k), j < k (``"interleaved"``). Returns
    (train_idx_list, holdout_idx_list) of 0-based index arrays, disjoint, covering all."""
    n = int(record) if isinstance(record, (int, np.integer)) else record.n
    if mode not in ("interleaved", "tail") or not (
            isinstance(n_segments, (int, np.integer)) and 2 <= n_segments <= n // 2):
        raise ValueError(f"n_segments = {n_segments!r}, mode = {mode!r}; allowed: an integer in "
                         f"[2, n/2 = {n // 2}] and 'interleaved' or 'tail'")
    if holdout is not None:
        hold = sorted({int(h) for h in holdout})
        if holdout_fraction is not None or not 0 < len(hold) < n_segments or not (
                0 <= hold[0] and hold[-1] < n_segments):
            raise ValueError(f"holdout = {holdout!r}; allowed: 1 to {n_segments - 1} distinct "
                             f"segments in [0, {n_segments - 1}], without holdout_fraction")
    else:
        frac = 0.3 if holdout_fraction is None else float(holdout_fraction)
        if not 0.0 < frac < 1.0:
            raise ValueError(f"holdout_fraction = {holdout_fraction!r}; allowed range (0, 1)")
        k = min(max(1, round(frac * n_segments)), n_segments - 1)
        hold = (list(range(n_segments - k, n_segments)) if mode == "tail"
                else [int((j + 0.5) * n_segments / k) for j in range(k)])
    segs = np.array_split(np.arange(n), n_segments)
    return [s for i, s in enumerate(segs) if i not in hold], [segs[i] for i in hold]
