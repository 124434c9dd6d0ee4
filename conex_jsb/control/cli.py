"""Command-line pieces for the controllers, for the top-level ``conex-jsb`` parser to wire in.

- :func:`add_controller_args` adds each registered controller's option (``--ach``, ``--cable-length-control``,
  ...: control/registry.py) and its switch times ``--<prefix>-on``, ``--<prefix>-off`` to a run subcommand
  (``tunnel``, ``fly``, ``sweep``); :func:`controllers_from_args` turns them into a
  :class:`~conex_jsb.control.registry.ControllerSet` (or ``None`` when no controller is asked for).
- :func:`print_analysis` prints an ACH design report (``design-ach``, registered by host/design_cli.py, the layer
  that sees both the isolated load and the coupled aircraft + load).
"""

from __future__ import annotations

import argparse

from ..config import ConfigError
from ..schema import check
from .ach import ACH_FIELDS
from .registry import CONTROLLERS, ControllerSet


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


def add_controller_args(parser: argparse.ArgumentParser, flight: bool = False) -> None:
    """``flight``: the run flies the aircraft (a controller may then offer its flight design, as the ACH's
    ``--ach`` alone means the flight schedule)."""
    g = parser.add_argument_group("controllers")
    for spec in CONTROLLERS:
        spec.add_args(g, flight)
        for edge, word, default in (("on", "switch-on", "the config's on_s"), ("off", "switch-off", "never")):
            flag = f"--{spec.prefix}-{edge}"
            g.add_argument(flag, type=_time_s(flag), default=None, metavar="S",
                           help=f"{spec.label} {word} time, s (default: {default})")


def controllers_from_args(args: argparse.Namespace, cfg):
    """The ControllerSet the arguments ask for, or ``None`` (the open-loop path) if none. A switch time not in
    ``args`` is None (the config's)."""
    times = {f"{s.prefix}_{edge}": None for s in CONTROLLERS for edge in ("on", "off")}
    args = argparse.Namespace(**{**times, **vars(args)})
    chosen = {}
    for spec in CONTROLLERS:
        settings = spec.from_args(args, cfg)
        for edge in ("on", "off"):
            if getattr(args, f"{spec.prefix}_{edge}") is not None and settings is None:
                raise ConfigError(f"--{spec.prefix}-{edge} given without {spec.flag}")
        chosen[spec.key] = settings
    return ControllerSet(**chosen) or None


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
