"""Benchmark runner: one worker process per (method, B) row, timing, memory, the run record.

Every (method, B) row runs in a fresh worker process (``python benchmarks/runner.py
--worker SPEC``, spawned by :func:`measure`) so that its peak memory is its own: VmHWM of
/proc/self/status during the warm-up and timed runs (reset after set-up and compilation
through ``/proc/self/clear_refs``) minus VmRSS at that reset, i.e. the working memory the
runs add on top of the inputs already in the layout, precision and device the method
wants (set-up). ``tracemalloc`` does not see XLA's allocations; XLA's own buffer
assignment (``compiled.memory_analysis().temp_size_in_bytes``) is reported beside it.

Timing: compile time separately (trace + lower + compile for JAX, the first call on a tiny
input for numba), then one warm-up run and the median of ``repeats`` runs, each ended by
``block_until_ready``; wall time ("run s") and process CPU time of all threads ("cpu s").
solve_ivp is timed one seed at a time on the first ``ivp_seeds`` seeds and scaled by B.

The sharding check (``python benchmarks/runner.py --sharding-check``, run by the harness
in a process with 4 host devices) compares the quarter-car DLC per seed computed with the
seeds split over all devices (``trackjax.simulate_many``) against one device.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from report import machine_info  # noqa: E402
from workloads import WORKLOAD_DEFAULTS, WORKLOADS, SkipRow  # noqa: E402
from workloads.base import mem_available_mb  # noqa: E402

__all__ = ["INPUT_MEMORY_FACTOR", "check_sharding", "measure", "run_row"]

# ----------------------------------------------------------------------------- worker


def _status_mb(field):
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: kB


def _reset_peak():
    """Reset VmHWM to the current RSS (Linux >= 4.0); False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _load_inputs(folder, b, m):
    out = {}
    for path in sorted(Path(folder).glob("input_*.npy")):
        arr = np.load(path, mmap_mode="r")
        out[path.stem[len("input_"):]] = np.array(arr[:b, :m])
    return out


def run_row(spec):
    """Measure one (method, B) row as described by ``spec``; returns the result dict."""
    import jax

    jax.config.update("jax_enable_x64", True)
    wl = WORKLOADS[spec["workload"]](**spec["config"])
    if spec["kind"] == "gradient":
        method = wl.gradient(spec["chunk"])
    elif spec["kind"].startswith("layout_"):
        method = wl.layout_method(spec["layout"], spec["kind"][len("layout_"):], spec["chunk"])
    else:
        method = wl.methods[spec["method"]]
    b = spec["B"]
    inputs = _load_inputs(spec["inputs_dir"], b, 2 * wl.n_steps + 1)
    runs, cpus = [], []
    if not method.per_seed:
        try:
            prep = method.setup(inputs)
        except SkipRow as exc:
            return {"error": str(exc)}
        del inputs
    if method.per_seed:
        preps = [method.setup({k: v[i:i + 1] for k, v in inputs.items()}) for i in range(b)]
        prep = preps[0]
        reset = _reset_peak()
        rss0 = _status_mb("VmRSS")
        outs = []
        for p in preps:
            t0, c0 = time.perf_counter(), time.process_time()
            outs.append(p.run())
            runs.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        metric = np.concatenate([o[0] for o in outs])
        state = np.concatenate([o[1] for o in outs], axis=1)
    else:
        reset = _reset_peak()
        rss0 = _status_mb("VmRSS")
        metric, state = prep.run()  # warm-up
        for _ in range(spec["repeats"]):
            t0, c0 = time.perf_counter(), time.process_time()
            metric, state = prep.run()
            runs.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    hwm = _status_mb("VmHWM")
    out_file = Path(spec["inputs_dir"]) / f"out_{spec['tag']}.npz"
    np.savez(out_file, metric=np.asarray(metric),
             state=np.zeros(0) if state is None else np.asarray(state))
    return {
        "compile_s": prep.compile_s, "runs_s": runs, "cpus_s": cpus,
        "run_s": statistics.median(runs), "cpu_s": statistics.median(cpus),
        "peak_mb": (hwm - rss0) if reset else None, "hwm_mb": hwm, "rss_before_runs_mb": rss0,
        "xla_temp_mb": prep.xla_temp_mb, "xla_temp_fwd_mb": prep.xla_temp_fwd_mb,
        "out_file": str(out_file),
    }


def check_sharding(n_seeds=6, duration=0.5, dt=1e-3, settle=0.1):
    """Quarter-car DLC per seed on all devices vs on one device: (max rel. deviation, info)."""
    import jax

    import trackjax as tj

    wl = WORKLOADS["quarter_car"](duration=duration, dt=dt, settle=settle)
    inputs = wl.make_inputs(n_seeds)
    fn, params = wl.jax_per_seed(np.float64)

    def per_seed_on(devices):
        out = tj.simulate_many(fn, params, inputs, sharding=tj.seed_mesh(devices))
        return jax.tree_util.tree_map(np.asarray, out)

    one = per_seed_on(jax.devices()[:1])
    all_ = per_seed_on(None)
    dev = float(np.max(np.abs(all_[0] / one[0] - 1.0)))
    return dev, {"devices": jax.device_count(), "seeds": n_seeds, "duration_s": duration,
                 "max_rel_dev_dlc": dev,
                 "max_abs_dev_state": float(np.max(np.abs(all_[1] - one[1])))}


