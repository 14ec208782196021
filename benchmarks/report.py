"""Checks, ratios, tables, targets and figures of a harness run (benchmarks/harness.py):
markdown, PNG and the results JSON (``trackjax.write_json``: atomic)."""

from __future__ import annotations

import datetime
import math
import os
import platform
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
BASELINES = ("numba", "numpy", "solve_ivp")
REFERENCE_ORDER = ("numpy", "numba", "trackjax-f64")



def _drop_key(obj, key):
    """Remove ``key`` from every dict nested in ``obj`` (in place)."""
    if isinstance(obj, dict):
        obj.pop(key, None)
        for v in obj.values():
            _drop_key(v, key)
    elif isinstance(obj, list):
        for v in obj:
            _drop_key(v, key)

def machine_info():
    """CPU model (lscpu), cores, library versions, load average, date."""
    info = {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "platform": platform.platform(),
            "date": datetime.datetime.now().isoformat(timespec="seconds"),
            "loadavg_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            key, _, val = line.partition(":")
            if key.strip() in ("Model name", "Thread(s) per core", "Core(s) per socket",
                               "Socket(s)", "L2 cache", "L3 cache"):
                info["lscpu " + key.strip()] = val.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    for mod in ("jax", "jaxlib", "numpy", "scipy", "numba"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = "not installed"
    return info


# ----------------------------------------------------------------------------- checks


def _load(row):
    if "out_file" not in row:
        return None
    with np.load(row["out_file"]) as z:
        return z["metric"], z["state"]


def _dev(res, ref):
    """(max rel. deviation of the metric, max deviation of the final state relative to each
    state variable's largest magnitude over the reference seeds)."""
    (m, y), (mr, yr) = res, ref
    k = m.shape[0]
    dm = float(np.max(np.abs(m / mr[:k] - 1.0)))
    if y.size == 0:
        return dm, None
    scale = np.max(np.abs(yr[:, :k]), axis=1, keepdims=True)
    return dm, float(np.max(np.abs(y - yr[:, :k]) / scale))


def _within(r):
    state_ok = r["state_rtol"] is None or r["state_dev"] is None or \
        r["state_dev"] <= r["state_rtol"]
    return r["dev"] <= r["rtol"] and state_ok


def _check(record):
    """Agreement of every row with the reference at the same B; gradient with/without
    checkpointing. Sets row["dev"], row["state_dev"], row["ok"]; returns all ok."""
    rows = record["rows"]
    outs = {id(r): _load(r) for r in rows}
    all_ok = True
    by_b = {}
    for r in rows:
        by_b.setdefault(r["B"], {})[r["method"]] = r
    refs = {}
    for b, group in by_b.items():
        ref = next((group[n] for n in REFERENCE_ORDER if n in group and outs[id(group[n])]
                    is not None), None)
        refs[b] = ref
        for r in group.values():
            if ref is None or outs[id(r)] is None:
                r["ok"] = "error" not in r or r["error"].startswith("skipped")
                all_ok &= r["ok"]
                continue
            r["reference"] = ref["method"]
            r["dev"], r["state_dev"] = _dev(outs[id(r)], outs[id(ref)])
            r["ok"] = _within(r)
            all_ok &= r["ok"]
    ivp = record.get("ivp")
    if ivp is not None:
        out = _load(ivp)
        big = [refs[b] for b in sorted(refs) if refs[b] is not None and b >= ivp["B"]]
        if out is None or not big:
            ivp["ok"] = False if out is None else None
        else:
            ivp["reference"] = big[-1]["method"]
            ivp["dev"], ivp["state_dev"] = _dev(out, _load(big[-1]))
            ivp["ok"] = _within(ivp)
        all_ok &= bool(ivp["ok"])
    grads = {}
    for r in record["grad_rows"]:
        out = _load(r)
        if out is not None:
            grads.setdefault(r["B"], {})[r["chunk"]] = out[0]
            r["grad"] = out[0].tolist()
        elif not r.get("error", "").startswith("skipped"):
            all_ok = False
    for b, g in grads.items():
        if len(g) == 2:
            plain = g[None]
            ck = next(v for k, v in g.items() if k is not None)
            dev = float(np.max(np.abs(ck - plain)) / np.max(np.abs(plain)))
            for r in record["grad_rows"]:
                if r["B"] == b:
                    r["dev"], r["ok"] = dev, dev <= r["rtol"]
                    all_ok &= r["ok"]
    for r in record["curve"]:
        all_ok &= "error" not in r or r["error"].startswith("skipped")
    all_ok &= _check_layouts(record, refs, grads)
    sh = record.get("sharding")
    if sh is not None:
        all_ok &= bool(sh.get("ok"))
    return all_ok


def _check_layouts(record, refs, grads):
    """State-layout rows: forward against the reference at the same B (metric and final
    state), gradient against the checkpointed gradient of the standard rows (or of the
    first layout) at the same B."""
    ok = True
    first = {}
    for r in record.get("layout_rows", []):
        out = _load(r)
        if out is None:
            r["ok"] = r.get("error", "").startswith("skipped")
            ok &= r["ok"]
            continue
        if r["kind"] == "layout_forward":
            ref = refs.get(r["B"])
            if ref is None:
                r["ok"] = None
                continue
            r["reference"] = ref["method"]
            r["dev"], r["state_dev"] = _dev(out, _load(ref))
            r["ok"] = _within(r)
        else:
            r["grad"] = out[0].tolist()
            ref = next((v for k, v in grads.get(r["B"], {}).items() if k is not None), None)
            if ref is None:
                ref = first.setdefault(r["B"], out[0])
            r["dev"] = float(np.max(np.abs(out[0] - ref)) / np.max(np.abs(ref)))
            r["ok"] = r["dev"] <= r["rtol"]
        ok &= bool(r["ok"])
    return ok


# ----------------------------------------------------------------------------- ratios


def _ivp_rows(record):
    """solve_ivp rows for every B: median per-seed time x B (extrapolated for B > 1)."""
    ivp = record.get("ivp")
    if ivp is None or "run_s" not in ivp:
        return []
    sizes = sorted({r["B"] for r in record["rows"]}) or [1]
    out = []
    for b in sizes:
        r = dict(ivp, B=b, run_s=ivp["run_s"] * b, cpu_s=ivp["cpu_s"] * b,
                 extrapolated=b > 1, timed_seeds=ivp["B"])
        out.append(r)
    return out


def _time_of(rows, method, b, key="run_s"):
    for r in rows:
        if r["method"] == method and r["B"] == b and key in r:
            return r[key]
    return None


def _with_ratios(record):
    n = record["n_steps"]
    rows = _ivp_rows(record) + [r for r in record["rows"]]
    for r in rows:
        if "run_s" not in r:
            continue
        r["seed_steps_per_s"] = r["B"] * n / r["run_s"]
        for base in BASELINES:
            for key, label in (("run_s", "x_"), ("cpu_s", "xcpu_")):
                t = _time_of(rows, base, r["B"], key)
                r[label + base] = t / r[key] if t else None
    return rows


# ----------------------------------------------------------------------------- tables


def _f(x, fmt="{:.3g}", none="—"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return none
    return fmt.format(x)


def _ratio(x):
    return _f(x, "{:.3g}×")


def _forward_table(rows, metric="DLC"):
    head = ("| method | B | compile s | run s | cpu s | seed-steps/s | × numba | × numpy | "
            f"× solve_ivp | peak MB | XLA temp MB | max {metric} rel. dev. | max state dev. |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    for r in sorted(rows, key=lambda r: (r["B"], _order(r["method"]))):
        name = r["method"] + (f" † ({r['timed_seeds']} seeds × B)" if r.get("extrapolated")
                              else "")
        if "run_s" not in r:
            lines.append(f"| {name} | {r['B']} | {r.get('error', '')} |" + " |" * 10)
            continue
        dev = _f(r.get("dev"), "{:.1e}") + ("" if r.get("ok", True) else " **FAIL**")
        lines.append(
            f"| {name} | {r['B']} | {_f(r['compile_s'] or None, '{:.2f}')} | "
            f"{_f(r['run_s'], '{:.4g}')} | {_f(r['cpu_s'], '{:.4g}')} | "
            f"{_f(r['seed_steps_per_s'], '{:.3g}')} | {_ratio(r.get('x_numba'))} | "
            f"{_ratio(r.get('x_numpy'))} | {_ratio(r.get('x_solve_ivp'))} | "
            f"{_f(r.get('peak_mb'), '{:.0f}')} | {_f(r.get('xla_temp_mb'), '{:.0f}')} | {dev} | "
            f"{_f(r.get('state_dev'), '{:.1e}')}{'' if r['state_rtol'] else ' (not checked)'} |")
    return head + "\n".join(lines) + "\n"


def _order(name):
    order = ["solve_ivp", "numpy", "numba", "trackjax-f64", "trackjax-f32"]
    return (order.index(name), name) if name in order else (len(order), name)


def _grad_table(record, fwd_rows):
    head = (f"| gradient of mean {record.get('metric', 'DLC')} | B | compile s | run s | "
            "cpu s | grad / forward | "
            "grad / forward (cpu) | peak MB | XLA temp MB | XLA temp − forward MB | "
            "ckpt vs plain rel. dev. |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    for r in sorted(record["grad_rows"], key=lambda r: (r["B"], r["chunk"] or 0)):
        if "run_s" not in r:
            lines.append(f"| {r['method']} | {r['B']} | {r.get('error', '')} |" + " |" * 8)
            continue
        fwd = _time_of(fwd_rows, "trackjax-f64", r["B"])
        fwd_cpu = _time_of(fwd_rows, "trackjax-f64", r["B"], "cpu_s")
        extra = (r["xla_temp_mb"] - r["xla_temp_fwd_mb"]) if r.get("xla_temp_fwd_mb") else None
        lines.append(
            f"| {r['method']} | {r['B']} | {r['compile_s']:.2f} | {r['run_s']:.4g} | "
            f"{r['cpu_s']:.4g} | {_ratio(r['run_s'] / fwd if fwd else None)} | "
            f"{_ratio(r['cpu_s'] / fwd_cpu if fwd_cpu else None)} | "
            f"{_f(r.get('peak_mb'), '{:.0f}')} | {_f(r.get('xla_temp_mb'), '{:.0f}')} | "
            f"{_f(extra, '{:.1f}')} | {_f(r.get('dev'), '{:.1e}')} |")
    return head + "\n".join(lines) + "\n"


def _curve_table(record):
    if not record["curve"]:
        return ""
    head = ("| duration s | steps N | checkpoint chunk | peak MB | XLA temp MB | "
            "XLA temp − forward MB |\n|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    for r in sorted(record["curve"], key=lambda r: (r["n_steps"], r["chunk"] or 0)):
        extra = (r["xla_temp_mb"] - r["xla_temp_fwd_mb"]) if r.get("xla_temp_fwd_mb") else None
        lines.append(f"| {r['duration']:g} | {r['n_steps']} | {r['chunk'] or 'none'} | "
                     f"{_f(r.get('peak_mb'), '{:.0f}')} | {_f(r.get('xla_temp_mb'), '{:.1f}')} | "
                     f"{_f(extra, '{:.1f}')} |")
    return head + "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- targets


def _targets(record, rows):
    if record["workload"] == "tracked_inplane":
        return _targets_tracked(record, rows)
    out = []

    def speed(method, b, goal, label):
        t_n = _time_of(rows, "numba", b)
        t_m = _time_of(rows, method, b)
        if t_n and t_m:
            c_n, c_m = _time_of(rows, "numba", b, "cpu_s"), _time_of(rows, method, b, "cpu_s")
            out.append((label, f"{t_n / t_m:.2f}× (cpu-time ratio {c_n / c_m:.2f}×)",
                        t_n / t_m >= goal))

    for method, suffix in (("trackjax-f64", ""), ("trackjax-f32", "")):
        goals = {1024: 1.0, 8192: 1.3} if method.endswith("f64") else {1024: 2.0, 8192: 3.0}
        for b, g in goals.items():
            speed(method, b, g, f"{method}{suffix} ≥ {g:g}× numba parallel at B={b}")
    for r in rows:
        if ("sharded" in r["method"] or "chunked" in r["method"]) and r["B"] in (1024, 8192):
            g = (1.0 if r["B"] == 1024 else 1.3) if "f64" in r["method"] else \
                (2.0 if r["B"] == 1024 else 3.0)
            speed(r["method"], r["B"], g, f"(extra) {r['method']} ≥ {g:g}× numba at B={r['B']}")
    out += _ivp_target(record, rows)
    grads = [g for g in record["grad_rows"] if "run_s" in g]
    if grads:
        b = max(g["B"] for g in grads)
        ck = [g for g in grads if g["B"] == b and g["chunk"] is not None]
        plain = [g for g in grads if g["B"] == b and g["chunk"] is None]
        fwd = _time_of(rows, "trackjax-f64", b)
        if ck and fwd:
            ratio = ck[0]["run_s"] / fwd
            cpu = ck[0]["cpu_s"] / _time_of(rows, "trackjax-f64", b, "cpu_s")
            out.append((f"checkpointed gradient ≤ 3× forward (B={b})",
                        f"{ratio:.2f}× (cpu-time ratio {cpu:.2f}×)", ratio <= 3.0))
        if ck and plain:
            c, p = ck[0], plain[0]
            for key, label in (("peak_mb", "process peak"), ("xla_temp_mb", "XLA temp")):
                if c.get(key) and p.get(key):
                    share = c[key] / p[key]
                    out.append((f"checkpointed gradient memory ≤ 2 % of plain, {label} "
                                f"(B={b}, N={record['n_steps']})",
                                f"{100 * share:.1f} % ({c[key]:.0f} / {p[key]:.0f} MB)",
                                share <= 0.02))
            if c.get("xla_temp_fwd_mb") and p.get("xla_temp_fwd_mb"):
                ce = c["xla_temp_mb"] - c["xla_temp_fwd_mb"]
                pe = p["xla_temp_mb"] - p["xla_temp_fwd_mb"]
                out.append((f"(extra) same, reverse-mode memory only (XLA temp − forward temp,"
                            f" B={b})", f"{100 * ce / pe:.1f} % ({ce:.0f} / {pe:.0f} MB)",
                            ce / pe <= 0.02))
    return out


def _ivp_target(record, rows):
    """Target: trackjax-f64 throughput >= 1000x per-seed solve_ivp, at the largest B run."""
    ivp = record.get("ivp")
    best = [r for r in rows if r["method"] == "trackjax-f64" and "run_s" in r]
    if not (ivp and "run_s" in ivp and best):
        return []
    r = max(best, key=lambda r: r["B"])
    ratio = r["seed_steps_per_s"] / (record["n_steps"] / ivp["run_s"])
    return [(f"trackjax-f64 throughput ≥ 1000× per-seed solve_ivp (B={r['B']})",
             f"{ratio:.0f}×", ratio >= 1000)]


def _targets_tracked(record, rows):
    """Targets for the tracked vehicle (same run, ratios at the same B)."""
    out = []
    b = 1024
    t_n, t_m = _time_of(rows, "numba", b), _time_of(rows, "trackjax-f64", b)
    if t_n and t_m:
        c_n, c_m = _time_of(rows, "numba", b, "cpu_s"), _time_of(rows, "trackjax-f64", b, "cpu_s")
        out.append((f"trackjax-f64 ≥ 1× numba parallel at B={b}",
                    f"{t_n / t_m:.2f}× (cpu-time ratio {c_n / c_m:.2f}×)", t_n / t_m >= 1.0))
    for r in rows:
        if r["B"] == b and r["method"] != "trackjax-f64" and r["method"].startswith("trackjax") \
                and "run_s" in r and t_n:
            out.append((f"(extra) {r['method']} ≥ 1× numba at B={b}",
                        f"{t_n / r['run_s']:.2f}×", t_n / r["run_s"] >= 1.0))
    out += _ivp_target(record, rows)
    grads = [g for g in record["grad_rows"] if "run_s" in g]
    ck_all = [g for g in grads if g["chunk"] is not None]
    if ck_all:
        worst = max(g["compile_s"] for g in grads)
        out.append(("compile time of the tracked-vehicle gradient ≤ 10 s (slowest grad row)",
                    f"{worst:.1f} s", worst <= 10.0))
        g = max(ck_all, key=lambda g: g["B"])
        fwd = _time_of(rows, "trackjax-f64", g["B"])
        if fwd:
            cpu = g["cpu_s"] / _time_of(rows, "trackjax-f64", g["B"], "cpu_s")
            out.append((f"checkpointed gradient (4 design parameters) ≤ 3× forward "
                        f"(B={g['B']})", f"{g['run_s'] / fwd:.2f}× (cpu-time ratio "
                        f"{cpu:.2f}×)", g["run_s"] / fwd <= 3.0))
        plain = {p["B"]: p for p in grads if p["chunk"] is None}
        both = [c for c in ck_all if c["B"] in plain]
        if both:
            c = max(both, key=lambda c: c["B"])
            p = plain[c["B"]]
            share = c["xla_temp_mb"] / p["xla_temp_mb"]
            out.append((f"checkpointed gradient memory ≤ 2 % of plain, XLA temp (B={c['B']}, "
                        f"N={record['n_steps']}; largest B where the plain gradient fits)",
                        f"{100 * share:.1f} % ({c['xla_temp_mb']:.0f} / {p['xla_temp_mb']:.0f} "
                        "MB)", share <= 0.02))
    return out


def _targets_table(targets):
    lines = ["| target | measured | met |", "|---|---:|:---:|"]
    lines += [f"| {t} | {v} | {'met' if ok else '**missed**'} |" for t, v, ok in targets]
    return "\n".join(lines) + "\n"


def _machine_md(record):
    m = record["machine"]
    keys = [k for k in m if k.startswith("lscpu")]
    cpu = "; ".join(f"{k[6:]}: {m[k]}" for k in keys) or m["cpu"]
    load = lambda v: "n/a" if v is None else ", ".join(f"{x:.2f}" for x in v)
    return (f"- command: `{record['command']}`\n"
            f"- workload: {record['description']} ({record['n_steps']} steps)\n"
            f"- machine: {cpu}; {m['cores']} cores; {m['platform']}\n"
            f"- versions: python {m['python']}, jax {m['jax']}, jaxlib {m['jaxlib']}, "
            f"numpy {m['numpy']}, scipy {m['scipy']}, numba {m['numba']}\n"
            f"- date: {m['date']}; load average (1, 5, 15 min) at start {load(m['loadavg_start'])}"
            f", at end {load(m.get('loadavg_end'))}\n"
            f"- inputs (roads for all seeds, made once, shared by all rows): "
            f"{record['inputs_s']:.1f} s\n")


def _layout_table(record):
    """Forward and checkpointed gradient per state layout (same physics, same B)."""
    head = ("| state layout | B | carry leaves | forward compile s | forward run s | "
            "grad compile s | grad run s | grad / forward | max dev. |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    leaves = record.get("carry_leaves", {})  # counted from the model by the runner
    by = {}
    for r in record["layout_rows"]:
        by.setdefault((r["B"], r["layout"]), {})[r["kind"]] = r
    lines = []
    for (b, lay), d in by.items():
        f, g = d.get("layout_forward", {}), d.get("layout_gradient", {})
        ratio = g["run_s"] / f["run_s"] if "run_s" in g and "run_s" in f else None
        dev = max([x.get("dev") or 0.0 for x in (f, g)])
        err = "; ".join(x["error"] for x in (f, g) if x.get("error"))
        lines.append(f"| {lay} | {b} | {leaves.get(lay, '?')} | "
                     f"{_f(f.get('compile_s'), '{:.2f}')} | {_f(f.get('run_s'), '{:.4g}')} | "
                     f"{_f(g.get('compile_s'), '{:.2f}')} | {_f(g.get('run_s'), '{:.4g}')} | "
                     f"{_ratio(ratio)} | {dev:.1e}{(' ' + err) if err else ''} |")
    return head + "\n".join(lines) + "\n"


def _markdown(record, rows, targets):
    metric = record.get("metric", "DLC")
    design = ", ".join(record.get("design", ("p0", "a13", "a12", "v0")))
    parts = ["### Machine and command\n", _machine_md(record),
             f"\n### Forward: {metric} per seed\n\n", _forward_table(rows, metric),
             "\n† solve_ivp: median time of one seed (each of the first seeds timed once) × B; "
             "B > 1 is extrapolated, not run.\n"
             "Ratios are speed-ups: time of the baseline at the same B / time of the row "
             "(> 1: the row is faster). run s: wall time, median of the repeats after a "
             "warm-up; cpu s: CPU time of all threads. peak MB: VmHWM during the runs − VmRSS "
             "before them (inputs already set up). Deviations: from the reference (numpy RK4) "
             "at the same B; state: final state, relative to each variable's largest "
             "magnitude.\n",
             f"\n### Reverse mode: gradient of the mean {metric} w.r.t. ({design})\n\n",
             _grad_table(record, rows)]
    if record.get("skipped_sizes"):
        parts += ["\nSizes not run on this machine: " + "; ".join(
            f"B = {s['B']} ({s['reason']})" for s in record["skipped_sizes"]) + ".\n"]
    if record.get("layout_rows"):
        parts += ["\n### State layout of the scan carry (jax issue 40150)\n\n",
                  _layout_table(record)]
    if record["curve"]:
        b = record["curve"][0]["B"]
        parts += [f"\n### Gradient memory vs duration (B = {b})\n\n", _curve_table(record)]
    sh = record.get("sharding")
    if sh is not None:
        parts += ["\n### Sharding check\n\n",
                  f"{sh.get('devices', '?')} host devices vs 1, {sh.get('seeds', '?')} seeds: "
                  f"max rel. DLC deviation {_f(sh.get('max_rel_dev_dlc'), '{:.1e}')} "
                  f"({'ok' if sh.get('ok') else 'FAILED'}).\n"]
    parts += ["\n### Targets\n\n", _targets_table(targets)]
    return "".join(parts)


# ----------------------------------------------------------------------------- figures


def _figures(record, rows, out_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = record["workload"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    methods = sorted({r["method"] for r in rows if "run_s" in r}, key=_order)
    for m in methods:
        pts = sorted((r["B"], r["run_s"]) for r in rows if r["method"] == m and "run_s" in r)
        style = "--" if m == "solve_ivp" else "-"
        ax1.loglog(*zip(*pts, strict=True), style, marker="o",
                   label=m + (" (extrapolated)" if m == "solve_ivp" else ""))
    for label, sel in (("gradient, no checkpoint", lambda r: r["chunk"] is None),
                       ("gradient, √N checkpointing", lambda r: r["chunk"] is not None)):
        pts = sorted((r["B"], r["run_s"]) for r in record["grad_rows"] if sel(r) and "run_s" in r)
        if pts:
            ax2.loglog(*zip(*pts, strict=True), marker="s", label=label)
    pts = sorted((r["B"], r["run_s"]) for r in rows
                 if r["method"] == "trackjax-f64" and "run_s" in r)
    if pts:
        ax2.loglog(*zip(*pts, strict=True), ":", marker="o", color="gray", label="forward f64")
    for ax, title in ((ax1, "forward (DLC per seed)"), (ax2, "reverse mode (trackjax f64)")):
        ax.set_xlabel("seeds B")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    ax1.set_ylabel("run time [s] (median)")
    fig.suptitle(f"{record['description']}", fontsize=9)
    fig.tight_layout()
    time_png = out_dir / f"{name}_time.png"
    fig.savefig(time_png, dpi=120)
    plt.close(fig)
    paths = [time_png]
    curve = [r for r in record["curve"] if "run_s" in r]
    if curve:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for chunked, lab in ((False, "no checkpoint"), (True, "√N checkpointing")):
            sel = sorted((r for r in curve if (r["chunk"] is not None) == chunked),
                         key=lambda r: r["n_steps"])
            n = [r["n_steps"] for r in sel]
            if not n:
                continue
            line, = ax.loglog(n, [r["xla_temp_mb"] for r in sel], "-o",
                              label=f"{lab}: XLA temp")
            ax.loglog(n, [r["xla_temp_mb"] - r["xla_temp_fwd_mb"] for r in sel], "--^",
                      color=line.get_color(), label=f"{lab}: XLA temp − forward temp")
            if all(r.get("peak_mb") for r in sel):
                ax.loglog(n, [r["peak_mb"] for r in sel], ":s", color=line.get_color(),
                          label=f"{lab}: process peak")
        ax.set_xlabel("steps N")
        ax.set_ylabel("memory [MB]")
        ax.set_title(f"gradient memory vs duration, B = {curve[0]['B']}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        mem_png = out_dir / f"{name}_memory.png"
        fig.savefig(mem_png, dpi=120)
        plt.close(fig)
        paths.append(mem_png)
    return paths


# ----------------------------------------------------------------------------- entry


def check_and_report(record, out_dir, update_readme=False):
    """Check agreement, compute ratios and targets, write JSON/markdown/figures; exit code."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    record["machine"]["loadavg_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") \
        else None
    ok = _check(record)
    rows = _with_ratios(record)
    targets = _targets(record, rows)
    record["targets"] = [{"target": t, "measured": v, "met": m} for t, v, m in targets]
    record["all_checks_ok"] = ok
    import trackjax as tj

    md = _markdown(record, rows, targets)
    name = record["workload"]
    tj.write_text(out_dir / f"{name}_results.md", md)
    figs = _figures(record, rows, out_dir)
    shutil.rmtree(record.pop("inputs_dir"), ignore_errors=True)
    record.pop("carry_leaves", None)  # in the layout table; not part of the results JSON
    _drop_key(record, "out_file")  # temporary files of the run: not results
    tj.write_json(out_dir / f"{name}_results.json", record, indent=1)
    if update_readme:
        _update_readme(name, md)
    print(md)
    print("written: " + ", ".join(str(p) for p in [out_dir / f"{name}_results.md", *figs]))
    print("all checks ok" if ok else "SOME CHECKS FAILED")
    return 0 if ok else 1


def _update_readme(name, md):
    begin, end = f"<!-- results:{name}:begin -->", f"<!-- results:{name}:end -->"
    text = README.read_text()
    if begin not in text:
        text += f"\n{begin}\n{end}\n"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    README.write_text(pattern.sub(lambda _: f"{begin}\n{md}{end}", text))


def tracked_unit_comparison(records, out_dir):
    """Per seed-step cost of every row, paper unit ("before") vs default unit ("after"),
    from one harness run; writes OUT_DIR/tracked_unit_comparison.{md,json}."""
    import trackjax as tj

    rows = []
    for unit, rec in records.items():
        n = rec["n_steps"]
        for r in rec["rows"]:
            if "run_s" in r:
                rows.append({"unit": unit, "method": r["method"], "B": r["B"],
                             "us_per_seed_step": 1e6 * r["run_s"] / (r["B"] * n),
                             "cpu_us_per_seed_step": 1e6 * r["cpu_s"] / (r["B"] * n),
                             "dev": r.get("dev"), "ok": r.get("ok")})

    def get(unit, method, b, key="us_per_seed_step"):
        return next((r[key] for r in rows if (r["unit"], r["method"], r["B"]) == (unit, method,
                                                                                     b)), None)

    def f(x, fmt="{:.3g}"):
        return "—" if x is None else fmt.format(x)

    lines = ["| method | B | paper unit µs/seed-step (before) | default unit µs/seed-step "
             "(after) | after / before | paper cpu µs | default cpu µs |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    keys = sorted({(r["B"], r["method"]) for r in rows})
    for b, m in keys:
        t0, t1 = get("paper", m, b), get("default", m, b)
        lines.append(f"| {m} | {b} | {f(t0)} | {f(t1)} | "
                     f"{f(t1 / t0 if t0 and t1 else None, '{:.2f}×')} | "
                     f"{f(get('paper', m, b, 'cpu_us_per_seed_step'))} | "
                     f"{f(get('default', m, b, 'cpu_us_per_seed_step'))} |")
    lines += ["", "| B | unit | trackjax-f64 / numba, wall time (> 1: trackjax slower) | "
              "trackjax-f64 / numba, cpu time |", "|---:|---|---:|---:|"]
    ratios = {}
    for b in sorted({r["B"] for r in rows}):
        for unit in records:
            pair = []
            for key in ("us_per_seed_step", "cpu_us_per_seed_step"):
                tj_t, nb = get(unit, "trackjax-f64", b, key), get(unit, "numba", b, key)
                pair.append(tj_t / nb if tj_t and nb else None)
            ratios[f"{unit}, B={b}"] = {"wall": pair[0], "cpu": pair[1]}
            lines.append(f"| {b} | {unit} | {f(pair[0], '{:.2f}×')} | {f(pair[1], '{:.2f}×')} |")
    rec = records["default"]
    md = ("### Tracked vehicle: paper unit (before) vs default unit (after), one run\n\n"
          f"- command: `{rec['command']}`\n- {rec['n_steps']} steps; µs per seed-step = "
          "run s (median wall time) / (B × steps) × 1e6 (cpu: CPU time of all threads)\n"
          "- load average (1 min) at the start / end: "
          f"{(records['paper']['machine'].get('loadavg_start') or [math.nan])[0]:.3g} / "
          f"{(rec['machine'].get('loadavg_end') or [math.nan])[0]:.3g} on "
          f"{rec['machine'].get('cores', '?')} cores\n\n" + "\n".join(lines) + "\n")
    out_dir = Path(out_dir)
    tj.write_text(out_dir / "tracked_unit_comparison.md", md)
    tj.write_json(out_dir / "tracked_unit_comparison.json",
                  {"command": rec["command"], "n_steps": rec["n_steps"], "rows": rows,
                   "trackjax_over_numba": ratios}, indent=1)
    print(md)
