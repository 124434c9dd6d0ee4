"""Command-line pieces for the controllers, for the top-level ``conex-jsb`` parser to wire in.

- :func:`add_controller_args` adds ``--ach``, ``--ach-on``, ``--ach-off``, ``--cable-length-control``,
  ``--clc-on``, ``--clc-off`` to a run subcommand (``tunnel``, ``fly``, ``sweep``);
  :func:`controllers_from_args` turns them into a :class:`~conex_jsb.control.settings.ControllerSet`
  (or ``None`` when no controller is asked for).
- :func:`add_design_ach_parser` adds ``design-ach``: margins, closed-loop poles and damping of the ACH (``--flight``:
  on the coupled aircraft + load, root locus and Bode plots, ``--schedule`` the flight gain schedule)
  at one airspeed, as text or ``--json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..config import LOAD_PRESETS, ConfigError, load_config
from .settings import ACH_KINDS, ach_settings, cable_length_settings


def _time_s(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number of seconds") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise argparse.ArgumentTypeError(f"{text} is out of range; allowed: [0, inf) s")
    return v


FLIGHT_ACH = "flight"   # the gain schedule designed on the coupled aircraft + load ([controllers.ach_flight])


def add_controller_args(parser: argparse.ArgumentParser, flight: bool = False) -> None:
    """``flight``: the run flies the aircraft, so ``--ach`` alone means the flight schedule."""
    g = parser.add_argument_group("controllers")
    if flight:
        g.add_argument("--ach", nargs="?", const=FLIGHT_ACH, choices=(FLIGHT_ACH,) + tuple(ACH_KINDS), default=None,
                       metavar="KIND",
                       help="active cargo hook in the loop; alone: the gain schedule designed on the coupled "
                            "aircraft and load ([controllers.ach_flight]); 'lagged-roll' (paper eq. 6) or "
                            "'cable-angle': the fixed gains of the config's [controllers.ach_*]")
    else:
        g.add_argument("--ach", choices=tuple(ACH_KINDS), default=None,
                       help="active cargo hook in the loop: lagged roll-angle (paper eq. 6) or lagged cable-angle "
                            "feedback; gains from the config's [controllers.ach_*]")
    g.add_argument("--ach-on", type=_time_s, default=None, metavar="S",
                   help="ACH switch-on time, s (default: the config's on_s)")
    g.add_argument("--ach-off", type=_time_s, default=None, metavar="S", help="ACH switch-off time, s (default: never)")
    g.add_argument("--cable-length-control", action="store_true",
                   help="rear cable-length PI controller (paper Fig. 22) in the loop")
    g.add_argument("--clc-on", type=_time_s, default=None, metavar="S",
                   help="cable-length controller switch-on time, s (default: the config's on_s)")
    g.add_argument("--clc-off", type=_time_s, default=None, metavar="S",
                   help="cable-length controller switch-off time, s (default: never)")


def controllers_from_args(args: argparse.Namespace, cfg):
    """The ControllerSet the arguments ask for, or ``None`` (the open-loop path) if none."""
    ach_kind = getattr(args, "ach", None)
    clc = getattr(args, "cable_length_control", False)
    for flag, attr, needs in (("--ach-on", "ach_on", ach_kind), ("--ach-off", "ach_off", ach_kind),
                              ("--clc-on", "clc_on", clc), ("--clc-off", "clc_off", clc)):
        if getattr(args, attr, None) is not None and not needs:
            other = "--ach KIND" if flag.startswith("--ach") else "--cable-length-control"
            raise ConfigError(f"{flag} given without {other}")
    if not ach_kind and not clc:
        return None
    from .settings import ControllerSet
    if ach_kind == FLIGHT_ACH:
        from .schedule import flight_schedule_settings
        ach = flight_schedule_settings(cfg, args.ach_on, args.ach_off)
    else:
        ach = ach_settings(cfg, ach_kind, args.ach_on, args.ach_off) if ach_kind else None
    cl = cable_length_settings(cfg, args.clc_on, args.clc_off) if clc else None
    return ControllerSet(ach=ach, cable_length=cl)


# ------------------------------------------------------------------------------------------------------
def _fmt_poles(poles, damping) -> list[str]:
    out = []
    for (re, im), z in zip(poles, damping):
        if im < 0:
            continue
        out.append(f"  {re:9.4f} {'+-' if im > 0 else '  '} {abs(im):7.4f}j   zeta = {z:7.4f}")
    return out


def _print_analysis(a, header: str) -> None:
    print(header)
    print(f"gain margin  {a.gain_margin_db:8.2f} dB  at {a.gain_margin_freq_rad_s:.3f} rad/s (python-control's pick; "
          f"K range {a.gain_margin_down_db:+.2f} / {a.gain_margin_up_db:+.2f} dB)")
    print(f"phase margin {a.phase_margin_deg:8.2f} deg at {a.phase_margin_freq_rad_s:.3f} rad/s")
    for g, w in zip(a.all_gain_margins_db, a.all_gain_margin_freqs_rad_s):
        print(f"  phase crossover {w:7.3f} rad/s: gain margin {g:8.2f} dB")
    for p, w in zip(a.all_phase_margins_deg, a.all_phase_margin_freqs_rad_s):
        print(f"  gain crossover  {w:7.3f} rad/s: phase margin {p:8.2f} deg")
    print(f"closed loop {'stable' if a.stable else 'UNSTABLE'}; minimum damping ratio {a.min_damping_ratio:.4f}")
    print("\n".join(_fmt_poles(a.closed_loop_poles, a.closed_loop_damping)))
    for note in a.notes:
        print(f"note: {note}")


def _cmd_design_ach(args) -> int:
    cfg = load_config(args.load, args.config)
    if not (args.airspeed >= 0 and args.airspeed < 400):
        raise ConfigError(f"--airspeed = {args.airspeed!r} is out of range; allowed: [0, 400) kt")
    if args.schedule and not args.flight:
        raise ConfigError("--schedule needs --flight (the tunnel schedule: conex_jsb.control.schedule.design_schedule)")
    if args.plots is not None and not args.flight:
        raise ConfigError("--plots needs --flight")
    if args.flight and args.schedule:
        return _flight_schedule(args, cfg)
    s = ach_settings(cfg, args.ach)
    if args.flight and args.ach == "lagged-roll" and not args.paper_gains:
        from .schedule import flight_schedule_settings
        fs = flight_schedule_settings(cfg)
        s = fs.base.with_gains(*fs.schedule.gains_at(args.airspeed))
    s = s.with_gains(s.k_ft_per_rad if args.k is None else args.k, s.zeta if args.zeta is None else args.zeta,
                     s.omega_rad_s if args.omega is None else args.omega)
    if args.flight:
        from ..host.ach_design import bode_figure, design_ach_flight, root_locus_figure
        a, lm = design_ach_flight(cfg, args.airspeed, settings=s, kind=args.ach)
        modes = [m.as_dict() for m in lm.modes()]
        if args.plots is not None:
            args.plots.mkdir(parents=True, exist_ok=True)
            tag = f"{args.airspeed:g}kt".replace(".", "p")
            for f in (root_locus_figure(s, lm, args.plots / f"ach_flight_root_locus_{tag}.png"),
                      bode_figure(s, lm, args.plots / f"ach_flight_bode_{tag}.png")):
                print(f"wrote {f}", file=sys.stderr)
    else:
        from .design import design_ach
        a, modes = design_ach(cfg, args.airspeed, args.ach, settings=s), None
    if args.json:
        d = a.as_dict()
        if modes is not None:
            d["open_loop_modes"] = modes
        print(json.dumps(d, indent=2))
        return 0
    where = "the coupled aircraft + load" if args.flight else f"{cfg.load_name} (isolated)"
    _print_analysis(a, f"ACH {args.ach} ({a.measurement}) on {where} at {a.airspeed_kt:g} kt: "
                       f"K = {a.k_ft_per_rad:g} ft/rad, zeta = {a.zeta:g}, omega = {a.omega_rad_s:g} rad/s")
    if modes is not None:
        print("open-loop modes of the coupled model (name: real +- imag j, damping):")
        for m in modes:
            print(f"  {m['name']:50s} {m['real_rad_s']:9.4f} +- {m['imag_rad_s']:7.4f}j  "
                  f"zeta = {m['damping']:7.4f}")
    return 0


def _flight_schedule(args, cfg) -> int:
    from ..host.ach_design import design_flight_schedule, schedule_toml
    speeds = args.speeds
    if speeds is not None and (len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:]))):
        raise ConfigError(f"--speeds = {speeds!r} must hold at least 2 strictly increasing airspeeds")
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
    p.add_argument("--load", default="conex-2k", choices=LOAD_PRESETS, help="load preset (default conex-2k)")
    p.add_argument("--config", type=Path, default=None, metavar="FILE.toml",
                   help="partial configuration whose values override the preset's")
    p.add_argument("--airspeed", type=float, default=91.0, help="airspeed of the linear model, kt (default 91)")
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


def main(argv: list[str] | None = None) -> int:
    """Standalone entry for ``python -m conex_jsb.control.cli design-ach ...`` until the top-level CLI wires it."""
    parser = argparse.ArgumentParser(prog="conex-jsb")
    sub = parser.add_subparsers(dest="command", required=True)
    add_design_ach_parser(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, ValueError) as err:
        print(f"conex-jsb {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
