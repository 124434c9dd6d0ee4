#!/usr/bin/env python3
"""The isolated-load regression: the CONEX under the JSBSim host, airframe locked to its trimmed flight, against
the tunnel results of the same rig (conex_jsb.host.regression.compare). For each case of
harness/locked_regression.toml it prints one row per channel: the worst |coupled - tunnel| over the run, when
it happened, both values there, the tolerance and PASS or FAIL. Exit status 1 when a channel fails.

    .venv/bin/python harness/locked_regression.py                    # every case
    .venv/bin/python harness/locked_regression.py --case lco-78kt    # one
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from conex_jsb.config import DEFAULT_LOAD, load_config
from conex_jsb.host.regression import CHANNELS, compare
from conex_jsb.schema import read_toml
from conex_jsb.sim.run import parse_perturbation

CASES = Path(__file__).with_suffix(".toml")


def table(comparison, tolerance: dict[str, float]) -> tuple[list[str], bool]:
    """The rows of one case (text) and whether every channel passed."""
    rows = [f"  {'channel':>14s}  {'worst |dev|':>11s}  {'at t (s)':>8s}  {'coupled':>11s}  {'tunnel':>11s}  "
            f"{'tolerance':>9s}  result"]
    ok = True
    for ch in CHANNELS:
        dev = np.abs(comparison.coupled[ch] - comparison.tunnel[ch])
        i = int(np.argmax(dev))
        tol = float(tolerance.get(ch, tolerance["default"]))
        passed = bool(dev[i] <= tol)
        ok &= passed
        rows.append(f"  {ch:>14s}  {dev[i]:11.3e}  {comparison.t_s[i]:8.2f}  {comparison.coupled[ch][i]:11.5g}  "
                    f"{comparison.tunnel[ch][i]:11.5g}  {tol:9.1e}  {'PASS' if passed else 'FAIL'}")
    return rows, ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", default=None, help="run only this case (repeatable)")
    ap.add_argument("--n-sub", type=int, default=4, help="load RK4 sub-steps per JSBSim step")
    args = ap.parse_args(argv)
    cases = read_toml(CASES, "regression cases")["case"]
    unknown = set(args.case or ()) - {c["name"] for c in cases}
    if unknown:
        print(f"locked_regression: unknown case {sorted(unknown)[0]!r}; allowed: "
              f"{', '.join(c['name'] for c in cases)}", file=sys.stderr)
        return 2
    failed = []
    for case in cases:
        if args.case and case["name"] not in args.case:
            continue
        perturb = dict(parse_perturbation(f"{k}={v}") for k, v in case["perturb"].items())
        c = compare(case["airspeed_kt"], case["duration_s"], perturb, cfg=load_config(case.get("load", DEFAULT_LOAD)),
                    n_sub=args.n_sub)
        rows, ok = table(c, case["tolerance"])
        print(f"\n{case['name']}: {case['airspeed_kt']:g} kt, {case['duration_s']:g} s, perturbation "
              f"{case['perturb'] or 'none'}: {'PASS' if ok else 'FAIL'}")
        print("\n".join(rows))
        if not ok:
            failed.append(case["name"])
    print(f"\n{'FAIL: ' + ', '.join(failed) if failed else 'PASS: every channel of every case'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
