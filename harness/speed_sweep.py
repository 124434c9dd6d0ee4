"""Full-aircraft speed sweep of the CH-47 host with the slung CONEX: the same job as ``conex-jsb sweep``.

    .venv/bin/python harness/speed_sweep.py --range 0 150 10 --duration 60 --out sweep.json
    .venv/bin/python harness/speed_sweep.py --speeds 60 80 100 --ach lagged-roll --both --out sweep_ach.json

Writes the report JSON (rows + summary: rear-cable slack speed, largest LCO), a CSV table and a PNG of
plots (trim attitude and controls, hook forces, LCO amplitudes, rear-cable slack, hook usage, airframe
motion) beside it. The work is in conex_jsb.host.sweep; this file only parses the arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from conex_jsb.host.cli import add_sweep_parser  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="speed_sweep.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command")
    add_sweep_parser(sub)
    args = ap.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
