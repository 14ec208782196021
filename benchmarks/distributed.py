"""The multi-host recipe of benchmarks/README.md ("Sharding"), run with local processes.

``python benchmarks/distributed.py [--processes 2] [--seeds 8] [--duration 0.5] [--json F]``
starts ``--processes`` Python processes on this machine, each owning one CPU device and
joined by ``jax.distributed.initialize`` (coordinator on 127.0.0.1, a free port; CPU
collectives: gloo, jax's default), plus one single-process reference run on one device,
and compares the per-seed results (float64). tests/test_distributed.py runs it as a test.

Workload: the seed-003 truck quarter car (Model-1 strut), ISO 8608 class C at 40 km/h,
one road per seed with key ``fold_in(PRNGKey(0), i)`` (i = global seed index, so any
process can make any seed's road), RK4 at dt = 1 ms; per seed the DLC after ``settle`` and
the final state. Each process follows the recipe: ``seed_mesh()`` over the devices of all
processes, only its own seeds' roads, ``jax.make_array_from_process_local_data``,
``many(fn, sharding=mesh)``, ``multihost_utils.process_allgather``; process 0 saves the
gathered results.

Modes (the launcher uses the first two; they are the script's own subcommands):
``worker --process-id I --num-processes P --port N --out DIR``,
``single --out DIR`` (one process, one device, ``many(fn)`` without sharding) and
``launch`` (the default: both, compared; prints a summary, ``--json`` writes it).
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve()
DEFAULTS = dict(seeds=8, duration=0.5, dt=1e-3, settle=0.1, road_class="C", speed=40 / 3.6)
RESULT_FILES = {"worker": "distributed.npz", "single": "single.npz"}


def _jax_setup():
    """Configure JAX before its backend starts: float64, CPU only, one device."""
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    jax.config.update("jax_num_cpu_devices", 1)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    return jax


def make_case(duration, dt, settle, road_class, speed):
    """(params, make_inputs(seed_indices) -> dict of numpy (b, 2N+1), fn(params, inputs))."""
    import jax
    import jax.numpy as jnp

    import trackjax as tj
    from trackjax.metrics import dlc

    params = tj.quarter_car_preset("seed003_truck", strut="model1")
    model = tj.QuarterCar()
    contact = float(params.tire_contact_length)
    k0 = int(round(settle / dt))

    @jax.jit
    def roads(idx):
        def one(i):
            key = jax.random.fold_in(jax.random.PRNGKey(0), i)
            r = tj.quarter_car_road(key, road_class, speed, duration, dt,
                                    contact_length=contact)
            return {"q": r.q, "qdot": r.qdot}

        return jax.vmap(one)(idx)

    def make_inputs(seeds):
        idx = np.asarray(list(seeds), dtype=np.int32)
        return {k: np.asarray(v) for k, v in roads(idx).items()}

    def fn(p, inp):
        sol = tj.simulate(model, p, tj.RoadInput(inp["q"], inp["qdot"]), dt,
                          outputs=("tire_force",), dtype=jnp.float64)
        return dlc(sol.out["tire_force"][k0:], p.static_load()), jnp.stack(sol.y_final)

    return params, make_inputs, fn


def worker(args):
    """One process of the multi-host recipe; process 0 saves the gathered results."""
    jax = _jax_setup()
    t0 = time.perf_counter()
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{args.port}",
                               num_processes=args.num_processes, process_id=args.process_id,
                               initialization_timeout=args.init_timeout)
    t_init = time.perf_counter() - t0  # includes waiting for the other processes
    from jax.experimental import multihost_utils
    from jax.sharding import NamedSharding, PartitionSpec

    from trackjax import many, seed_mesh

    params, make_inputs, fn = make_case(args.duration, args.dt, args.settle, args.road_class,
                                        args.speed)
    mesh = seed_mesh()  # jax.devices(): every device of every process
    spec = NamedSharding(mesh, PartitionSpec("seeds"))
    b = args.seeds
    if b % jax.device_count():
        raise ValueError(f"seeds = {b}: must be a multiple of the {jax.device_count()} devices")
    per = b // jax.process_count()
    lo = jax.process_index() * per  # this process's seeds: lo .. lo+per-1
    local = make_inputs(range(lo, lo + per))  # only its own roads
    glob = jax.tree_util.tree_map(
        lambda x: jax.make_array_from_process_local_data(spec, x, (b,) + x.shape[1:]), local)
    g = many(fn, sharding=mesh)
    t1 = time.perf_counter()
    dlc_, y_final = jax.block_until_ready(g(params, glob))  # compile + run
    t_first = time.perf_counter() - t1
    t1 = time.perf_counter()
    dlc_, y_final = jax.block_until_ready(g(params, glob))
    t_run = time.perf_counter() - t1
    dlc_ = multihost_utils.process_allgather(dlc_, tiled=True)  # (B,) on every process
    y_final = multihost_utils.process_allgather(y_final, tiled=True)
    if jax.process_index() == 0:
        np.savez(Path(args.out) / RESULT_FILES["worker"], dlc=np.asarray(dlc_),
                 y_final=np.asarray(y_final), devices=jax.device_count(),
                 processes=jax.process_count(), local_devices=jax.local_device_count(),
                 init_s=t_init, first_call_s=t_first, run_s=t_run)
    print(f"process {jax.process_index()}/{jax.process_count()}: seeds {lo}..{lo + per - 1}, "
          f"{jax.device_count()} devices, init {t_init:.2f} s, first call {t_first:.2f} s, "
          f"run {t_run:.2f} s", flush=True)


def single(args):
    """The same per-seed function, one process, one device, no sharding."""
    jax = _jax_setup()
    from trackjax import many

    params, make_inputs, fn = make_case(args.duration, args.dt, args.settle, args.road_class,
                                        args.speed)
    inputs = make_inputs(range(args.seeds))
    g = many(fn)
    t1 = time.perf_counter()
    dlc_, y_final = jax.block_until_ready(g(params, inputs))
    t_first = time.perf_counter() - t1
    np.savez(Path(args.out) / RESULT_FILES["single"], dlc=np.asarray(dlc_),
             y_final=np.asarray(y_final), devices=jax.device_count(), first_call_s=t_first)
    print(f"single: {jax.device_count()} device, first call {t_first:.2f} s", flush=True)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind to port 0)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _case_args(case):
    return [f"--{k.replace('_', '-')}={v!r}" if isinstance(v, float) else
            f"--{k.replace('_', '-')}={v}" for k, v in case.items()]


def worker_command(process_id, processes, port, out, init_timeout=120, **case):
    """The command line of worker ``process_id`` of ``processes`` (coordinator port ``port``)."""
    case = {**DEFAULTS, **case}
    return [sys.executable, str(SCRIPT), "worker", f"--process-id={process_id}",
            f"--num-processes={processes}", f"--port={port}", f"--out={out}",
            f"--init-timeout={max(1, int(init_timeout))}", *_case_args(case)]


def subprocess_env():
    """This environment for the subprocesses, CPU only, without XLA_FLAGS (a forced host
    device count there would override each process's one device)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    return env


def run_all(cmds, timeout):
    """Start every command of ``cmds`` (name -> argv) at once and wait for all of them, at
    most ``timeout`` seconds in all; on the deadline every process still running is
    killed. Returns {"returncodes", "stdout", "stderr": name -> ..., "timed_out": [names],
    "wall_s"}."""
    t0 = time.perf_counter()
    procs = {name: subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True, env=subprocess_env())
             for name, cmd in cmds.items()}
    res = {"returncodes": {}, "stdout": {}, "stderr": {}, "timed_out": []}
    try:
        for name, p in procs.items():
            left = max(0.1, timeout - (time.perf_counter() - t0))
            try:
                so, se = p.communicate(timeout=left)
            except subprocess.TimeoutExpired:
                res["timed_out"].append(name)
                for q in procs.values():
                    if q.poll() is None:
                        q.kill()
                so, se = p.communicate()
            res["returncodes"][name] = p.returncode
            res["stdout"][name], res["stderr"][name] = so, se
    finally:
        for q in procs.values():  # an exception above (KeyboardInterrupt): no orphans
            if q.poll() is None:
                q.kill()
                q.wait()
    res["wall_s"] = time.perf_counter() - t0
    return res


