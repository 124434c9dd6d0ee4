"""The ``conex-jsb fly`` and ``conex-jsb sweep`` subcommands (registered by conex_jsb/cli.py through
:func:`add_fly_parser` and :func:`add_sweep_parser`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..schema import FLIGHT_AIRSPEED, FLIGHT_DURATION, Field, check
from .flight_job import FlightDiverged, fly, prepare_flight

DEFAULT_RANGE_KT = (0.0, FLIGHT_AIRSPEED.range.hi, 10.0)   # the default sweep (README's main job): 0, 10, ..., 150 kt
DEFAULT_DURATION_S = 150.0  # per speed: the LCO takes 60-100 s to grow from the perturbation


def _common_args(p: argparse.ArgumentParser, func) -> None:
    """The options ``fly`` and ``sweep`` share (config, controllers, sub-steps, progress and JSON, telemetry);
    ``func`` handles the parsed arguments. With ``sweep``, --mcap FILE writes FILE_<speed>kt[_<mode>].mcap per
    speed."""
    from ..cliutil import add_config_args, add_long_command_args
    from conex_jsb.control.cli import add_controller_args
    from conex_jsb.telemetry.cli import add_telemetry_args
    add_config_args(p)
    add_controller_args(p, flight=True)
    p.add_argument("--n-sub", type=int, default=1,
                   help="load RK4 sub-steps per JSBSim step (default 1: within 0.013 %% of 2 sub-steps on the default load, bench/bench_host.py)")
    add_long_command_args(p)
    add_telemetry_args(p)
    from conex_jsb.host.air_options import add_air_args
    add_air_args(p)
    p.set_defaults(func=func)


def _setup(args):
    from ..cliutil import config_from
    from conex_jsb.control.cli import controllers_from_args
    from conex_jsb.host.air import with_air
    cfg = with_air(config_from(args), args)
    return cfg, controllers_from_args(args, cfg)


def _run_fly(args: argparse.Namespace) -> int:
    from ..analysis.summary import run_summary
    import contextlib

    from ..cliutil import emit_json, perturbations, progress_bar, say, wrote
    from conex_jsb.outfile import check_output, check_run_output
    from conex_jsb.telemetry.cli import run_origin, telemetry_session

    from conex_jsb.host.flight_inputs import inputs_from_args
    cfg, controllers = _setup(args)
    cfg, inputs = inputs_from_args(args, cfg)
    perturb = perturbations(args.perturb)
    check("--duration", args.duration, FLIGHT_DURATION)
    from conex_jsb.host.air import AirSettings
    AirSettings.from_config(cfg).check_flight(args.duration, "--gust")
    check_run_output(args.out, args.force)  # before the trim: fail at once, leave nothing behind
    if args.mcap:
        check_output(args.mcap, "--mcap")
    loop = prepare_flight(args.airspeed, cfg, controllers, args.n_sub, perturb, _aircraft_spec(args),
                          args.flightgear, run_origin(args, cfg)[:2], inputs)
    meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": "flight"}
    status = "ok"
    bar, progress = progress_bar(args.duration, not args.no_progress)
    try:
        with telemetry_session(args, cfg, meta) as tel, (bar or contextlib.nullcontext()):   # after the trim
            path = fly(args.airspeed, args.duration, args.out, cfg, controllers, args.n_sub, perturb, tel, loop,
                       progress)
    except FlightDiverged as err:
        print(f"conex-jsb fly: {err}", file=sys.stderr)
        path, status = err.path, "diverged"
    written = [Path(path), Path(path).with_suffix(".toml")] + ([Path(args.mcap)] if args.mcap else [])
    if args.json:
        emit_json({"command": "fly", **run_summary(path, status, args.duration / 3.0, airspeed_kt=args.airspeed,
                                                   duration_s=args.duration, load=cfg.load_name, written=written)})
    elif status == "ok":
        say(args, wrote(written))
    return 0 if status == "ok" else 3


def _aircraft_spec(args):
    """The ``AircraftSpec`` of --aircraft-dir/--aircraft/--hooks (``None``: the project's CH-47)."""
    from conex_jsb.config import ConfigError
    from conex_jsb.host.flight import AircraftSpec
    if args.aircraft_dir is None:
        if args.aircraft is not None or args.hooks is not None:
            raise ConfigError("--aircraft and --hooks need --aircraft-dir DIR (the folder holding NAME/NAME.xml)")
        return None
    if args.aircraft is None:
        raise ConfigError(f"--aircraft-dir {args.aircraft_dir} needs --aircraft NAME (DIR/NAME/NAME.xml)")
    hooks = tuple(h.strip() for h in (args.hooks or ",".join(AircraftSpec.hooks)).split(","))
    spec = AircraftSpec(args.aircraft, args.aircraft_dir, hooks)
    from conex_jsb.host.shipped import check_folder
    check_folder(spec.directory, spec.name, spec.hooks)
    return spec


def _host_port(text: str) -> str:
    from conex_jsb.host.flightgear import flightgear_directive
    try:
        flightgear_directive(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def add_fly_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``fly`` on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("fly", help="fly the CH-47 host with the slung load (JSBSim)")
    p.add_argument("--airspeed", type=float, default=80.0, help=f"trim true airspeed {FLIGHT_AIRSPEED.allowed()}")
    p.add_argument("--duration", type=float, default=60.0, help="flight time, s")
    p.add_argument("--out", type=Path, default=Path("fly.csv"),
                   help="output CSV in the measured-run format (sidecar TOML beside it)")
    from conex_jsb.outfile import add_force_arg
    add_force_arg(p)
    p.add_argument("--perturb", action="append", default=[], metavar="NAME_UNIT=VALUE",
                   help="initial load perturbation, repeatable, e.g. --perturb psi_deg=3 (inertial velocity kept)")
    p.add_argument("--aircraft-dir", type=Path, default=None, metavar="DIR",
                   help="fly your own JSBSim aircraft instead of the CH-47: the folder holding NAME/NAME.xml "
                        "(engines and systems from NAME/Engines, NAME/Systems, DIR/../engine, DIR/../systems, "
                        "else the jsbsim package's); an aircraft with the CH-47's rotor controls is trimmed and "
                        "flown on its autopilot, any other by JSBSim's trim (flaps out where it has them)")
    p.add_argument("--aircraft", default=None, metavar="NAME", help="the aircraft in --aircraft-dir")
    p.add_argument("--hooks", default=None, metavar="FWD,REAR",
                   help="names of the two BODY-frame external_reactions forces the load hangs from "
                        "(default hook_fwd,hook_aft)")
    from conex_jsb.host.flightgear import FLIGHTGEAR_DEFAULT, FLIGHTGEAR_RATE_HZ
    p.add_argument("--flightgear", nargs="?", const=FLIGHTGEAR_DEFAULT, default=None, type=_host_port,
                   metavar="HOST:PORT",
                   help=f"stream the aircraft to FlightGear (JSBSim's native FlightGear output, UDP, "
                        f"{FLIGHTGEAR_RATE_HZ:g} Hz of simulated time; default {FLIGHTGEAR_DEFAULT}); run FlightGear "
                        f"with --fdm=null --native-fdm=socket,in,{FLIGHTGEAR_RATE_HZ:g},,PORT,udp")
    from conex_jsb.host.flight_inputs import add_input_args
    add_input_args(p)
    _common_args(p, _run_fly)
    return p


# ----------------------------------------------------------------------------------------------------------
def _speeds(args) -> list[float]:
    if args.speeds:
        speeds = list(args.speeds)
    else:
        lo, hi, step = args.range
        if not (step > 0 and hi >= lo):
            raise ValueError(f"--range {lo} {hi} {step}: need step > 0 and end >= start")
        speeds = list(float(v) for v in __import__("numpy").arange(lo, hi + 1e-9, step))
    return check("--speeds" if args.speeds else "--range", speeds, Field("list", item=FLIGHT_AIRSPEED))


def _print_row(r, i: int, n: int) -> None:
    print(f"[{i}/{n}] {r.mode:>18s} {r.airspeed_kt:6.1f} kt  "
          + (f"theta {r.theta_trim_deg:6.2f} deg  tau_fwd {r.tau_fwd_mean_g:.3f} g  tau_rear "
             f"{r.tau_rear_mean_g:.3f} g  psi amp {r.psi_amp_deg:5.2f} deg  rear min "
             f"{r.rear_min_tension_lb:7.1f} lb  hook max {r.hook_max_ft:5.2f} ft" if r.ok
             else f"FAILED ({r.status}): {r.reason[:160]}"), file=sys.stderr, flush=True)


def _passes(args, cfg, controllers) -> list:
    """The controller sets the sweep flies, in order: the ones asked for (``--both``: after the open loop), or,
    when none is asked for, the comparison open loop / ACH / ACH with cable-length control (``--open-loop``:
    the open loop alone)."""
    if controllers:
        return [None, controllers] if args.both else [controllers]
    if args.both:
        raise ValueError("--both needs --ach KIND or --cable-length-control (the default sweep already flies the "
                         "open loop beside the controllers)")
    if args.open_loop:
        return [None]
    from conex_jsb.control.ach import flight_schedule_settings
    from conex_jsb.control.registry import ControllerSet
    from conex_jsb.control.cable_length import cable_length_settings
    ach = flight_schedule_settings(cfg)
    return [None, ControllerSet(ach=ach), ControllerSet(ach=ach, cable_length=cable_length_settings(cfg))]


def _run_sweep(args: argparse.Namespace) -> int:
    from ..cliutil import emit_json, say, wrote
    from conex_jsb.host.sweep import RAMP_RATE, _failed, _mode, failures, fly_one, summary, tumbles, write_report
    from conex_jsb.outfile import check_output
    from conex_jsb.telemetry.cli import mcap_path, run_origin, telemetry_session

    cfg, controllers = _setup(args)
    speeds = _speeds(args)
    if args.ramp is not None and args.speeds:
        raise ValueError("--ramp ramps over --range START END STEP, not --speeds")
    if args.ramp is not None:
        check("--ramp", args.ramp, RAMP_RATE)        # 0 would otherwise mean no ramp
    check("--duration", args.duration, FLIGHT_DURATION)
    from conex_jsb.host.air import AirSettings
    AirSettings.from_config(cfg).check_flight(args.duration, "--gust")
    passes = _passes(args, cfg, controllers)
    if not args.ramp:
        from conex_jsb.host.sweep import late_controllers
        for text in dict.fromkeys(t for ctl in passes for t in late_controllers(ctl, args.duration, args.window)):
            print(f"warning: {text}; fly longer (--duration) or switch it on earlier (--ach-on / --clc-on with "
                  "--ach / --cable-length-control)", file=sys.stderr)
    for path in (args.out, args.out.with_suffix(".csv"), args.out.with_suffix(".png")):
        check_output(path)                     # before hours of flying: fail at once, naming the folder
    if args.mcap:
        check_output(args.mcap, "--mcap")
    ramp_s = abs(speeds[-1] - speeds[0]) / args.ramp + 10.0 if args.ramp else 0.0   # + the end-speed hold
    total = len(passes) * (ramp_s if args.ramp else len(speeds) * args.duration)
    results = []
    mcaps: list[Path] = []                     # the per-speed logs of --mcap
    no_trim: dict[float, str] = {}             # the trim does not depend on the controllers: fail it once
    tty = sys.stderr.isatty() and not args.no_progress
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f} %"),
                  TimeElapsedColumn(), TimeRemainingColumn(), disable=not tty, transient=False) as bar:
        task = bar.add_task("sweep", total=total)
        done = 0.0
        for ctl in passes:
            mode = _mode(ctl)
            if args.ramp:
                from conex_jsb.host.sweep import fly_ramp
                bar.update(task, description=f"{mode}: ramp {speeds[0]:g} -> {speeds[-1]:g} kt at {args.ramp:g} kt/s")
                rs = fly_ramp(speeds[0], speeds[-1], args.ramp, cfg, ctl, args.range[2], args.perturb_psi, args.n_sub,
                              lambda t, base=done: bar.update(task, completed=base + t), run_origin(args, cfg)[:2])
                done += ramp_s
                results += rs
                if not tty:
                    for i, r in enumerate(rs):
                        _print_row(r, i + 1, len(rs))
                continue
            for i, v in enumerate(speeds):
                bar.update(task, description=f"{mode}: {v:5.1f} kt ({i + 1}/{len(speeds)})")
                meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": f"sweep {mode}"}
                suffix = f"_{v:g}kt" + ("" if not ctl else "_" + mode.replace(" + ", "+").replace(" ", "-").lower())
                if v in no_trim:
                    r = _failed(v, mode, "no trim", no_trim[v])
                else:
                    r = fly_one(float(v), args.duration, cfg, ctl, args.window, args.perturb_psi, args.n_sub,
                                lambda t, base=done: bar.update(task, completed=base + t),
                                telemetry=lambda: telemetry_session(args, cfg, meta, suffix=suffix),
                                origin=run_origin(args, cfg)[:2])
                    if r.status == "no trim":
                        no_trim[v] = r.reason
                    if args.mcap and mcap_path(args.mcap, suffix).exists():
                        mcaps.append(mcap_path(args.mcap, suffix))
                results.append(r)
                done += args.duration
                bar.update(task, completed=done)
                if not tty:
                    _print_row(r, len(results), len(passes) * len(speeds))
    failed = failures(results)
    for r in failed:
        print(f"conex-jsb sweep: {r.mode} at {r.airspeed_kt:g} kt failed ({r.status}): {r.reason}", file=sys.stderr)
    for r in tumbles(results):
        say(args, f"{r.mode} at {r.airspeed_kt:g} kt: the load {r.reason} (a result: no amplitude is read)")
    flown = [r for r in results if r.ok or r.status == "tumbled"]
    doc = {"command": "sweep", "summary": summary(results),
           "failed": [{"mode": r.mode, "airspeed_kt": r.airspeed_kt, "status": r.status, "reason": r.reason}
                      for r in failed]}
    if not flown:
        print(f"conex-jsb sweep: error: no speed has a result ({len(failed)} failed); nothing written",
              file=sys.stderr)
        if args.json:
            emit_json({**doc, "status": "failed", "written": []})
        return 2
    meta = {"load": cfg.load_name, "duration_s": args.duration, "ramp_kt_per_s": args.ramp, "window_s": args.window,
            "perturb_psi_deg": args.perturb_psi, "n_sub": args.n_sub, "speeds_kt": speeds,
            "modes": [_mode(c) for c in passes],
            "controllers": {_mode(c): c.describe() for c in passes if c}, "aircraft": "ch47 (aircraft/ch47)",
            "air": cfg.section("air")}
    paths = list(write_report(results, args.out, meta, cfg)) + mcaps
    for mode, s in summary(results).items():
        b = s["rear_cable_slack_bracket_kt"]
        say(args, f"{mode}: rear-cable slack speed "
            + ("not reached" if b is None else f"{b[1]:.1f} kt" + (f" (none at {b[0]:.1f} kt)" if b[0] is not None
                                                                    else ""))
            + (f"; largest LCO psi amplitude {s['max_psi_amp_deg']:.2f} deg" if s["max_psi_amp_deg"] is not None
               else "")
            + (f"; largest hook displacement {s['max_hook_ft']:.2f} ft" if mode != "open loop" and s["max_hook_ft"]
               else "")
            + (f"; no result at {', '.join(s['failed'])} kt" if s["failed"] else ""))
    say(args, wrote(paths))
    if args.json:
        emit_json({**doc, "status": "ok" if not failed else "some speeds failed",
                   "written": [str(p) for p in paths], "speeds_kt": speeds, "modes": meta["modes"],
                   "results": len(flown)})
    return 0 if not failed else 4


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sweep`` (the README's main job: a full-aircraft speed sweep of the CH-47 host with the
    load, open loop against the controllers) on an argparse subparsers object; the handler is
    ``args.func(args)``."""
    p = subparsers.add_parser(
        "sweep", help="full-aircraft speed sweep of the CH-47 host with the slung load: open loop, ACH, ACH + "
                      "cable-length control",
        description="Trim the CH-47 host with the load at each airspeed, fly it on the autopilot and measure the "
                    "load's limit cycle, hook forces, rear-cable slack and hook usage. Without controller options "
                    "the sweep compares the open loop, the ACH (eq. 6 scheduled on the coupled aircraft + load) "
                    "and the ACH with the rear cable-length controller at the same speeds.",
        epilog="exit status: 0 every speed has a result; 4 some speeds failed (listed on stderr, marked as failed "
               "in the report, skipped in the plots); 2 bad input or no speed has a result (nothing written)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--speeds", type=float, nargs="+", default=None, metavar="KT", help="airspeeds, kt")
    g.add_argument("--range", type=float, nargs=3, default=DEFAULT_RANGE_KT,
                   metavar=("START", "END", "STEP"),
                   help="airspeeds start end step, kt (default {:g} {:g} {:g})".format(*DEFAULT_RANGE_KT))
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                   help="flight time per speed, s (default %(default)s: the LCO takes 60-100 s to grow from the "
                        "perturbation)")
    p.add_argument("--window", type=float, default=None,
                   help="measure over the last WINDOW s of each flight (default: the last third)")
    p.add_argument("--perturb-psi", type=float, default=2.0, help="initial load yaw perturbation, deg")
    p.add_argument("--ramp", type=float, default=None, metavar="KT_PER_S",
                   help="one continuous flight ramping the airspeed over --range at this rate (kt/s), trims fed "
                        "forward, one row per --range step; instead of a trimmed flight per speed")
    m = p.add_mutually_exclusive_group()
    m.add_argument("--both", action="store_true", help="with controller options: also fly the open loop, same speeds")
    m.add_argument("--open-loop", action="store_true", help="fly the open loop only (no comparison)")
    p.add_argument("--out", type=Path, default=Path("sweep.json"),
                   help="report JSON; the CSV table and PNG plots are written beside it (same stem)")
    _common_args(p, _run_sweep)
    return p
