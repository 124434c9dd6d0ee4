"""The ``conex-jsb`` command line: thin subcommands over the library, with progress on long work."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

from .config import LOAD_PRESETS, ConfigError, load_config


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--load", default="conex-2k", choices=LOAD_PRESETS, help="load preset (default conex-2k)")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="partial configuration whose values override the preset's")


def _config_from(args, overrides: dict | None = None):
    return load_config(args.load, args.config, overrides)


def _cmd_config_show(args) -> int:
    cfg = _config_from(args)
    if args.json:
        print(json.dumps(cfg.to_dict(), indent=2))
    else:
        from .config import to_toml
        print(to_toml(cfg.to_dict()), end="")
    return 0


def _progress_bar(total_s: float, enabled: bool):
    """A rich progress bar over simulated seconds when stderr is a terminal; else a no-op."""
    if not enabled or not sys.stderr.isatty():
        return None, None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
    bar = Progress(TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
                   TimeRemainingColumn(), transient=True)
    task = bar.add_task("run", total=total_s)
    return bar, (lambda t: bar.update(task, completed=t))


def _cmd_tunnel(args) -> int:
    from .sim.inputs import HookInput
    from .sim.job import TunnelJob, run_tunnel_job
    from .sim.run import SimulationDiverged, parse_perturbation
    overrides = {}
    if args.cable:
        overrides["cable.model"] = args.cable
    if args.aero:
        overrides["aero.model"] = args.aero
    if args.dt is not None:
        overrides["sim.dt_s"] = args.dt
    if args.sample_rate is not None:
        overrides["sim.sample_rate_hz"] = args.sample_rate
    cfg = _config_from(args, overrides)
    perturb: dict[str, float] = {}
    for text in args.perturb:
        name, value = parse_perturbation(text)
        perturb[name] = perturb.get(name, 0.0) + value
    inp = cfg.section("inputs")
    if args.input != "csv":
        hook_input = HookInput(kind=args.input, **inp)
    else:
        from .runfile import read_run
        if args.input_csv is None:
            raise ConfigError("--input csv needs --input-csv FILE.csv (columns t_s and y_cmd_ft or y_cmd_m)")
        user = read_run(args.input_csv)
        if not user.has("y_cmd"):
            raise ConfigError(f"--input-csv {args.input_csv}: no y_cmd column (e.g. y_cmd_ft)")
        hook_input = HookInput(kind="csv", start_s=inp["start_s"], table_t_s=user.t_s,
                               table_y_cmd_ft=user.channels["y_cmd"])
    for name, value in (("--airspeed", args.airspeed), ("--duration", args.duration)):
        if not (value >= 0 and value < 1e6):
            raise ConfigError(f"{name} = {value!r} is out of range; allowed: [0, 1e6)")
    from .control.cli import controllers_from_args
    job = TunnelJob(cfg, args.airspeed, args.duration, args.airspeed_end, hook_input, perturb,
                    controllers=controllers_from_args(args, cfg))
    bar, progress = _progress_bar(args.duration, not args.no_progress and args.duration >= 30)
    from .telemetry.cli import TelemetryError, telemetry_session
    meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": "tunnel"}
    try:
        # the open-loop run computes its chunks in a nogil numba kernel; controllers step in Python
        with telemetry_session(args, cfg, meta, releases_gil=not job.controllers) as tel, \
                (bar or contextlib.nullcontext()):
            result = run_tunnel_job(job, args.out, progress, on_rows=tel.chunk if tel else None,
                                    on_control_step=tel.control_step if tel else None)
    except TelemetryError as err:
        print(f"conex-jsb tunnel: {err}", file=sys.stderr)
        return 2
    except SimulationDiverged as err:
        print(f"conex-jsb tunnel: {err}\nconex-jsb tunnel: what was recorded is in {args.out}", file=sys.stderr)
        return 3
    print(f"wrote {args.out} ({len(result.t_s)} samples) and {Path(args.out).with_suffix('.toml')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="conex-jsb", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p_cfg = sub.add_parser("config", help="show the effective configuration")
    cfg_sub = p_cfg.add_subparsers(dest="config_command", required=True)
    p_show = cfg_sub.add_parser("show", help="print the effective configuration in the preset schema")
    _add_config_args(p_show)
    p_show.add_argument("--json", action="store_true", help="JSON instead of TOML")
    p_show.set_defaults(func=_cmd_config_show)

    p_t = sub.add_parser("tunnel", help="simulate the isolated load in the wind tunnel rig")
    _add_config_args(p_t)
    p_t.add_argument("--airspeed", type=float, default=78.0, help="full-scale airspeed, kt (ramp start)")
    p_t.add_argument("--airspeed-end", type=float, default=None, help="ramp the airspeed linearly to this, kt")
    p_t.add_argument("--duration", type=float, default=60.0, help="simulated time, s")
    p_t.add_argument("--out", type=Path, default=Path("run.csv"), help="output run file, .csv or .parquet (sidecar TOML beside it)")
    p_t.add_argument("--cable", choices=("linear", "table", "hysteretic"), default=None,
                     help="cable model for all four cables (default: config, table)")
    p_t.add_argument("--aero", choices=("static", "unsteady"), default=None,
                     help="yaw aerodynamics (default: config, unsteady)")
    p_t.add_argument("--input", choices=("none", "step", "doublet", "sweep", "csv"), default="none",
                     help="forward hook input; parameters in the config's [inputs]")
    p_t.add_argument("--input-csv", type=Path, default=None, help="user command for --input csv")
    p_t.add_argument("--perturb", action="append", default=[], metavar="NAME_UNIT=VALUE",
                     help="initial perturbation, repeatable, e.g. --perturb psi_deg=3 --perturb y_ft=1")
    p_t.add_argument("--sample-rate", type=float, default=None, help="recording rate, Hz (default 100)")
    p_t.add_argument("--dt", type=float, default=None, help="integration step, s (default 0.01)")
    p_t.add_argument("--no-progress", action="store_true", help="no progress bar")
    p_t.set_defaults(func=_cmd_tunnel)
    from .control.cli import add_controller_args, add_design_ach_parser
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
    add_analysis_parsers(sub, _add_config_args)
    add_fly_parser(sub)
    add_sweep_parser(sub)
    add_validate_parser(sub)
    add_study_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return 0
    except (ConfigError, ValueError) as err:
        print(f"conex-jsb {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
