"""Benchmark: study throughput, measured side by side in one run.

1. Runs per second per core (CPU time of this process, one thread: the shared machine's load inflates wall
   time, not CPU time) of the study's tunnel kind (conex_jsb.study.kinds.run_task: equilibrium, the batch
   loop, metrics) in tasks of 1, 8, 16, 32 and 64 runs, beside the one-by-one loop (simulate_tunnel per run,
   same cases, same recording rate, same metrics). A task of 1 is one run at a time through the same loop;
   the larger tasks are what advancing many runs at once (SIMD lanes, the Python per call shared) gives.
   The requirement: 30,000 runs of 60 s in 600 s on 2 cores, 25 runs/s per core.
2. One worker owning 2 cores: the batch split over 2 threads (the loop releases the GIL).
3. Scaling: the same study on a local pool of 1 and of 2 worker processes (wall time, start-up included),
   and with ``--dask`` on a dask.distributed LocalCluster of 1 and of 2 worker processes.
4. ``--target``: the 1000-run Monte Carlo of 60 s tunnel runs (examples/studies/mc_1000.toml) on 2 local
   workers, timed for real.
5. ``--simd-off``: section 1 again in a child process whose numba compiles without LLVM's loop and SLP
   vectorisers (NUMBA_LOOP_VECTORIZE=0, NUMBA_SLP_VECTORIZE=0, its own cache: it compiles, a few minutes),
   to tell the SIMD lanes from the rest of what batching gives.

    .venv/bin/python bench/bench_study.py [--runs 64] [--duration 60] [--dask] [--target] [--simd-off]

Measured 2026-12-25 on the shared 2-core AMD EPYC (AVX2: 4 doubles a lane group; load 8-14, CPU time), 64
runs of 60 s: see docs/studies.md "Performance", which quotes this script's output.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _study(n: int, duration_s: float, batch_size: int):
    from conex_jsb.study.spec import parse_study
    return parse_study({
        "study": {"name": "bench", "kind": "tunnel", "seed": 5, "samples": n, "batch_size": batch_size},
        "run": {"duration_s": duration_s, "sample_rate_hz": 20.0, "perturb": {"psi_deg": 3.0}},
        "random": {"load.weight_lb": {"dist": "uniform", "low": 2000.0, "high": 4500.0},
                   "rig.cable_length_ft": {"dist": "choice", "values": [12.0, 16.0, 20.0]},
                   "run.airspeed_kt": {"dist": "uniform", "low": 40.0, "high": 130.0}},
        "metrics": {"keep": ["lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"], "window_s": 20.0},
    })


def _timed_study(study, **kw) -> float:
    from conex_jsb.study.runner import run_study
    out = Path(tempfile.mkdtemp(prefix="bench_study_"))
    try:
        t0 = time.perf_counter()
        s = run_study(study, out, progress=False, **kw)
        dt = time.perf_counter() - t0
        assert s.n_run == study.n_cases(), s.text()
        return dt
    finally:
        shutil.rmtree(out, ignore_errors=True)


TASK_SIZES = (1, 8, 16, 32, 64)


def per_core_rates(study, cases, sizes, repeat: int) -> dict:
    """{task size: CPU seconds} of running ``cases`` in tasks of that size on this thread (best of ``repeat``,
    the sizes interleaved)."""
    from conex_jsb.study.kinds import run_task
    best = {b: float("inf") for b in sizes}
    for _ in range(repeat):
        for b in sizes:
            c0 = time.process_time()
            for i in range(0, len(cases), b):
                run_task(study, cases[i:i + b], threads=1)
            best[b] = min(best[b], time.process_time() - c0)
    return best


def print_rates(best: dict, n_runs: int, duration_s: float, one_by_one_cpu_s: float | None = None) -> None:
    """Runs of 60 s per second per core for each task size (CPU seconds ``best`` for ``n_runs`` runs of
    ``duration_s``) and the projected 30,000-run time on 2 cores."""
    def rate(cpu_s):
        return n_runs / cpu_s * (duration_s / 60.0)
    for b, c in best.items():
        print(f"  tasks of {b:3d} runs : {rate(c):7.2f} runs/s/core ({rate(c) / rate(best[min(best)]):4.2f}x tasks of "
              f"{min(best)}) -> 30,000 x 60 s on 2 cores in {30000 / (2 * rate(c)):6.0f} s")
    if one_by_one_cpu_s is not None:
        print(f"  one by one (simulate_tunnel) : {rate(one_by_one_cpu_s):7.2f} runs/s/core")
    top = max(rate(c) for c in best.values())
    print(f"  requirement 25 runs/s/core (30,000 x 60 s in 600 s on 2 cores): {'met' if top >= 25 else 'NOT met'} "
          f"(best {top:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=64, help="runs for the one-worker comparison")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--scaling-runs", type=int, default=200, help="runs for the 1 vs 2 worker comparison")
    ap.add_argument("--dask", action="store_true", help="also measure on a dask.distributed LocalCluster")
    ap.add_argument("--target", action="store_true", help="time the 1000 x 60 s Monte Carlo on 2 workers")
    ap.add_argument("--simd-off", action="store_true", help="also measure section 1 without SIMD vectorisation")
    ap.add_argument("--rates-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rates_only:        # the child of --simd-off
        from conex_jsb.study.kinds import run_task
        study = _study(args.runs, args.duration, 16)
        cases = study.cases()
        run_task(study, cases[:2])
        print_rates(per_core_rates(study, cases, [b for b in TASK_SIZES if b <= args.runs], args.repeat), args.runs,
                    args.duration)
        return

    from conex_jsb.study.kinds import run_task, run_tunnel_one_by_one
    study = _study(args.runs, args.duration, args.batch_size)
    cases = study.cases()
    run_task(study, cases[:2])  # JIT compile / cache load: excluded
    run_tunnel_one_by_one(study, cases[0])
    sizes = [b for b in TASK_SIZES if b <= args.runs]
    rates = per_core_rates(study, cases, sizes, args.repeat)
    c_one = float("inf")
    for _ in range(args.repeat):
        c0 = time.process_time()
        ref = [run_tunnel_one_by_one(study, c) for c in cases]
        c_one = min(c_one, time.process_time() - c0)
    rows = run_task(study, cases, threads=1)
    t_thr = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for i in range(0, len(cases), args.batch_size):
            run_task(study, cases[i:i + args.batch_size], threads=2)
        t_thr = min(t_thr, time.perf_counter() - t0)
    same = sum(a["status"] == b["status"] and (a["status"] != "ok" or all(
        a[m] == b[m] for m in ("lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"))) for a, b in zip(rows, ref))
    n_ok = sum(r["status"] == "ok" for r in rows)

    print(f"{args.runs} tunnel runs of {args.duration:g} s (2K/4K CONEX, random weight, sling, 40-130 kt), "
          f"RK4 dt 0.01 s, metrics from 20 Hz records; {n_ok} ok, {args.runs - n_ok} tumbled or failed")
    print("runs per second per core (CPU time, one thread, best of %d):" % args.repeat)
    print_rates(rates, args.runs, args.duration, c_one)
    print(f"  rows equal to the one-by-one loop's (status and metrics, exactly): {same} of {args.runs}")
    print(f"one worker owning 2 cores (batch split over 2 threads):")
    print(f"  tasks of {args.batch_size:3d}, 2 threads : {t_thr:7.2f} s wall -> {args.runs / t_thr:7.2f} runs/s")
    if args.simd_off:
        env = dict(os.environ, NUMBA_LOOP_VECTORIZE="0", NUMBA_SLP_VECTORIZE="0",
                   NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="bench_study_nosimd_"))
        print("the same without the SIMD vectorisers (a child process compiling anew):", flush=True)
        subprocess.run([sys.executable, __file__, "--rates-only", "--runs", str(args.runs), "--duration",
                        str(args.duration), "--repeat", str(args.repeat)], env=env, check=True)
        shutil.rmtree(env["NUMBA_CACHE_DIR"], ignore_errors=True)

    cores = os.cpu_count() or 1
    scal = _study(args.scaling_runs, args.duration, args.batch_size)
    t1 = _timed_study(scal, workers=1)
    t2 = _timed_study(scal, workers=2)
    print(f"scaling, {args.scaling_runs} runs, local process pool (wall time incl. worker start-up; "
          f"{cores} cores):")
    print(f"  1 worker  : {t1:7.2f} s -> {args.scaling_runs / t1:7.2f} runs/s")
    print(f"  2 workers : {t2:7.2f} s -> {args.scaling_runs / t2:7.2f} runs/s")
    print(f"  speed-up 2 vs 1 workers      : {t1 / t2:7.2f}x")
    rate2 = args.scaling_runs / t2
    if args.dask:
        from distributed import LocalCluster
        times = {}
        for nw in (1, 2):
            with LocalCluster(n_workers=nw, threads_per_worker=1, processes=True, dashboard_address=None,
                              silence_logs=40) as cluster:
                _timed_study(_study(4, 5.0, 2), scheduler=cluster.scheduler_address)  # warm the workers
                times[nw] = _timed_study(scal, scheduler=cluster.scheduler_address)
        print(f"scaling, same runs, dask.distributed LocalCluster (worker processes, warm):")
        print(f"  1 worker  : {times[1]:7.2f} s -> {args.scaling_runs / times[1]:7.2f} runs/s")
        print(f"  2 workers : {times[2]:7.2f} s -> {args.scaling_runs / times[2]:7.2f} runs/s")
        print(f"  speed-up 2 vs 1 workers      : {times[1] / times[2]:7.2f}x")
    projected = 30000 / rate2 * (args.duration / 60.0)
    print(f"projected 30,000 x 60 s runs on 2 local workers (wall, this machine's load): {projected:7.1f} s "
          f"(requirement <= 600 s: {'met' if projected <= 600 else 'NOT met'})")
    if args.target:
        from conex_jsb.study.spec import load_study
        mc = load_study(ROOT / "examples" / "studies" / "mc_1000.toml")
        t = _timed_study(mc, workers=2)
        print(f"measured 1000 x 60 s Monte Carlo (examples/studies/mc_1000.toml), 2 local workers: {t:7.1f} s "
              f"-> {1000 / t:.2f} runs/s (target < 600 s: {'met' if t < 600 else 'NOT met'})")


if __name__ == "__main__":
    main()
