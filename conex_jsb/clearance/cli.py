"""Clear a load: the airspeed to which it may be flown in each control mode at the confidence asked, with the
uncertainty of its estimates and of a validation report carried into the runs (docs/clearance.md).

    conex-jsb clearance SPEC.toml --out DIR [--scheduler tcp://HOST:PORT] [--workers N]

Writes DIR/clearance.md (opening with the sentence the clearance engineer signs), clearance.json,
clearance.png, results.parquet (every run) and samples.parquet. Started again on the same DIR it continues
where it stopped and redoes no finished run.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from ..cliutil import emit_json, say
    from ..outfile import check_output_dir
    from ..study.cli import check_runner_args
    from .outputs import clearance_doc, write_outputs
    from .run import run_clearance
    from .spec import load_clearance
    cl = load_clearance(args.spec)
    check_output_dir(args.out)
    check_runner_args(args)
    summary = run_clearance(cl, args.out, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress)
    files = write_outputs(cl, summary)
    doc = clearance_doc(cl, summary)
    say(args, doc["sentence"])
    say(args, summary.text())
    if args.json:
        emit_json({"command": "clearance", "out": str(args.out), "files": [str(f) for f in files],
                   **{k: doc[k] for k in ("sentence", "cleared_kt", "runs", "run_now", "resumed", "runs_per_s",
                                          "where", "boundary")},
                   "failed_runs": len(doc["failed_runs"])})
    return 0


def add_clearance_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``clearance`` on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("clearance", help="the airspeed envelope of a load at a confidence, with the "
                              "uncertainty carried (local pool or Dask cluster)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", type=Path, help="clearance file (TOML); see docs/clearance.md")
    p.add_argument("--out", type=Path, default=Path("clearance"),
                   help="output directory; rerunning continues where it stopped")
    from ..study.cli import add_runner_args
    add_runner_args(p)
    p.set_defaults(func=_run)
    return p