def launch(out, *, processes=2, timeout=120.0, **case):
    """Run ``processes`` workers and the single-process reference at once; wait for all.

    Every subprocess gets ``timeout`` seconds in all (then all are killed), so a hang
    fails instead of blocking. Returns :func:`run_all`'s dict plus ``ok`` (no time-out,
    every return code 0), ``port``, ``processes``, ``case`` and, when both result files
    exist, ``distributed`` and ``single`` (their arrays and timings) and ``max_rel_dev``
    (max |distributed - single| / |single| per result).
    """
    case = {**DEFAULTS, **case}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for f in RESULT_FILES.values():
        (out / f).unlink(missing_ok=True)
    port = free_port()
    cmds = {f"worker{i}": worker_command(i, processes, port, out, timeout, **case)
            for i in range(processes)}
    cmds["single"] = [sys.executable, str(SCRIPT), "single", f"--out={out}", *_case_args(case)]
    res = run_all(cmds, timeout)
    res.update(port=port, processes=processes, case=case)
    res["ok"] = not res["timed_out"] and all(rc == 0 for rc in res["returncodes"].values())
    files = {k: out / f for k, f in RESULT_FILES.items()}
    if all(f.exists() for f in files.values()):
        d, s = (dict(np.load(files[k])) for k in ("worker", "single"))
        res["distributed"], res["single"] = d, s
        res["max_rel_dev"] = {k: max_rel_dev(d[k], s[k]) for k in ("dlc", "y_final")}
    return res