# ----------------------------------------------------------------------------- driver


def _spawn(args, env_extra, timeout):
    """Run this file in a new process with ``args``; returns its "RESULT " line as JSON."""
    env = dict(os.environ)
    env.update(dict(env_extra))
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], env=env,
                          capture_output=True, text=True, timeout=timeout)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):]), proc
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-5:]
    raise RuntimeError(f"worker failed (rc {proc.returncode}): " + " | ".join(tail))


def _available(method):
    if method.requires is None:
        return None
    try:
        __import__(method.requires)
    except ImportError:
        return f"skipped: {method.requires} not installed (pip install '.[bench]')"
    return None


def _resolve_defaults(a):
    a = argparse.Namespace(**vars(a))
    for key, val in WORKLOAD_DEFAULTS.get(a.workload, {}).items():
        if getattr(a, key) is None:
            setattr(a, key, val)
    if a.curve_seeds is None:
        a.curve_seeds = 1024
    return a


INPUT_MEMORY_FACTOR = 4.0
"""Sizes whose inputs times this (the worker's copy, device copies, strided views) exceed
MemAvailable are dropped from every row (reported as skipped sizes)."""


def _sizes_too_big(a, wl):
    """Drop the B values whose inputs cannot fit in memory; returns the dropped ones."""
    avail = mem_available_mb()
    if avail is None:
        return []
    per_seed = sum(v.nbytes for v in wl.make_inputs(1).values()) / 2**20
    limit = avail / (INPUT_MEMORY_FACTOR * per_seed)
    dropped = sorted({b for b in [*a.sizes, *a.grad_sizes] if b > limit})
    if dropped:
        print(f"skipping B = {dropped}: inputs {per_seed:.1f} MB/seed x {INPUT_MEMORY_FACTOR:g} "
              f"> {avail:.0f} MB available", flush=True)
        a.sizes = [b for b in a.sizes if b <= limit]
        a.grad_sizes = [b for b in a.grad_sizes if b <= limit]
        if a.curve and a.curve_seeds > limit:
            a.curve = False
    return [{"B": b, "reason": f"inputs {per_seed:.1f} MB/seed x {INPUT_MEMORY_FACTOR:g} > "
             f"{avail:.0f} MB available"} for b in dropped]


def _mb(x):
    return "     n/a" if x is None else f"{x:8.1f}"


def _best_chunk(n):
    import trackjax as tj

    return tj.best_chunk(n)


def _sharding_check(a):
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    dur = min(a.duration, 0.5)
    try:
        info, proc = _spawn(["--sharding-check", "--seeds", "6", "--duration", str(dur)],
                            env.items(), a.timeout)
    except RuntimeError as exc:
        return {"ok": False, "error": str(exc)[-500:]}
    info["ok"] = proc.returncode == 0
    print(f"  sharding check: {info}", flush=True)
    return info


