"""The ``conex-jsb fly`` and ``conex-jsb sweep`` subcommands (registered by conex_jsb/cli.py through
:func:`add_fly_parser` and :func:`add_sweep_parser`)."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

MAX_AIRSPEED_KT = 150.0     # the host's trimmed range this project checks (tests/host)


def _config_args(p: argparse.ArgumentParser) -> None:
    from conex_jsb.cli import _add_config_args
    from conex_jsb.control.cli import add_controller_args
    _add_config_args(p)
    add_controller_args(p)
    p.add_argument("--n-sub", type=int, default=1,
                   help="load RK4 sub-steps per JSBSim step (default 1: converged to < 0.01 %%, bench/bench_host.py)")


def _setup(args):
    from conex_jsb.cli import _config_from
    from conex_jsb.control.cli import controllers_from_args
    cfg = _config_from(args)
    return cfg, controllers_from_args(args, cfg)


def fly(airspeed_kt: float, duration_s: float, out: Path, cfg=None, controllers=None, n_sub: int = 1,
        perturb: dict[str, float] | None = None, telemetry=None, aircraft=None, flightgear: str | None = None) -> Path:
    """Fly the CH-47 host trimmed at ``airspeed_kt`` with the load attached (its equilibrium plus ``perturb``,
    state name -> value), autopilot on, the controllers (a ``ControllerSet`` or ``None``) in the loop; write
    a CSV at 20 Hz, and each recorded row to ``telemetry`` (a telemetry Feeder) when given. ``aircraft``: an
    ``AircraftSpec`` (conex_jsb.host.flight) for another aircraft; ``flightgear``: ``HOST:PORT`` to stream
    JSBSim's native FlightGear packets to."""
    from conex_jsb.config import load_config
    from conex_jsb.host.flight import FlightLoop, fly_with_load, telemetry_sample

    if not (0.0 <= airspeed_kt <= MAX_AIRSPEED_KT):
        raise ValueError(f"--airspeed = {airspeed_kt} kt is out of range; allowed: 0 .. {MAX_AIRSPEED_KT:g} kt")
    if not (0.0 < duration_s <= 3600.0):
        raise ValueError(f"--duration = {duration_s} s is out of range; allowed: 0 < duration <= 3600 s")
    cfg = cfg or load_config("conex-2k")
    fdm, _, sl = fly_with_load(airspeed_kt, cfg=cfg, n_sub=n_sub, aircraft=aircraft, flightgear=flightgear)
    sl.perturb(perturb or {})
    loop = FlightLoop(fdm, sl, cfg, controllers)
    n = int(round(duration_s / fdm.dt_s))
    every = max(1, int(round(0.05 / fdm.dt_s)))
    out = Path(out)
    signal_names = list(loop.signals())
    with out.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "airspeed_kt", "altitude_ft", "theta_ac_deg", "phi_ac_deg", "psi_ac_deg",
                    "phi_deg", "theta_deg", "psi_deg", "tau_fwd_g", "tau_rear_g", "T1_lb", "T2_lb", "T3_lb",
                    "T4_lb", "y_cmd_ft", "y_hook_fwd_ft", "L1_ft", "L2_ft", *signal_names])
        for k in range(n + 1):
            if k % every == 0:
                o = sl.outputs()
                sig = loop.signals()
                w.writerow([f"{fdm.get('sim_time_s'):.4f}", f"{fdm.get('vtrue_kt'):.4f}", f"{fdm.get('h_sl_ft'):.3f}",
                            *(f"{math.degrees(fdm.get(a)):.4f}" for a in ("theta_rad", "phi_rad")),
                            f"{math.degrees(math.remainder(fdm.get('psi_rad'), 2.0 * math.pi)):.4f}",
                            *(f"{math.degrees(o[a]):.4f}" for a in ("phi_rad", "theta_rad", "psi_rad")),
                            f"{o['tau_fwd_g']:.5f}", f"{o['tau_rear_g']:.5f}",
                            *(f"{v:.3f}" for v in o.tension_lb), f"{loop.y_cmd_ft:.4f}", f"{o['y_hook_fwd_ft']:.4f}",
                            f"{sl.length_ft[0]:.4f}", f"{sl.length_ft[1]:.4f}",
                            *(f"{sig.get(s, float('nan')):.6g}" for s in signal_names)])
                if telemetry is not None:
                    telemetry.sink.write(telemetry_sample(fdm, o, loop, sl))
            if k < n:
                loop.step()
    return out


