"""The ``conex-jsb`` command line: thin subcommands over the library, with progress on long work.

An expected failure (bad input, a missing aircraft or file, an output that cannot be written, a trim that
does not converge: the types of conex_jsb/errors.py) is one line on stderr naming its cause, exit 2; a
diverged run exits 3 and keeps what it recorded. ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from .cliutil import (Parser, add_config_args, add_long_command_args, config_from, emit_json, perturbations,
                      progress_bar, stdout_for_json, wrote)
from .config import CHOICES, ConfigError
from .errors import EXPECTED
from .outfile import add_force_arg
from .schema import LOAD_AIRSPEED, TUNNEL_DURATION, check


def _cmd_config_show(args) -> int:
    cfg = config_from(args)
    if args.json:
        print(json.dumps(cfg.to_dict(), indent=2))
    else:
        from .schema import to_toml
        print(to_toml(cfg.to_dict()), end="")
    return 0


def _cmd_tunnel(args) -> int:
    from .sim.inputs import HookInput
    from .sim.job import TunnelJob, run_tunnel_job
    from .sim.run import SimulationDiverged
    given = {"cable.model": args.cable, "aero.model": args.aero, "sim.dt_s": args.dt,
             "sim.sample_rate_hz": args.sample_rate}
    cfg = config_from(args, {k: v for k, v in given.items() if v is not None})
    perturb = perturbations(args.perturb)
    inp = cfg.section("inputs")
    if args.input != "csv":
        hook_input = HookInput(kind=args.input, **inp)
    else:
        from .runfile import read_hook_command
        t_s, y_cmd_ft = read_hook_command(args.input_csv)
        hook_input = HookInput(kind="csv", start_s=inp["start_s"], table_t_s=t_s, table_y_cmd_ft=y_cmd_ft)
    for name, value in (("--airspeed", args.airspeed), ("--airspeed-end", args.airspeed_end)):
        if value is not None:
            check(name, value, LOAD_AIRSPEED)
    check("--duration", args.duration, TUNNEL_DURATION)
    from .analysis.summary import run_summary
    from .control.cli import controllers_from_args
    from .outfile import check_run_output
    check_run_output(args.out, args.force)
    declared = None
    if args.hidden is not None:        # fly the hidden values, declare the model without them
        from .config import load_config, read_config_file
        from .schema import flatten
        load_config(args.load, args.hidden)        # its bad key or value named with the file, before the run
        declared, cfg = cfg, cfg.replace(flatten(read_config_file(args.hidden)))
    job = TunnelJob(cfg, args.airspeed, args.duration, args.airspeed_end, hook_input, perturb,
                    controllers=controllers_from_args(args, cfg), declared=declared)
    bar, progress = progress_bar(args.duration, not args.no_progress and args.duration >= 30)
    from .telemetry.cli import telemetry_session
    meta = {"config": (declared or cfg).to_dict(), "load_name": cfg.load_name, "mode": "tunnel"}
    try:
        with telemetry_session(args, cfg, meta) as tel, \
                (bar or contextlib.nullcontext()):
            result = run_tunnel_job(job, args.out, progress, on_rows=tel.chunk if tel else None,
                                    on_control_step=tel.control_step if tel else None)
    except SimulationDiverged as err:
        print(f"conex-jsb tunnel: {err}\nconex-jsb tunnel: what was recorded is in {args.out}", file=sys.stderr)
        if args.json:
            emit_json({"command": "tunnel", **run_summary(args.out, "diverged", 30.0, t_fail_s=err.t_s,
                                                          reason=err.reason)})
        return 3
    status = result.meta["status"]
    tumble = {k: result.meta[k] for k in ("t_tumble_s", "verdict")} if status == "tumbled" else {}
    written = [Path(args.out), Path(args.out).with_suffix(".toml")] + ([Path(args.mcap)] if args.mcap else [])
    if args.json:
        emit_json({"command": "tunnel", **run_summary(args.out, status, 30.0, airspeed_kt=args.airspeed,
                                                      duration_s=args.duration, load=cfg.load_name,
                                                      written=written, **tumble)})
    else:
        print(wrote([f"{args.out} ({len(result.t_s)} samples)", *written[1:]]))
        if tumble:
            print(f"the load {tumble['verdict']}: no limit cycle is read from this run")
    return 0


DESCRIPTION = ("A CONEX cargo container in a dual-point sling under a CH-47-like tandem helicopter, for the JSBSim\n"
               "simulator: the load in the wind tunnel and under the flying aircraft, its analysis and controllers.")
EPILOG = ("exit status: 0 done; 2 bad input or a run that cannot start (one line on stderr naming the cause;\n"
          "--debug shows the traceback); 3 a run diverged (what it recorded is kept); 4 a sweep in which some\n"
          "speeds have no result")


def build_parser() -> argparse.ArgumentParser:
    from .sim.inputs import INPUT_KINDS
    parser = Parser(prog="conex-jsb", description=DESCRIPTION, epilog=EPILOG,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"conex-jsb {_version()}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of a failure")
    sub = parser.add_subparsers(dest="command", required=True)

    p_cfg = sub.add_parser("config", help="show the effective configuration")
    cfg_sub = p_cfg.add_subparsers(dest="config_command", required=True)
    p_show = cfg_sub.add_parser("show", help="print the effective configuration in the preset schema")
    add_config_args(p_show)
    p_show.add_argument("--json", action="store_true", help="JSON instead of TOML")
    p_show.set_defaults(func=_cmd_config_show)

    p_t = sub.add_parser("tunnel", help="simulate the isolated load in the wind tunnel rig")
    add_config_args(p_t)
    p_t.add_argument("--airspeed", type=float, default=78.0, help="full-scale airspeed, kt (ramp start)")
    p_t.add_argument("--airspeed-end", type=float, default=None, help="ramp the airspeed linearly to this, kt")
    p_t.add_argument("--duration", type=float, default=60.0, help="simulated time, s")
    p_t.add_argument("--out", type=Path, default=Path("run.csv"), help="output run file, .csv or .parquet (sidecar TOML beside it)")
    p_t.add_argument("--cable", choices=CHOICES["cable.model"], default=None,
                     help="cable model for all four cables (default: the configuration's cable.model)")
    p_t.add_argument("--aero", choices=CHOICES["aero.model"], default=None,
                     help="yaw aerodynamics (default: the configuration's aero.model)")
    p_t.add_argument("--input", choices=INPUT_KINDS, default="none",
                     help="forward hook input; parameters in the config's [inputs]")
    p_t.add_argument("--input-csv", type=Path, default=None, help="user command for --input csv")
    p_t.add_argument("--perturb", action="append", default=[], metavar="NAME_UNIT=VALUE",
                     help="initial perturbation, repeatable, e.g. --perturb psi_deg=3 --perturb y_ft=1")
    p_t.add_argument("--sample-rate", type=float, default=None, help="recording rate, Hz (default: the configuration's sim.sample_rate_hz)")
    p_t.add_argument("--dt", type=float, default=None, help="integration step, s (default: the configuration's sim.dt_s)")
    p_t.add_argument("--hidden", type=Path, default=None, metavar="FILE.toml",
                     help="a partial configuration the run flies but its sidecar does not declare: a measured run "
                          "with a hidden effect, for trying `conex-jsb validate` (docs/validation.md)")
    add_force_arg(p_t)
    add_long_command_args(p_t)
    p_t.set_defaults(func=_cmd_tunnel)
    from .control.cli import add_controller_args
    from .host.design_cli import add_design_ach_parser
    from .telemetry.cli import add_log_parser, add_monitor_parser, add_telemetry_args
    add_controller_args(p_t)
    add_telemetry_args(p_t)
    add_design_ach_parser(sub)
    add_monitor_parser(sub)
    add_log_parser(sub)

    from .analysis.cli import add_analysis_parsers
    from .host.cli import add_fly_parser, add_sweep_parser
    from .study.cli import add_study_parser
    from .validation.cli import add_validate_parser
    add_analysis_parsers(sub)
    add_fly_parser(sub)
    add_sweep_parser(sub)
    add_validate_parser(sub)
    add_study_parser(sub)
    from .clearance.cli import add_clearance_parser
    add_clearance_parser(sub)
    return parser


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("conex-jsb")
    except PackageNotFoundError:     # run from a source tree that was never installed
        from . import __version__
        return f"{__version__} (not installed)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with stdout_for_json(getattr(args, "json_summary", False) and args.json):
            return args.func(args)
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return 0
    except EXPECTED as err:
        if args.debug:
            raise
        message = " ".join(str(err).split()) or type(err).__name__     # one line, whatever the message holds
        print(f"conex-jsb {args.command}: error: {message}", file=sys.stderr)
        return 2
    finally:
        # the interpreter's exit would walk numba's ~1e5 objects (~0.3 s, bench/bench_startup.py); frozen, it skips them
        import gc
        gc.freeze()


if __name__ == "__main__":   # python -m conex_jsb.cli: run the package's module, not this __main__ copy of it
    from conex_jsb.cli import main as _main
    sys.exit(_main())
