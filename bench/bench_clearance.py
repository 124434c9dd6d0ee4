"""Benchmark: clearance throughput, runs per second per core, measured side by side in one process.

The same clearance (one airspeed, a fixed number of samples: no sequential stopping) in each control mode:
open loop (the study's batch kernel) and with the ACH (the closed loop steps the controller between RK4 steps,
one run at a time), in this process (one core). Beside them, the same runs as a plain study
(conex_jsb.study.runner), so what the clearance adds (rounds, the store, the envelope) shows as the difference.

    .venv/bin/python bench/bench_clearance.py [--samples 32] [--duration 60] [--airspeed 90] [--repeat 2]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path


def _clearance(mode: str, samples: int, duration_s: float, airspeed_kt: float):
    from conex_jsb.clearance.spec import parse_clearance
    return parse_clearance({
        "clearance": {"name": f"bench {mode}", "airspeeds_kt": [airspeed_kt], "control": [mode], "seed": 1,
                      "samples_min": samples, "samples_max": samples, "batch_size": 16},
        "base": {"controllers.ach_lagged_roll.on_s": 0.0},
        "run": {"duration_s": duration_s, "perturb": {"psi_deg": 3.0}},
        "metrics": {"window_s": min(20.0, duration_s)},
        "criteria": {"lco_amplitude_deg": {"limit": 4.0, "unit": "deg", "provenance": "estimate: bench"},
                     "peak_hook_travel_ft": {"limit": 2.5, "unit": "ft", "provenance": "estimate: bench"}},
        "uncertain": {"aero.cd_y": {"dist": "uniform", "low": 0.9, "high": 1.3, "provenance": "estimate: bench"}},
    })


def _timed(fn) -> float:
    out = Path(tempfile.mkdtemp(prefix="bench_clearance_"))
    try:
        t0 = time.perf_counter()
        fn(out)
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--airspeed", type=float, default=90.0, help="kt")
    ap.add_argument("--repeat", type=int, default=2, help="alternated repetitions; the best of each is printed")
    args = ap.parse_args()
    from conex_jsb.clearance.run import run_clearance
    from conex_jsb.study.runner import run_study

    warm = _clearance("ach", 2, 2.0, args.airspeed)          # compile the kernels outside the timing
    _timed(lambda out: run_clearance(warm, out, workers=0, progress=False))
    print(f"{args.samples} runs of {args.duration:g} s at {args.airspeed:g} kt, one process (one core):")
    for mode in ("open-loop", "ach"):
        cl = _clearance(mode, args.samples, args.duration, args.airspeed)
        t_cl, t_st = [], []
        for _ in range(args.repeat):       # alternated, best of each: the machine's load varies between them
            t_cl.append(_timed(lambda out: run_clearance(cl, out, workers=0, progress=False)))
            t_st.append(_timed(lambda out: run_study(cl.study, out, workers=0, progress=False)))
        t_cl, t_st = min(t_cl), min(t_st)
        print(f"  {mode:10s} clearance {args.samples / t_cl:7.2f} runs/s ({t_cl:6.1f} s)   as a plain study "
              f"{args.samples / t_st:7.2f} runs/s ({t_st:6.1f} s)   clearance/study time {t_cl / t_st:.2f}")


if __name__ == "__main__":
    main()
