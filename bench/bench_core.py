"""Benchmark: real-time factor of a 600 s 2K tunnel run at 78 kt (table cables, unsteady aero), our numba
kernel beside a plain-numpy reference of the same right-hand side, measured in one run.

    .venv/bin/python bench/bench_core.py [--duration 600] [--numpy-duration 20]

The run is a batch of one of the stepping loop that advances a study's runs together (conex_jsb.sim.integrate.
advance_batch). Measured 2026-12-25 (shared 2-core AMD EPYC, load 10-14, CPU time, 600 s run, best of 3, the two
trees alternated): before the batch loop 0.71 and 0.69 s (850x and 865x real time), with it 0.57 and 0.59 s
(1051x and 1023x; docs/studies.md "Performance").
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from conex_jsb.config import load_config  # noqa: E402
from conex_jsb.load.model import LoadModel  # noqa: E402
from conex_jsb.sim.inputs import AirspeedSchedule  # noqa: E402
from conex_jsb.sim.run import initial_state, simulate_tunnel  # noqa: E402
from conex_jsb.units import kt_to_fps  # noqa: E402
from numpy_reference import rk4_numpy  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--numpy-duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config("conex-2k", overrides={"cable.model": "table", "aero.model": "unsteady"})
    v = kt_to_fps(78.0)
    model = LoadModel(cfg)
    x0 = initial_state(model, v, {"psi_rad": 0.05})
    schedule = AirspeedSchedule(v)

    t0 = time.perf_counter()
    simulate_tunnel(cfg, schedule, 1.0, x0=x0)  # JIT compile (or load the cache): excluded
    compile_s = time.perf_counter() - t0

    best = best_cpu = np.inf
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        simulate_tunnel(cfg, schedule, args.duration, x0=x0)
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    rtf_numba = args.duration / best

    dt = cfg.sim.dt_s
    x = x0.copy()
    n = int(round(args.numpy_duration / dt))
    t0 = time.perf_counter()
    for _ in range(n):
        x = rk4_numpy(x, dt, 0.0, v, model.hooks.r0_e_ft, model.length_ft, model.params)
    numpy_s = time.perf_counter() - t0
    rtf_numpy = args.numpy_duration / numpy_s

    print(f"2K CONEX, 78 kt, table cables, unsteady aero, RK4 dt = {dt} s, recording at "
          f"{cfg.sim.sample_rate_hz:g} Hz")
    print(f"  JIT compile / cache load (excluded)     : {compile_s:8.2f} s")
    print(f"  numba kernel, {args.duration:5.0f} s run (best of {args.repeat}) : {best:8.3f} s  -> "
          f"{rtf_numba:9.0f}x real time")
    print(f"  the same in CPU time (what load on a shared machine moves least): {best_cpu:8.3f} s  -> "
          f"{args.duration / best_cpu:9.0f}x real time")
    print(f"  plain numpy RHS, {args.numpy_duration:5.0f} s run           : {numpy_s:8.3f} s  -> "
          f"{rtf_numpy:9.1f}x real time")
    print(f"  ratio numba / numpy                     : {rtf_numba / rtf_numpy:9.1f}x")
    print(f"  target >= 300x real time on one core    : {'met' if rtf_numba >= 300 else 'NOT met'}")


if __name__ == "__main__":
    main()
