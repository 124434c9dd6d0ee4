"""Benchmark: the shipped joint calibration (`conex-jsb calibrate --spec configs/calibration.toml`) against one
evaluation of its targets (trim, linearisation at 91 kt, eigenvalues, ACH margins, slack speed), measured side by
side in one run. Prints the wall time of the whole calibration (global stage, local fits, the front), its number of
model evaluations, the ratio of the whole to one evaluation and the margin to the 30 min budget.

    .venv/bin/python bench/bench_calibration.py            # the full calibration (minutes)
    .venv/bin/python bench/bench_calibration.py --local    # its final stage only: local fits from the shipped result

The calibration runs in one process (one core); the numbers depend on what else the machine is running, so the
script also prints the load average at start and end.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path


from conex_jsb.analysis.calibrate import load_targets, measure, read_spec, run_spec
from conex_jsb.config import load_config

from bench_analysis import best_of   # bench/ is on the path when run as a script

SPEC = Path(__file__).resolve().parent.parent / "configs" / "calibration.toml"
BUDGET_S = 30 * 60.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--local", action="store_true", help="only the final stage: local fits from the default preset")
    args = ap.parse_args()
    spec = read_spec(SPEC)
    targets = load_targets(*spec.targets).targets
    start = load_config(spec.load, overrides=spec.fixed)
    measure(start, targets)   # compile / load the numba caches
    load0 = os.getloadavg()[0]
    t_eval = best_of(lambda: measure(start, targets), 3)
    t0 = time.perf_counter()
    if args.local:
        cal = run_spec(spec, cfg=load_config("conex-2k", overrides=spec.fixed), local_only=True)
    else:
        cal = run_spec(spec)
    t_cal = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    stage = "final stage (local fits from conex-2k)" if args.local else "full calibration (global + local + front)"
    print(f"calibration spec {SPEC.name}: {len(spec.keys)} parameters, {len(targets)} target components")
    print(f"  one evaluation of the targets (best of 3)      : {t_eval:8.2f} s")
    print(f"  {stage:<47s}: {t_cal:8.1f} s ({t_cal / 60:.1f} min), {cal.evaluations} evaluations, "
          f"cost {cal.cost(cal.before):.2f} -> {cal.cost(cal.after):.2f}")
    print(f"  ratio calibration / one evaluation             : {t_cal / t_eval:8.0f}")
    print(f"  seconds per evaluation inside the calibration  : {t_cal / max(cal.evaluations, 1):8.2f}")
    print(f"  budget 30 min                                  : {'met' if t_cal < BUDGET_S else 'NOT met'} "
          f"({t_cal / BUDGET_S:.2f} of it)")
    print(f"  load average (1 min) at start / end            : {load0:.1f} / {load1:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
