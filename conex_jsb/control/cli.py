"""Command-line pieces for the controllers, for the top-level ``conex-jsb`` parser to wire in.

- :func:`add_controller_args` adds ``--ach``, ``--ach-on``, ``--ach-off``, ``--cable-length-control``,
  ``--clc-on``, ``--clc-off`` to a run subcommand (``tunnel``, ``fly``, ``sweep``);
  :func:`controllers_from_args` turns them into a :class:`~conex_jsb.control.settings.ControllerSet`
  (or ``None`` when no controller is asked for).
- :func:`print_analysis` prints an ACH design report (``design-ach``, registered by host/design_cli.py, the layer
  that sees both the isolated load and the coupled aircraft + load).
"""

from __future__ import annotations

import argparse

from ..config import ConfigError
from ..schema import check
from .settings import ACH_FIELDS, ACH_KINDS, ach_settings, cable_length_settings


def _time_s(flag: str):
    """The argparse type of a switch time ``flag``, s: checked against the settings' own ``on_s`` field, the
    error in the one schema format (``key '--ach-on' = -1.0 is out of range; allowed: [0, inf)``)."""
    def parse(text: str) -> float:
        try:
            value: float | str = float(text)
        except ValueError:
            value = text
        return check(flag, value, ACH_FIELDS["on_s"], cls=argparse.ArgumentTypeError)
    return parse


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
    g.add_argument("--ach-on", type=_time_s("--ach-on"), default=None, metavar="S",
                   help="ACH switch-on time, s (default: the config's on_s)")
    g.add_argument("--ach-off", type=_time_s("--ach-off"), default=None, metavar="S",
                   help="ACH switch-off time, s (default: never)")
    g.add_argument("--cable-length-control", action="store_true",
                   help="rear cable-length PI controller (paper Fig. 22) in the loop")
    g.add_argument("--clc-on", type=_time_s("--clc-on"), default=None, metavar="S",
                   help="cable-length controller switch-on time, s (default: the config's on_s)")
    g.add_argument("--clc-off", type=_time_s("--clc-off"), default=None, metavar="S",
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
def print_analysis(a, header: str) -> None:
    print(header)
    print(f"gain margin  {a.gain_margin_db:8.2f} dB  at {a.gain_margin_freq_rad_s:.3f} rad/s (python-control's pick; "
          f"K range {a.gain_margin_down_db:+.2f} / {a.gain_margin_up_db:+.2f} dB)")
    print(f"phase margin {a.phase_margin_deg:8.2f} deg at {a.phase_margin_freq_rad_s:.3f} rad/s")
    for g, w in zip(a.all_gain_margins_db, a.all_gain_margin_freqs_rad_s):
        print(f"  phase crossover {w:7.3f} rad/s: gain margin {g:8.2f} dB")
    for p, w in zip(a.all_phase_margins_deg, a.all_phase_margin_freqs_rad_s):
        print(f"  gain crossover  {w:7.3f} rad/s: phase margin {p:8.2f} deg")
    print(f"closed loop {'stable' if a.stable else 'UNSTABLE'}; minimum damping ratio {a.min_damping_ratio:.4f}")
    for (re, im), z in zip(a.closed_loop_poles, a.closed_loop_damping):
        if im >= 0:                                  # one line per conjugate pair
            print(f"  {re:9.4f} {'+-' if im > 0 else '  '} {abs(im):7.4f}j   zeta = {z:7.4f}")
    for note in a.notes:
        print(f"note: {note}")
