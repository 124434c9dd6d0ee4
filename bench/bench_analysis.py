"""Benchmark: the 41-airspeed modal sweep (trim + linearization + eigen-analysis, 0-200 kt) against one 60 s
nonlinear tunnel run, measured side by side in one run.

    .venv/bin/python bench/bench_analysis.py
"""

from __future__ import annotations

import time

import numpy as np

from conex_jsb.analysis.sweep import modal_sweep
from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps


def best_of(fn, n=5):
    best = np.inf
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    cfg = load_config("conex-2k")
    speeds = np.linspace(0.0, 200.0, 41)
    modal_sweep(cfg, speeds[:2])  # compile / load caches
    simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0)), 1.0)
    t_modal = best_of(lambda: modal_sweep(cfg, speeds))
    t_run = best_of(lambda: simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0)), 60.0,
                                            perturb={"psi_rad": 0.05}))
    print("2K CONEX, table cables, unsteady aero")
    print(f"  modal sweep, 41 airspeeds 0-200 kt (trim + linearize + eig) : {t_modal * 1e3:8.1f} ms")
    print(f"  one 60 s nonlinear run at 78 kt (incl. its trim)          : {t_run * 1e3:8.1f} ms")
    print(f"  ratio modal sweep / nonlinear run                           : {t_modal / t_run:8.2f}"
          f"  (target < 1: {'met' if t_modal < t_run else 'NOT met'})")


if __name__ == "__main__":
    main()
