"""The ``conex-jsb design-ach`` subcommand: margins, closed-loop poles and damping of the ACH at one airspeed, on
the isolated load's linear model or (``--flight``) on the coupled aircraft + autopilot + load, with root locus and
Bode plots; ``--schedule`` designs the flight gain schedule. It lives in the host layer because it sees both."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..cliutil import add_config_args, config_from
from ..config import ConfigError
from ..control.cli import print_analysis
from ..control.ach import ACH_KINDS, ach_settings
from ..schema import FLIGHT_AIRSPEED, LOAD_AIRSPEED, Field, check


def _cmd_design_ach(args) -> int:
    cfg = config_from(args)
    airspeed = FLIGHT_AIRSPEED if args.flight else LOAD_AIRSPEED   # the coupled model's trim envelope, or the load's
    check("--airspeed", args.airspeed, airspeed)
    if args.speeds is not None:
        check("--speeds", args.speeds, Field("list", item=airspeed, min_length=2, order="increasing"))
    if args.schedule and not args.flight:
        raise ConfigError("--schedule needs --flight (the tunnel schedule: conex_jsb.control.schedule.design_schedule)")
    if args.plots is not None and not args.flight:
        raise ConfigError("--plots needs --flight")
    if args.plots is not None:
        from ..outfile import check_output_dir
        check_output_dir(args.plots, "--plots")        # a results folder: created, its parent never
    if args.flight and args.schedule:
        return _flight_schedule(args, cfg)
    s = ach_settings(cfg, args.ach)
    if args.flight and args.ach == "lagged-roll" and not args.paper_gains:
        from ..control.ach import flight_schedule_settings
        fs = flight_schedule_settings(cfg)
        s = fs.base.with_gains(*fs.schedule.gains_at(args.airspeed))
    s = s.with_gains(s.k_ft_per_rad if args.k is None else args.k, s.zeta if args.zeta is None else args.zeta,
                     s.omega_rad_s if args.omega is None else args.omega)
    if args.flight:
        from .ach_design import bode_figure, design_ach_flight, root_locus_figure
        a, lm = design_ach_flight(cfg, args.airspeed, settings=s, kind=args.ach)
        modes = [m.as_dict() for m in lm.modes()]
        if args.plots is not None:
            args.plots.mkdir(exist_ok=True)
            tag = f"{args.airspeed:g}kt".replace(".", "p")
            for f in (root_locus_figure(s, lm, args.plots / f"ach_flight_root_locus_{tag}.png"),
                      bode_figure(s, lm, args.plots / f"ach_flight_bode_{tag}.png")):
                print(f"wrote {f}", file=sys.stderr)
    else:
        from ..control.design import design_ach
        a, modes = design_ach(cfg, args.airspeed, args.ach, settings=s), None
    if args.json:
        d = a.as_dict()
        if modes is not None:
            d["open_loop_modes"] = modes
        print(json.dumps(d, indent=2))
        return 0
    where = "the coupled aircraft + load" if args.flight else f"{cfg.load_name} (isolated)"
    print_analysis(a, f"ACH {args.ach} ({a.measurement}) on {where} at {a.airspeed_kt:g} kt: "
                       f"K = {a.k_ft_per_rad:g} ft/rad, zeta = {a.zeta:g}, omega = {a.omega_rad_s:g} rad/s")
    if modes is not None:
        print("open-loop modes of the coupled model (name: real +- imag j, damping):")
        for m in modes:
            print(f"  {m['name']:50s} {m['real_rad_s']:9.4f} +- {m['imag_rad_s']:7.4f}j  "
                  f"zeta = {m['damping']:7.4f}")
    return 0


def _flight_schedule(args, cfg) -> int:
    from .ach_design import design_flight_schedule, schedule_toml
    speeds = args.speeds
    from rich.progress import Progress
    with Progress(transient=True, disable=args.json) as bar:
        tasks = {}

        def progress(stage, i, n):
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=n)
            bar.update(tasks[stage], completed=i)
        sched, _models = design_flight_schedule(cfg, speeds, args.ach, progress)
    if args.json:
        print(json.dumps({"schedule": sched.table(), "toml": schedule_toml(sched, args.ach)}, indent=2))
        return 0
    print(f"{'kt':>6} {'K ft/rad':>9} {'zeta':>6} {'omega':>6} {'min zeta':>9} {'|PM|min':>8} feasible"
          f"   paper gains: min zeta, stable")
    for r in sched.table():
        print(f"{r['airspeed_kt']:6.1f} {r['k_ft_per_rad']:9.2f} {r['zeta']:6.3f} {r['omega_rad_s']:6.3f} "
              f"{r['schedule_min_damping']:9.4f} {r['min_abs_phase_margin_deg']:8.1f} {str(r['schedule_feasible']):8s}"
              f"   {r['paper_min_damping']:.4f}, {r['paper_stable']}")
    print("\n" + schedule_toml(sched, args.ach))
    return 0


def add_design_ach_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("design-ach", help="ACH margins, closed-loop poles and damping on the linear model")
    add_config_args(p)
    p.add_argument("--airspeed", type=float, default=91.0, help=f"airspeed of the linear model (default 91 kt; {LOAD_AIRSPEED.allowed()}, "
                                                              f"with --flight {FLIGHT_AIRSPEED.allowed()})")
    p.add_argument("--ach", choices=tuple(ACH_KINDS), default="lagged-roll", help="which ACH (default lagged-roll)")
    p.add_argument("--k", type=float, default=None, metavar="FT_PER_RAD", help="gain K (default: config)")
    p.add_argument("--zeta", type=float, default=None, help="lag damping ratio (default: config)")
    p.add_argument("--omega", type=float, default=None, metavar="RAD_S", help="lag frequency (default: config)")
    p.add_argument("--flight", action="store_true",
                   help="design on the coupled aircraft + autopilot + load (trimmed with the load, linearized "
                        "through JSBSim) instead of the isolated load; the gains default to the flight schedule's")
    p.add_argument("--paper-gains", action="store_true", help="with --flight: start from the config's fixed gains")
    p.add_argument("--schedule", action="store_true",
                   help="with --flight: design (K, zeta, omega) at each airspeed of --speeds (default: the flight "
                        "schedule's breakpoints) and print the [controllers.ach_flight] section")
    p.add_argument("--speeds", type=float, nargs="+", default=None, metavar="KT", help="with --schedule: airspeeds, kt")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR",
                   help="with --flight: write the root locus and the loop's Bode plot into DIR")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_design_ach)
    return p