def max_rel_dev(a, ref) -> float:
    """max |a - ref| / |ref| (an exact zero in ref counts only if a differs from it)."""
    a, ref = np.asarray(a, float), np.asarray(ref, float)
    return float(np.max(np.abs(a - ref) / np.maximum(np.abs(ref), np.finfo(float).tiny)))


def report(res) -> str:
    lines = [f"{res['processes']} processes + 1 single-process reference: "
             f"{'ok' if res['ok'] else 'FAILED'}, wall {res['wall_s']:.1f} s"]
    if "distributed" in res:
        d, s = res["distributed"], res["single"]
        lines.append(f"distributed: {int(d['processes'])} processes, {int(d['devices'])} "
                     f"devices; init {float(d['init_s']):.2f} s, first call "
                     f"{float(d['first_call_s']):.2f} s, second call {float(d['run_s']):.3f} s")
        lines.append(f"single: first call {float(s['first_call_s']):.2f} s")
        lines.append("max rel. deviation: " + ", ".join(
            f"{k} {v:.1e}" for k, v in res["max_rel_dev"].items()))
        lines.append("dlc per seed: " + " ".join(f"{x:.6g}" for x in d["dlc"]))
    if not res["ok"]:
        for name, err in res["stderr"].items():
            lines.append(f"--- {name} (rc {res['returncodes'][name]}) stderr ---\n{err[-3000:]}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", nargs="?", default="launch", choices=("launch", "worker", "single"))
    ap.add_argument("--process-id", type=int, default=0)
    ap.add_argument("--num-processes", type=int, default=2)
    ap.add_argument("--processes", type=int, default=2, help="launch: worker processes")
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--out", default=None, help="folder for the result files")
    ap.add_argument("--timeout", type=float, default=120.0, help="launch: s for everything")
    ap.add_argument("--init-timeout", type=int, default=120)
    ap.add_argument("--json", default=None, help="launch: write the summary here")
    ap.add_argument("--seeds", type=int, default=DEFAULTS["seeds"])
    ap.add_argument("--duration", type=float, default=DEFAULTS["duration"])
    ap.add_argument("--dt", type=float, default=DEFAULTS["dt"])
    ap.add_argument("--settle", type=float, default=DEFAULTS["settle"])
    ap.add_argument("--road-class", default=DEFAULTS["road_class"])
    ap.add_argument("--speed", type=float, default=DEFAULTS["speed"])
    args = ap.parse_args(argv)
    if args.mode == "worker":
        return worker(args)
    if args.mode == "single":
        return single(args)
    import tempfile

    case = {k: getattr(args, k) for k in DEFAULTS}
    with tempfile.TemporaryDirectory() as tmp:
        res = launch(args.out or tmp, processes=args.processes, timeout=args.timeout, **case)
    print(report(res))
    if args.json:
        from trackjax import write_json

        keep = {k: v for k, v in res.items() if k not in ("stdout", "stderr")}
        write_json(args.json, keep)
    return 0 if res["ok"] and max(res.get("max_rel_dev", {"": 1.0}).values()) <= 1e-12 else 1


if __name__ == "__main__":
    sys.exit(main())
