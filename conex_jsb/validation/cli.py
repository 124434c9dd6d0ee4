"""``conex-jsb validate RUN.csv [--json report.json] [--html report.html] [--out DIR]``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_validate_parser(subparsers) -> argparse.ArgumentParser:
    from ..cliutil import add_config_args
    p = subparsers.add_parser("validate", help="compare a measured run with the model; find missing effects")
    add_config_args(p)
    p.add_argument("run", type=Path, help="measured run: CSV or Parquet with its TOML sidecar, or a conex MCAP log")
    p.add_argument("--json", type=Path, default=None, metavar="REPORT.json", help="write the JSON report here")
    p.add_argument("--html", type=Path, default=None, metavar="REPORT.html", help="write the HTML report here")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="write report.json and report.html into DIR")
    p.add_argument("--effects", default=None, help="comma-separated effect names to consider (default: the library)")
    p.set_defaults(func=_cmd_validate)
    return p


def _cmd_validate(args) -> int:
    from ..runfile import RunFileError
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
    for option, path in (("--json", args.json), ("--html", args.html)):
        if path is not None:
            check_output(path, option)

    def progress(step):
        best = step.candidates[0] if step.candidates else None
        if best is not None:
            print(f"step: best {best.name} ({best.reason})", file=sys.stderr)
    try:
        report, run, att = validate(args.run, overrides, effects, progress)
    except RunFileError as err:
        print(f"conex-jsb validate: error: {err}", file=sys.stderr)
        return 2
    json_path, html_path = args.json, args.html
    if args.out is not None:
        json_path = json_path or args.out / "report.json"
        html_path = html_path or args.out / "report.html"
    if json_path:
        write_json(report, json_path)
    if html_path:
        write_html(report, run, att, html_path)
    if not json_path:
        from .report import _json_safe
        print(json.dumps(_json_safe({k: report[k] for k in ("baseline", "effects_added", "final", "verdict")}),
                         indent=2))
    else:
        print(report["verdict"])
    return 0
