"""Command-line pieces for the controllers, for the top-level ``conex-jsb`` parser to wire in.

- :func:`add_controller_args` adds ``--ach``, ``--ach-on``, ``--ach-off``, ``--cable-length-control``,
  ``--clc-on``, ``--clc-off`` to a run subcommand (``tunnel``, ``fly``, ``sweep``);
  :func:`controllers_from_args` turns them into a :class:`~conex_jsb.control.settings.ControllerSet`
  (or ``None`` when no controller is asked for).
- :func:`add_design_ach_parser` adds ``design-ach``: margins, closed-loop poles and damping of the ACH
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


def add_controller_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("controllers")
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


def _cmd_design_ach(args) -> int:
    from .design import design_ach
    cfg = load_config(args.load, args.config)
    if not (args.airspeed >= 0 and args.airspeed < 400):
        raise ConfigError(f"--airspeed = {args.airspeed!r} is out of range; allowed: [0, 400) kt")
    s = ach_settings(cfg, args.ach)
    s = s.with_gains(s.k_ft_per_rad if args.k is None else args.k, s.zeta if args.zeta is None else args.zeta,
                     s.omega_rad_s if args.omega is None else args.omega)
    a = design_ach(cfg, args.airspeed, args.ach, settings=s)
    if args.json:
        print(json.dumps(a.as_dict(), indent=2))
        return 0
    print(f"ACH {args.ach} ({a.measurement}) on {cfg.load_name} at {a.airspeed_kt:g} kt: K = {a.k_ft_per_rad:g} ft/rad, "
          f"zeta = {a.zeta:g}, omega = {a.omega_rad_s:g} rad/s")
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
