"""Time histories out: the outputs of chosen road seeds with units and metadata, to a file.

What is written. :func:`simulate_histories` re-runs chosen seeds of a Monte Carlo with
the model's full outputs (the Monte Carlo itself keeps only scalar metrics), on exactly
the road input of each seed (the caller passes the function that builds seed i's input,
the one the Monte Carlo used), keeping every ``save_every``-th step. The result is a
:class:`History`: a time axis ``time`` [s] (t_k = k dt save_every, k = 0 .. N/save_every),
the chosen seeds and, per output, an array of shape (seed, time, *extra) with its unit,
long name and the names of its extra dimensions (per road wheel, per side) from
:data:`OUTPUT_UNITS`, the table of every output of the three vehicle models (collected
from the ``outputs`` docstrings of trackjax.vehicles.quarter_car, .inplane and .platform;
tests/test_histories.py checks that every output a model returns is in it).

Formats, by the file suffix (:func:`write_history`):

* ``.nc``: netCDF through xarray (:func:`to_dataset`), written with the ``scipy`` engine
  (netCDF3 classic: float64 and int32 variables, text attributes), which needs no netCDF4/
  HDF5 C library: scipy is already a dependency, and every netCDF reader (xarray, netCDF4,
  ncdump, MATLAB, ParaView) opens netCDF3. Dimensions ``(seed, time[, side][, wheel])``,
  coordinates ``seed``, ``time`` [s], ``wheel`` (index, front = 0), ``side`` (0 left, 1
  right); each variable carries ``units`` and ``long_name``; global attributes carry the
  metadata (command, vehicle, preset, road, dt, ...) and :func:`trackjax._io.provenance`
  (package versions, git commit; ``provenance`` as a JSON string, and ``git_commit``,
  ``trackjax_version`` on their own).
* ``.csv``: one run (one seed), one column per output component (``gap[3]`` = wheel 3,
  ``travel[1,0]`` = side 1, wheel 0), a commented header (``# key: value`` lines, then
  ``# units: ...`` with one unit per column) before the column-name line. More than one
  seed is an error: use ``.nc``.

:func:`write_metrics_csv` writes the per-seed metrics table (one row per seed, every seed
of the Monte Carlo) with the same kind of header; :func:`metrics_path` is its name next
to a history file (``FILE`` stem + ``_metrics.csv``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

__all__ = ["OUTPUT_UNITS", "History", "simulate_histories", "parse_seeds", "parse_outputs",
           "check_outputs", "to_dataset", "write_history", "read_history_csv",
           "write_metrics_csv", "read_metrics_csv", "metrics_path", "HISTORY_FORMATS"]

HISTORY_FORMATS = (".nc", ".csv")
"""File suffixes :func:`write_history` writes."""

_W = ("wheel",)
_SW = ("side", "wheel")
_HPS = {  # seed-001 HPS unit signals (hydraulics/strut.py HPSUnit.evaluate), per unit
    "cylinder_pressure": ("Pa", "cylinder pressure p_c (absolute)", _W),
    "gas_pressure": ("Pa", "accumulator gas pressure p_g (absolute)", _W),
    "tube_flow": ("m^3/s", "damping-tube flow Q", _W),
    "cavity_volume": ("m^3", "cavity volume of the oil column", _W),
    "gas_temperature": ("K", "gas temperature", _W),
}
OUTPUT_UNITS: dict[str, dict[str, tuple[str, str, tuple[str, ...]]]] = {
    "quarter_car": {  # trackjax.vehicles.quarter_car.QuarterCar.outputs
        "body_acc": ("m/s^2", "body vertical acceleration", ()),
        "axle_acc": ("m/s^2", "axle vertical acceleration", ()),
        "tire_force_dyn": ("N", "dynamic tyre force (minus the static load)", ()),
        "tire_force": ("N", "tyre force (static + dynamic)", ()),
        "strut_force": ("N", "strut force", ()),
        "stroke": ("m", "strut stroke (compression from full extension)", ()),
        "stroke_dyn": ("m", "strut stroke minus the static stroke", ()),
        "stroke_rate": ("m/s", "strut stroke rate", ()),
        "z_b": ("m", "body vertical displacement", ()),
        "z_a": ("m", "axle vertical displacement", ()),
        "road": ("m", "road elevation under the tyre (contact-filtered)", ()),
    },
    "inplane": {  # trackjax.vehicles.inplane.InplaneModel.outputs (per side)
        "hull_acc": ("m/s^2", "hull vertical acceleration at the CG", ()),
        "driver_acc": ("m/s^2", "vertical acceleration at the driver station", ()),
        "pitch_acc": ("rad/s^2", "hull pitch acceleration (nose up)", ()),
        "pitch": ("rad", "hull pitch angle (nose up)", ()),
        "pitch_rate": ("rad/s", "hull pitch rate", ()),
        "z": ("m", "hull bounce at the CG", ()),
        "wheel_acc": ("m/s^2", "road-wheel vertical acceleration", _W),
        "wheel_force": ("N", "pad force of a road wheel (static + dynamic)", _W),
        "wheel_force_dyn": ("N", "wheel force minus the level-ground static load (F)", _W),
        "suspension_force": ("N", "wheel force of one suspension unit", _W),
        "travel": ("m", "wheel travel relative to the hull", _W),
        "stroke": ("m", "unit stroke", _W),
        "stroke_dyn": ("m", "unit stroke minus the static stroke (S)", _W),
        "stroke_rate": ("m/s", "unit stroke rate", _W),
        "gap": ("m", "track-wheel gap (D)", _W),
        "road": ("m", "road elevation under a wheel (track-filtered)", _W),
        "tension": ("N", "track tension (one track)", ()),
        "tension_dyn": ("N", "track tension minus the static tension", ()),
        "span_jump": ("m", "jumping of the sprocket-side track span (W)", ()),
        "loop_length_dyn": ("m", "track loop length minus the static length", ()),
        **_HPS,
    },
    "platform": {  # trackjax.vehicles.platform.PlatformModel.outputs
        "hull_acc": ("m/s^2", "hull vertical acceleration at the CG", ()),
        "pitch_acc": ("rad/s^2", "hull pitch acceleration (nose up)", ()),
        "roll_acc": ("rad/s^2", "hull roll acceleration (left side up)", ()),
        "pitch": ("rad", "hull pitch angle (nose up)", ()),
        "roll": ("rad", "hull roll angle (left side up)", ()),
        "pitch_rate": ("rad/s", "hull pitch rate", ()),
        "roll_rate": ("rad/s", "hull roll rate", ()),
        "z": ("m", "hull bounce at the CG", ()),
        "travel": ("m", "wheel travel relative to the hull", _SW),
        "wheel_force": ("N", "pad force of a road wheel (static + dynamic)", _SW),
        "suspension_force": ("N", "suspension element wheel force", _SW),
        "hysteresis": ("N m", "friction (hysteresis) state of a suspension element", _SW),
        "road": ("m", "road elevation under a wheel (wheel envelope)", _SW),
        "tension": ("N", "track tension per side", ("side",)),
    },
}
"""Unit, long name and extra dimensions of every output of each model kind."""


@dataclasses.dataclass
class History:
    """Saved time histories of some seeds of one model kind.

    kind: "quarter_car" | "inplane" | "platform" (a key of :data:`OUTPUT_UNITS`);
    seeds: the Monte Carlo seed indices, (S,); time: (T,) [s]; data: {output: (S, T, *extra)};
    attrs: metadata (text or numbers) written as global attributes / header lines;
    coords: extra coordinates, e.g. {"station": (("wheel",), array [m], unit, long name)}.
    """

    kind: str
    seeds: tuple[int, ...]
    time: np.ndarray
    data: dict[str, np.ndarray]
    attrs: dict = dataclasses.field(default_factory=dict)
    coords: dict = dataclasses.field(default_factory=dict)

    def units(self, name: str) -> tuple[str, str, tuple[str, ...]]:
        return OUTPUT_UNITS[self.kind][name]


# ----------------------------------------------------------------------------- choices
def parse_seeds(text, n_seeds: int, field: str = "seeds") -> tuple[int, ...]:
    """Seed indices from ``"0,3"`` (or a sequence of ints): each an integer in
    [0, n_seeds - 1], no repeats; ValueError naming ``field`` and the allowed range."""
    parts = [p.strip() for p in text.split(",")] if isinstance(text, str) else list(text)
    out: list[int] = []
    for p in parts:
        try:
            i = int(p)
        except (TypeError, ValueError):
            raise ValueError(f"{field} = {text!r}: {p!r} is not an integer; allowed: "
                             f"comma-separated seed indices in [0, {n_seeds - 1}]") from None
        if not 0 <= i < n_seeds:
            raise ValueError(f"{field} = {text!r}: seed {i} is out of range; allowed: "
                             f"indices in [0, {n_seeds - 1}] (the run has {n_seeds} seeds)")
        if i in out:
            raise ValueError(f"{field} = {text!r}: seed {i} is repeated; allowed: distinct "
                             "indices")
        out.append(i)
    if not out:
        raise ValueError(f"{field} = {text!r} names no seed; allowed: indices in "
                         f"[0, {n_seeds - 1}]")
    return tuple(out)


def parse_outputs(text) -> tuple[str, ...] | None:
    """``"z_b,tire_force"`` -> ("z_b", "tire_force"); None or "all" -> None (every output)."""
    if text is None or (isinstance(text, str) and text.strip() in ("", "all")):
        return None
    names = [s.strip() for s in text.split(",")] if isinstance(text, str) else list(text)
    return tuple(n for n in names if n)


def check_outputs(names, available, field: str = "outputs") -> None:
    """ValueError naming ``field`` and the allowed names when ``names`` has an unknown one."""
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ValueError(f"{field} = {','.join(names)!r}: unknown output(s) "
                         f"{', '.join(unknown)}; allowed: {', '.join(available)}")


# ----------------------------------------------------------------------------- runs
def simulate_histories(kind: str, model, params, inputs_of: Callable[[int], object],
                       seeds: Sequence[int], dt: float, *, outputs=None, save_every: int = 1,
                       attrs: dict | None = None, coords: dict | None = None,
                       field: str = "outputs") -> History:
    """Simulate seeds ``seeds`` again with every output (or ``outputs``), keeping every
    ``save_every``-th step.

    inputs_of(i): the input grid of seed i (the same function, hence the same road, as the
    Monte Carlo's); model, params, dt: as in trackjax.simulate.simulate (RK4). An unknown
    output name raises ValueError naming ``field`` and the model's outputs.
    """
    from trackjax.simulate import simulate

    if kind not in OUTPUT_UNITS:
        raise ValueError(f"kind = {kind!r}; allowed: {', '.join(OUTPUT_UNITS)}")
    if int(save_every) != save_every or save_every < 1:
        raise ValueError(f"save_every = {save_every!r}; allowed: integer >= 1")
    data: dict[str, list] = {}
    ts = None
    for i in seeds:
        sol = simulate(model, params, inputs_of(int(i)), dt, save_every=int(save_every))
        if outputs is not None:
            check_outputs(outputs, tuple(sol.out), field)
        names = tuple(sol.out) if outputs is None else tuple(outputs)
        for n in names:
            data.setdefault(n, []).append(np.asarray(sol.out[n], dtype=float))
        ts = np.asarray(sol.ts, dtype=float)
    for n, v in data.items():
        bad = [int(i) for i, a in zip(seeds, v, strict=True) if not np.all(np.isfinite(a))]
        if bad:
            raise FloatingPointError(f"output {n} of seed(s) {bad} is not finite (the run "
                                     "diverged); allowed: a stable run - reduce dt")
    return History(kind, tuple(int(i) for i in seeds), ts,
                   {k: np.stack(v) for k, v in data.items()}, dict(attrs or {}),
                   dict(coords or {}))


# ----------------------------------------------------------------------------- writers
def _attr(value):
    """A netCDF3-safe attribute: text or a number (None -> "none", dict/list -> JSON)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float | np.integer | np.floating):
        return value
    if isinstance(value, dict | list | tuple):
        from trackjax._io import json_ready

        return json.dumps(json_ready(value))
    return str(value)


