"""``conex-jsb validate RUN.csv [--json] [--json-file report.json] [--html report.html] [--out DIR]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_validate_parser(subparsers) -> argparse.ArgumentParser:
    from ..cliutil import add_config_args, add_long_command_args
    p = subparsers.add_parser("validate", help="compare a measured run with the model; find missing effects")
    add_config_args(p)
    p.add_argument("run", type=Path, help="measured run: CSV or Parquet with its TOML sidecar, or a conex MCAP log")
    p.add_argument("--json-file", type=Path, default=None, metavar="REPORT.json", help="write the JSON report here")
    p.add_argument("--html", type=Path, default=None, metavar="REPORT.html", help="write the HTML report here")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="write report.json and report.html into DIR")
    p.add_argument("--effects", default=None, help="comma-separated effect names to consider (default: the library)")
    add_long_command_args(p)        # --json: the whole report on stdout instead of the verdict and the table
    p.set_defaults(func=_cmd_validate)
    return p


def _cmd_validate(args) -> int:
    from ..cliutil import emit_json, say, wrote
    from .report import validate, write_html, write_json
    overrides = None
    if args.config is not None:
        from ..config import read_config_file
        from ..schema import flatten
        tree = read_config_file(args.config)
        tree.pop("run", None)
        overrides = flatten(tree)
    effects = [n.strip() for n in args.effects.split(",")] if args.effects else None
    from ..outfile import check_output, check_output_dir
    if args.out is not None:
        check_output_dir(args.out)
    json_path = args.json_file
    for option, path in (("--json-file", json_path), ("--html", args.html)):
        if path is not None:
            check_output(path, option)

    def progress(step):
        best = step.candidates[0] if step.candidates else None
        if best is not None and not args.no_progress:
            print(f"step: best {best.name} ({best.reason})", file=sys.stderr)
    report, run, att = validate(args.run, overrides, effects, progress)     # --json: main() keeps stdout for it
    html_path = args.html
    if args.out is not None:
        json_path = json_path or args.out / "report.json"
        html_path = html_path or args.out / "report.html"
    written = []
    if json_path:
        written.append(write_json(report, json_path))
    if html_path:
        written.append(write_html(report, run, att, html_path))
    if args.json:
        emit_json(report)
        if written:
            say(args, wrote(written))
        return 0
    print(report["verdict"])
    print(summary_table(report))
    if written:
        say(args, wrote(written))
    return 0


def summary_table(report) -> str:
    """The per-channel errors of ``report`` before and after the effects it added, as a text table."""
    from .report import number_text as fmt
    head = f"{'channel':<16} {'NRMS before':>11} {'NRMS after':>11} {'Theil after':>11} {'trim offset after':>20}"
    lines = [head]
    for ch, before in report["baseline"].items():
        after = report["final"][ch]
        off_key = next(k for k in after if k.startswith("trim_offset_"))
        unit = off_key.rpartition("_")[2]
        lines.append(f"{ch:<16} {fmt(before['nrms']):>11} {fmt(after['nrms']):>11} {fmt(after['theil']):>11} "
                     f"{fmt(after[off_key]) + ' ' + unit:>20}")
    lines.append("NRMS: rms residual over the channel's standard deviation (or its instrument resolution, where it "
                 "moves less; 0 perfect); Theil's U: 0 perfect, 1 no skill; --json for the whole report")
    return "\n".join(lines)
