"""Benchmark: study throughput, measured side by side in one run.

1. One worker: runs per second of the batch kernel (conex_jsb.sim.batch via the study's tunnel kind) beside
   the one-by-one loop (simulate_tunnel per run, same cases, same recording rate, same metrics).
2. Scaling: the same study on a local pool of 1 and of 2 worker processes (wall time, start-up included),
   and with ``--dask`` on a dask.distributed LocalCluster of 1 and of 2 worker processes.
3. ``--target``: the issue's target, the 1000-run Monte Carlo of 60 s tunnel runs
   (examples/studies/mc_1000.toml) on 2 local workers, timed for real.

    .venv/bin/python bench/bench_study.py [--runs 32] [--duration 60] [--dask] [--target]
"""

from __future__ import annotations

import argparse
import os
import shutil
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=32, help="runs for the one-worker comparison")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--scaling-runs", type=int, default=200, help="runs for the 1 vs 2 worker comparison")
    ap.add_argument("--dask", action="store_true", help="also measure on a dask.distributed LocalCluster")
    ap.add_argument("--target", action="store_true", help="time the 1000 x 60 s Monte Carlo on 2 workers")
    args = ap.parse_args()

    from conex_jsb.study.kinds import run_task, run_tunnel_one_by_one
    study = _study(args.runs, args.duration, args.batch_size)
    cases = study.cases()
    run_task(study, cases[:2])  # JIT compile / cache load: excluded
    run_tunnel_one_by_one(study, cases[0])

    t_batch = t_one = t_thr = float("inf")
    for _ in range(args.repeat):  # interleaved, best of: the machine may be shared
        t0 = time.perf_counter()
        rows = []
        for i in range(0, len(cases), args.batch_size):
            rows += run_task(study, cases[i:i + args.batch_size], threads=1)
        t_batch = min(t_batch, time.perf_counter() - t0)
        t0 = time.perf_counter()
        ref = [run_tunnel_one_by_one(study, c) for c in cases]
        t_one = min(t_one, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i in range(0, len(cases), args.batch_size):
            run_task(study, cases[i:i + args.batch_size], threads=2)
        t_thr = min(t_thr, time.perf_counter() - t0)
    # tumbling runs (LCO > 45 deg) are chaotic: 1e-14 differences in the initial state grow to O(1) there
    bounded = [(a, b) for a, b in zip(rows, ref) if a["status"] == b["status"] == "ok"
               and b["lco_amplitude_deg"] < 45.0]
    worst = max((abs(a["lco_amplitude_deg"] - b["lco_amplitude_deg"]) for a, b in bounded), default=float("nan"))
    n_ok = sum(r["status"] == "ok" for r in rows)

    print(f"{args.runs} tunnel runs of {args.duration:g} s (2K/4K CONEX, random weight, sling, 40-130 kt), "
          f"RK4 dt 0.01 s, metrics from 20 Hz records; {n_ok} ok")
    print("one worker, one core (numba threads = 1):")
    print(f"  batch kernel (batches of {args.batch_size:3d})  : {t_batch:7.2f} s -> {args.runs / t_batch:7.2f} runs/s")
    print(f"  one by one (simulate_tunnel) : {t_one:7.2f} s -> {args.runs / t_one:7.2f} runs/s")
    print(f"  ratio batch / one-by-one     : {t_one / t_batch:7.2f}x   (best of {args.repeat}, interleaved)")
    print(f"one worker owning 2 cores (batch kernel, numba threads = 2, prange over the runs):")
    print(f"  batch kernel, 2 threads      : {t_thr:7.2f} s -> {args.runs / t_thr:7.2f} runs/s  "
          f"({t_one / t_thr:.2f}x the one-by-one loop)")
    print(f"  agreement: worst LCO amplitude difference {worst:.2e} deg over the {len(bounded)} bounded runs "
          f"({n_ok - len(bounded)} tumbling runs are chaotic and excluded)")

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
    projected = 1000 / rate2 * (60.0 / args.duration)
    print(f"projected 1000 x 60 s Monte Carlo on 2 local workers: {projected:7.1f} s "
          f"(target < 600 s: {'met' if projected < 600 else 'NOT met'})")
    if args.target:
        from conex_jsb.study.spec import load_study
        mc = load_study(ROOT / "examples" / "studies" / "mc_1000.toml")
        t = _timed_study(mc, workers=2)
        print(f"measured 1000 x 60 s Monte Carlo (examples/studies/mc_1000.toml), 2 local workers: {t:7.1f} s "
              f"-> {1000 / t:.2f} runs/s (target < 600 s: {'met' if t < 600 else 'NOT met'})")


if __name__ == "__main__":
    main()