def _stamped(attrs: dict) -> dict:
    from trackjax._io import provenance

    prov = attrs.get("provenance") or provenance()
    return {**attrs, "provenance": prov, "git_commit": prov.get("git_commit"),
            "trackjax_version": prov.get("versions", {}).get("trackjax"),
            "command": attrs.get("command", prov.get("command"))}


def to_dataset(history: History):
    """The history as an ``xarray.Dataset`` (module doc: dims, coordinates, attributes)."""
    import xarray as xr

    coords = {
        "seed": ("seed", np.asarray(history.seeds, dtype=np.int32),
                 {"long_name": "road seed index of the Monte Carlo"}),
        "time": ("time", np.asarray(history.time, dtype=float),
                 {"units": "s", "long_name": "time"}),
    }
    variables = {}
    for name, arr in history.data.items():
        unit, long_name, extra = history.units(name)
        dims = ("seed", "time", *extra)
        if arr.ndim != len(dims):
            raise ValueError(f"output {name!r} has shape {arr.shape}; expected dims {dims}")
        variables[name] = (dims, arr, {"units": unit, "long_name": long_name})
        for d, size in zip(extra, arr.shape[2:], strict=True):
            if d not in coords:
                desc = {"wheel": "road-wheel index, front = 0", "side": "0 left, 1 right"}[d]
                coords[d] = (d, np.arange(size, dtype=np.int32), {"long_name": desc})
    for name, (dims, values, unit, long_name) in history.coords.items():
        coords[name] = (dims, np.asarray(values, dtype=float),
                        {"units": unit, "long_name": long_name})
    attrs = {k: _attr(v) for k, v in _stamped(history.attrs).items()}
    attrs["model"] = history.kind
    attrs["Conventions"] = "CF-1.8"
    return xr.Dataset(variables, coords=coords, attrs=attrs)