def measure(a):
    """Run every requested row of workload ``a.workload`` (options as the harness CLI's);
    returns the run record (rows, machine, checks)."""
    wl_fn = WORKLOADS[a.workload]
    config = {"duration": a.duration, "dt": a.dt, "settle": a.settle}
    if a.qc_overrides:  # quarter-car preset fields (tire_lift_off, end_stops, ...)
        if a.workload != "quarter_car":
            raise SystemExit("--qc-overrides applies to the quarter_car workload only")
        config["overrides"] = a.qc_overrides
    if a.workload == "tracked":
        config["unit"] = a.tracked_unit
    wl = wl_fn(**config)
    names = list(wl.methods) if a.methods is None else a.methods
    unknown = [m for m in names if m not in wl.methods]
    if unknown:
        raise SystemExit(f"unknown methods {unknown}; allowed: {list(wl.methods)}")
    a = _resolve_defaults(a)
    skipped = _sizes_too_big(a, wl)
    b_max = max([*a.sizes, *a.grad_sizes, *(a.layout_sizes if wl.layouts else ()),
                 a.curve_seeds if a.curve else 0, a.ivp_seeds])
    record = {"workload": wl.name, "description": wl.description, "config": config,
              "n_steps": wl.n_steps, "command": " ".join([Path(sys.executable).name,
                                                          *sys.argv]),
              "machine": machine_info(), "rows": [], "grad_rows": [], "curve": [],
              "metric": wl.metric, "design": list(wl.design), "layout_rows": [],
              "skipped_sizes": skipped}
    tmp = tempfile.mkdtemp(prefix="trackjax_bench_")
    t0 = time.perf_counter()
    inputs = wl.make_inputs(b_max)
    record["inputs_s"] = time.perf_counter() - t0
    for k, v in inputs.items():
        np.save(Path(tmp) / f"input_{k}.npy", v)
    del inputs
    print(f"inputs: {b_max} seeds x {2 * wl.n_steps + 1} half-steps in "
          f"{record['inputs_s']:.1f} s -> {tmp}", flush=True)
    tag = iter(range(10**6))

    def row(kind, method, b, cfg, chunk=None, repeats=a.repeats, layout=None):
        spec = {"workload": a.workload, "config": cfg, "kind": kind, "method": method.name,
                "B": b, "repeats": repeats, "inputs_dir": tmp, "chunk": chunk,
                "tag": next(tag), "layout": layout}
        res = {"method": method.name, "family": method.family, "B": b, "kind": kind,
               "chunk": chunk, "duration": cfg["duration"], "rtol": method.rtol,
               "layout": layout,
               "state_rtol": method.state_rtol, "per_seed": method.per_seed}
        skip = _available(method)
        if skip:
            res["error"] = skip
            print(f"  {method.name:28s} B={b:<5d} {skip}", flush=True)
            return res
        try:
            if a.in_process and not method.env:
                res.update(run_row(spec))
                res["peak_mb"] = None  # shared process: not the row's own peak
            else:
                res.update(_spawn(["--worker", json.dumps(spec)], method.env, a.timeout)[0])
        except Exception as exc:  # keep going; the row shows the failure
            res["error"] = f"failed: {exc}"
        print(f"  {method.name:28s} B={b:<5d} " + (res.get("error") or
              f"compile {res['compile_s']:6.2f} s  run {res['run_s']:8.3f} s  "
              f"cpu {res['cpu_s']:8.3f} s  peak {_mb(res['peak_mb'])} MB"),
              flush=True)
        return res

    if "solve_ivp" in names:
        k = min(a.ivp_seeds, b_max)
        res = row("forward", wl.methods["solve_ivp"], k, config)
        record["ivp"] = res
    for b in a.sizes:
        for name in names:
            if name != "solve_ivp":
                record["rows"].append(row("forward", wl.methods[name], b, config))
    for b in a.grad_sizes:
        for chunk in (None, _best_chunk(wl.n_steps)):
            record["grad_rows"].append(row("gradient", wl.gradient(chunk), b, config, chunk))
    for b in (a.layout_sizes if wl.layouts else ()):
        for lay in wl.layouts:
            chunk = _best_chunk(wl.n_steps)
            for kind in ("forward", "gradient"):
                m = wl.layout_method(lay, kind, chunk)
                record["layout_rows"].append(row("layout_" + kind, m, b, config, chunk,
                                                 layout=lay))
    if record["layout_rows"] and wl.carry_leaves is not None:
        # for the layout table only; check_and_report drops it from the JSON
        record["carry_leaves"] = {lay: wl.carry_leaves(lay) for lay in wl.layouts}
    if a.curve:
        for d in a.curve_durations:
            # same settling fraction as the main run (DLC only; memory does not depend on it)
            cfg = dict(config, duration=d, settle=a.settle * d / a.duration)
            n = int(round(d / a.dt))
            for chunk in (None, _best_chunk(n)):
                same = [r for r in record["grad_rows"] if r["B"] == a.curve_seeds
                        and r["duration"] == d and r["chunk"] == chunk]
                record["curve"].append(dict(same[0]) if same else
                                       row("gradient", wl.gradient(chunk), a.curve_seeds, cfg,
                                           chunk, repeats=1))
                record["curve"][-1]["n_steps"] = n
    if a.sharding_check and wl.name == "quarter_car":  # the tracked rows are checked row by row
        record["sharding"] = _sharding_check(a)
    record["inputs_dir"] = tmp
    return record


# ----------------------------------------------------------------------------- process entry


def main(argv=None):
    """Entry of the processes the driver spawns: one row (``--worker SPEC``, JSON) or the
    sharding check (``--sharding-check``: exit code 1 if the deviation exceeds 1e-12)."""
    ap = argparse.ArgumentParser(description="benchmark worker process: one row, or the "
                                             "sharded == single-device check")
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--worker", metavar="SPEC", help="JSON row spec (written by measure)")
    what.add_argument("--sharding-check", action="store_true",
                      help="quarter-car DLC per seed on all devices vs on one device")
    ap.add_argument("--seeds", type=int, default=6, help="sharding check: seeds (>= 1)")
    ap.add_argument("--duration", type=float, default=0.5,
                    help="sharding check: duration [s] (> 0)")
    a = ap.parse_args(argv)
    if a.worker is not None:
        print("RESULT " + json.dumps(run_row(json.loads(a.worker))), flush=True)
        return 0
    if a.seeds < 1:
        raise ValueError(f"--seeds = {a.seeds}; allowed: an integer >= 1")
    if not a.duration > 0:
        raise ValueError(f"--duration = {a.duration} s; allowed: > 0")
    import jax

    jax.config.update("jax_enable_x64", True)
    dev, info = check_sharding(a.seeds, a.duration, settle=min(0.1, a.duration / 2))
    print("RESULT " + json.dumps(info), flush=True)
    return 0 if dev <= 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
