"""Run a parameter study or a Monte Carlo study of the load, on a local pool or a Dask cluster, into Parquet
results (docs/studies.md).

    conex-jsb study STUDY.toml --out results/ [--scheduler tcp://HOST:PORT] [--workers N] [--plot]
    conex-jsb study STUDY.toml --out results/ --plot-only      # redraw the plots of stored results
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _metric_ranges(results: Path, study) -> dict:
    """Each numeric metric's smallest and largest value over the cases that ran (``None`` if none did)."""
    import math

    import pyarrow.parquet as pq
    table = pq.read_table(results)
    ok = [s == "ok" for s in table.column("status").to_pylist()]
    out = {}
    for m in study.metric_names():
        if m not in table.column_names:
            continue
        vals = [v for v, good in zip(table.column(m).to_pylist(), ok)
                if good and isinstance(v, (int, float)) and math.isfinite(v)]
        if vals or m != "min_damping_mode":
            out[m] = {"min": min(vals), "max": max(vals)} if vals else None
    return out


def check_runner_args(args: argparse.Namespace) -> None:
    """``--workers`` and ``--scheduler`` (of study and clearance) in range, or a ValueError naming the flag."""
    if args.workers is not None and not (0 <= args.workers <= 1024):
        raise ValueError(f"--workers = {args.workers} is out of range; allowed: 0 .. 1024 (0 = this process)")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise ValueError(f"--scheduler = {args.scheduler!r} must be a Dask scheduler address like tcp://HOST:8786")


def _run(args: argparse.Namespace) -> int:
    from ..cliutil import emit_json, say
    from ..outfile import check_output_dir
    from .spec import load_study
    study = load_study(args.study)
    check_output_dir(args.out)
    check_runner_args(args)
    out = Path(args.out)
    if not args.plot_only:
        from .runner import run_study
        summary = run_study(study, out, scheduler=args.scheduler, workers=args.workers,
                            progress=not args.no_progress, retry_failed=args.retry_failed)
        say(args, summary.text())
    results = out / "results.parquet"
    plots = []
    if args.plot or args.plot_only:
        if not results.exists():
            print(f"conex-jsb study: error: no results in {out} to plot", file=sys.stderr)
            return 2
        from .envelope import plot_study
        for p in plot_study(results, out / "plots", study.metrics["stable_amplitude_deg"], title=""):
            plots.append(p)
            say(args, f"wrote {p}")
    if args.json:
        doc = {"command": "study", "study": study.name, "kind": study.kind, "out": str(out), "plots": plots}
        if not args.plot_only:
            doc.update(status="ok" if summary.n_failed == 0 else "some cases failed", results=str(summary.results),
                       cases=summary.n_cases, run=summary.n_run, resumed=summary.n_resumed, failed=summary.n_failed,
                       elapsed_s=summary.elapsed_s, where=summary.where)
        if results.exists():
            doc["metrics"] = _metric_ranges(results, study)
        emit_json(doc)
    return 0


def add_study_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``study`` on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("study", help="run a parameter / Monte Carlo study (local pool or Dask cluster)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("study", type=Path, help="study file (TOML); see docs/studies.md")
    p.add_argument("--out", type=Path, default=Path("results"),
                   help="results directory (Parquet); rerunning resumes where it stopped")
    add_runner_args(p)
    p.add_argument("--plot", action="store_true", help="draw the clearance plots into OUT/plots/")
    p.add_argument("--plot-only", action="store_true", help="only draw the plots of the stored results")
    p.add_argument("--retry-failed", action="store_true", help="rerun the cases stored as failed")
    p.set_defaults(func=_run)
    return p


def add_runner_args(p: argparse.ArgumentParser) -> None:
    """Where the runs run (``--scheduler``, ``--workers``), ``--no-progress`` and ``--json``: study and clearance."""
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler instead of a local process pool")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: CPU count; 0 = in this process)")
    from ..cliutil import add_long_command_args
    add_long_command_args(p)