def _columns(history: History, s: int):
    cols, units, names = [history.time], ["s"], ["time"]
    for name, arr in history.data.items():
        unit = history.units(name)[0]
        a = arr[s].reshape(arr.shape[1], -1)
        idx = list(np.ndindex(*arr.shape[2:]))
        for j, ix in enumerate(idx):
            names.append(name if not ix else f"{name}[{','.join(map(str, ix))}]")
            units.append(unit)
            cols.append(a[:, j])
    return names, units, np.column_stack(cols)


def _header(attrs: dict, title: str) -> list[str]:
    lines = [f"# {title}"]
    for k, v in attrs.items():
        text = _attr(v)
        lines.append(f"# {k}: {text}".replace("\n", " "))
    return lines


def write_history(path, history: History) -> Path:
    """Write ``history`` to ``path`` (``.nc``: netCDF, every seed; ``.csv``: one seed);
    the file is written to a temporary name and moved into place."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in HISTORY_FORMATS:
        raise ValueError(f"save file {str(path)!r} has the suffix {path.suffix!r}; allowed: "
                         f"{', '.join(HISTORY_FORMATS)} (netCDF for any seeds, CSV for one)")
    if suffix == ".csv" and len(history.seeds) != 1:
        raise ValueError(f"save file {path.name!r} is CSV, which holds one run, but "
                         f"{len(history.seeds)} seeds were chosen ({history.seeds}); allowed: "
                         "one seed for .csv, or a .nc file for several")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    if suffix == ".nc":
        to_dataset(history).to_netcdf(tmp, engine="scipy", format="NETCDF3_64BIT")
    else:
        names, units, table = _columns(history, 0)
        attrs = _stamped(history.attrs) | {"model": history.kind, "seed": history.seeds[0]}
        for name, (_, values, unit, _) in history.coords.items():
            attrs[f"{name} [{unit}]"] = [float(v) for v in np.ravel(values)]
        lines = _header(attrs, "trackjax time history (one run)")
        lines += [f"# {n} [{u}]: {_long(history, n)}" for n, u in zip(names, units,
                                                                        strict=True)]
        lines.append("# units: " + ",".join(units))
        lines.append(",".join(names))
        body = "\n".join(",".join(repr(float(x)) for x in row) for row in table)
        tmp.write_text("\n".join(lines) + "\n" + body + "\n")
    tmp.replace(path)
    return path


def _long(history: History, column: str) -> str:
    if column == "time":
        return "time"
    return history.units(column.split("[")[0])[1]


def _read_commented_csv(path):
    attrs, units, header, rows = {}, None, None, []
    for line in Path(path).read_text().splitlines():
        if line.startswith("# units: "):
            units = line[len("# units: "):].split(",")
        elif line.startswith("# ") and ": " in line and header is None:
            k, v = line[2:].split(": ", 1)
            attrs[k] = v
        elif line.startswith("#") or not line.strip():
            continue
        elif header is None:
            header = line.split(",")
        else:
            rows.append([float(x) if x else np.nan for x in line.split(",")])
    table = np.asarray(rows, dtype=float).reshape(len(rows), len(header or ()))
    return attrs, units, header, table


def read_history_csv(path) -> tuple[dict, dict, dict]:
    """(attrs, columns, units) of a CSV written by :func:`write_history`: ``columns`` maps
    each column name to its (T,) array, ``units`` each column name to its unit."""
    attrs, units, header, table = _read_commented_csv(path)
    if header is None or units is None or len(units) != len(header):
        raise ValueError(f"{Path(path).name}: not a trackjax history CSV (no units line "
                         "matching the column names)")
    return (attrs, {n: table[:, j] for j, n in enumerate(header)},
            dict(zip(header, units, strict=True)))


def metrics_path(path) -> Path:
    """The per-seed metrics table next to a history file: FILE stem + ``_metrics.csv``."""
    path = Path(path)
    return path.with_name(f"{path.stem}_metrics.csv")


def write_metrics_csv(path, metrics: dict, units: dict, attrs: dict | None = None) -> Path:
    """Per-seed metrics (``metrics``: {name: (n_seeds,) array}; ``units``: {name: unit})
    as CSV: one row per seed (column ``seed``), units in the commented header; a
    non-finite value (a diverged seed) is an empty cell, never "nan"."""
    path = Path(path)
    names = list(metrics)
    n = len(np.asarray(metrics[names[0]])) if names else 0
    lines = _header(_stamped(dict(attrs or {})), "trackjax per-seed metrics")
    lines.append("# units: " + ",".join(["-"] + [units.get(k, "-") for k in names]))
    lines.append(",".join(["seed", *names]))
    for i in range(n):
        lines.append(",".join([str(i)] + [_cell(np.asarray(metrics[k])[i]) for k in names]))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path


def _cell(x) -> str:
    """A table cell: the float's repr, empty for a non-finite value (never 'nan')."""
    x = float(x)
    return repr(x) if np.isfinite(x) else ""


def read_metrics_csv(path) -> tuple[dict, dict, dict]:
    """(attrs, columns, units) of a table written by :func:`write_metrics_csv`."""
    return read_history_csv(path)