def _run_fly(args: argparse.Namespace) -> int:
    from conex_jsb.sim.run import parse_perturbation
    cfg, controllers = _setup(args)
    perturb: dict[str, float] = {}
    for text in args.perturb:
        name, value = parse_perturbation(text)
        perturb[name] = perturb.get(name, 0.0) + value
    from conex_jsb.telemetry.cli import TelemetryError, telemetry_session
    meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": "flight"}
    try:
        with telemetry_session(args, cfg, meta) as tel:
            path = fly(args.airspeed, args.duration, args.out, cfg, controllers, args.n_sub, perturb, tel,
                       aircraft=_aircraft_spec(args), flightgear=args.flightgear)
    except TelemetryError as err:
        print(f"conex-jsb fly: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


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
    p.add_argument("--airspeed", type=float, default=80.0, help=f"trim true airspeed, kt (0..{MAX_AIRSPEED_KT:g})")
    p.add_argument("--duration", type=float, default=60.0, help="flight time, s")
    p.add_argument("--out", type=Path, default=Path("fly.csv"), help="output CSV")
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
    _config_args(p)
    from conex_jsb.telemetry.cli import add_telemetry_args
    add_telemetry_args(p)
    p.set_defaults(func=_run_fly)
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
    bad = [v for v in speeds if not (0.0 <= v <= MAX_AIRSPEED_KT)]
    if bad:
        raise ValueError(f"airspeeds {bad} kt are out of range; allowed: 0 .. {MAX_AIRSPEED_KT:g} kt")
    return speeds


def _print_row(r, i: int, n: int) -> None:
    print(f"[{i}/{n}] {r.mode:>10s} {r.airspeed_kt:6.1f} kt  "
          + (f"theta {r.theta_trim_deg:6.2f} deg  tau_fwd {r.tau_fwd_mean_g:.3f} g  tau_rear "
             f"{r.tau_rear_mean_g:.3f} g  psi amp {r.psi_amp_deg:5.2f} deg  rear min "
             f"{r.rear_min_tension_lb:7.1f} lb" if r.status == "ok" else r.status[:100]), flush=True)


def _run_sweep(args: argparse.Namespace) -> int:
    from conex_jsb.host.sweep import run_sweep, summary, write_report
    from conex_jsb.telemetry.cli import telemetry_session

    cfg, controllers = _setup(args)
    speeds = _speeds(args)
    if args.ramp is not None and args.speeds:
        raise ValueError("--ramp ramps over --range START END STEP, not --speeds")
    if not (0.0 < args.duration <= 3600.0):
        raise ValueError(f"--duration = {args.duration} s is out of range; allowed: 0 < duration <= 3600 s")
    passes = [None, controllers] if (args.both and controllers) else [controllers]
    ramp_s = abs(speeds[-1] - speeds[0]) / args.ramp + 10.0 if args.ramp else 0.0   # + the end-speed hold
    total = len(passes) * (ramp_s if args.ramp else len(speeds) * args.duration)
    results = []
    tty = sys.stderr.isatty() and not args.no_progress
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f} %"),
                  TimeElapsedColumn(), TimeRemainingColumn(), disable=not tty, transient=False) as bar:
        task = bar.add_task("sweep", total=total)
        done = 0.0
        for ctl in passes:
            mode = "open loop" if not ctl else "closed loop"
            if args.ramp:
                from conex_jsb.host.sweep import fly_ramp
                bar.update(task, description=f"{mode}: ramp {speeds[0]:g} -> {speeds[-1]:g} kt at {args.ramp:g} kt/s")
                rs = fly_ramp(speeds[0], speeds[-1], args.ramp, cfg, ctl, args.range[2], args.perturb_psi, args.n_sub,
                              lambda t, base=done: bar.update(task, completed=base + t))
                done += ramp_s
                results += rs
                if not tty:
                    for i, r in enumerate(rs):
                        _print_row(r, i + 1, len(rs))
                continue
            for i, v in enumerate(speeds):
                bar.update(task, description=f"{mode}: {v:5.1f} kt ({i + 1}/{len(speeds)})")

                def progress(_i, _v, t, base=done):
                    bar.update(task, completed=base + t)
                meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": f"sweep {mode}"}
                suffix = f"_{v:g}kt" + ("_closed" if ctl else "")
                with telemetry_session(args, cfg, meta, suffix=suffix) as tel:
                    r = run_sweep([v], args.duration, cfg, ctl, args.window, args.perturb_psi, args.n_sub, progress,
                                  telemetry=tel)[0]
                results.append(r)
                done += args.duration
                bar.update(task, completed=done)
                if not tty:
                    _print_row(r, len(results), len(passes) * len(speeds))
    meta = {"load": cfg.load_name, "duration_s": args.duration, "ramp_kt_per_s": args.ramp, "window_s": args.window,
            "perturb_psi_deg": args.perturb_psi, "n_sub": args.n_sub, "speeds_kt": speeds,
            "controllers": controllers.describe() if controllers else None, "aircraft": "ch47 (aircraft/ch47)"}
    paths = write_report(results, args.out, meta)
    for mode, s in summary(results).items():
        b = s["rear_cable_slack_bracket_kt"]
        print(f"{mode}: rear-cable slack speed "
              + ("not reached" if b is None else f"{b[1]:.1f} kt" + (f" (none at {b[0]:.1f} kt)" if b[0] is not None
                                                                      else "")) +
              f"; largest LCO psi amplitude {s['max_psi_amp_deg']:.2f} deg"
              + (f"; no result at {', '.join(s['failed'])} kt" if s["failed"] else ""))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sweep`` (the README's main job: a full-aircraft speed sweep of the CH-47 host with the
    load) on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("sweep", help="full-aircraft speed sweep of the CH-47 host with the slung load")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--speeds", type=float, nargs="+", default=None, metavar="KT", help="airspeeds, kt")
    g.add_argument("--range", type=float, nargs=3, default=(0.0, MAX_AIRSPEED_KT, 10.0),
                   metavar=("START", "END", "STEP"), help="airspeeds start end step, kt (default 0 150 10)")
    p.add_argument("--duration", type=float, default=150.0,
                   help="flight time per speed, s (default 150: the LCO takes 60-100 s to grow from the perturbation)")
    p.add_argument("--window", type=float, default=None,
                   help="measure over the last WINDOW s of each flight (default: the last third)")
    p.add_argument("--perturb-psi", type=float, default=2.0, help="initial load yaw perturbation, deg")
    p.add_argument("--ramp", type=float, default=None, metavar="KT_PER_S",
                   help="one continuous flight ramping the airspeed over --range at this rate (kt/s), trims fed "
                        "forward, one row per --range step; instead of a trimmed flight per speed")
    p.add_argument("--both", action="store_true", help="with controllers: also fly the open loop, same speeds")
    p.add_argument("--out", type=Path, default=Path("sweep.json"),
                   help="report JSON; the CSV table and PNG plots are written beside it (same stem)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _config_args(p)
    from conex_jsb.telemetry.cli import add_telemetry_args
    add_telemetry_args(p)  # --mcap FILE writes FILE_<speed>kt.mcap per speed
    p.set_defaults(func=_run_sweep)
    return p
