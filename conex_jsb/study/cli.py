"""The ``conex-jsb study`` subcommand (registered by conex_jsb/cli.py through :func:`add_study_parser`).

    conex-jsb study STUDY.toml --out results/ [--scheduler tcp://HOST:PORT] [--workers N] [--plot]
    conex-jsb study STUDY.toml --out results/ --plot-only      # redraw the plots of stored results
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from .spec import load_study
    study = load_study(args.study)
    if args.workers is not None and not (0 <= args.workers <= 1024):
        raise ValueError(f"--workers = {args.workers} is out of range; allowed: 0 .. 1024 (0 = this process)")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ValueError(f"--scheduler = {args.scheduler!r} must be a Dask scheduler address like tcp://HOST:8786")
    out = Path(args.out)
    if not args.plot_only:
        from .runner import run_study
        summary = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress, retry_failed=args.retry_failed)
        print(summary.text())
    results = out / "results.parquet"
    if args.plot or args.plot_only:
        if not results.exists():
            print(f"conex-jsb study: no results in {out} to plot", file=sys.stderr)
            return 2
        from .envelope import plot_study
        for p in plot_study(results, out / "plots", study.metrics["stable_amplitude_deg"], title=""):
            print(f"wrote {p}")
    return 0


def add_study_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``study`` on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("study", help="run a parameter / Monte Carlo study (local pool or Dask cluster)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", type=Path, help="study file (TOML); see docs/studies.md")
    p.add_argument("--out", type=Path, default=Path("results"),
                   help="results directory (Parquet); rerunning resumes where it stopped")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler instead of a local process pool")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: CPU count; 0 = in this process)")
    p.add_argument("--plot", action="store_true", help="draw the clearance plots into OUT/plots/")
    p.add_argument("--plot-only", action="store_true", help="only draw the plots of the stored results")
    p.add_argument("--retry-failed", action="store_true", help="rerun the cases stored as failed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    return p
