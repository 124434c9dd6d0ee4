"""The active cargo hook (ACH) as a stage of a run: the paper's eq. (6) lagged feedback on the forward hook's
lateral position (the block: control/blocks.py LaggedFeedbackACH, or control/schedule.py ScheduledACH with the
flight's gain schedule), its signals, its ground-station parameters and its command-line option. The gains are
``[controllers.ach_lagged_roll]``, ``[controllers.ach_cable_angle]`` (presets/defaults.toml, controllers.toml)
and the flight's ``[controllers.ach_flight]``."""

from __future__ import annotations

from .stage import HOOK_LATERAL
from .settings import ACH_BOUNDS, ACH_KINDS, ach_settings
from .stage import SWITCH, ControllerSpec, Param, Signal

COMMAND = "ach_y_cmd_ft"      # the ACH's lateral hook command, ft (added to the open-loop input)
ON = "ach_on"
FLIGHT = "flight"             # the gain schedule designed on the coupled aircraft + load ([controllers.ach_flight])

PARAMS = (
    Param("ACH_K", "ach", "k_ft_per_rad", ACH_BOUNDS["k_ft_per_rad"], "ft/rad"),
    Param("ACH_ZETA", "ach", "zeta", ACH_BOUNDS["zeta"], "-"),
    Param("ACH_OMEGA", "ach", "omega_rad_s", ACH_BOUNDS["omega_rad_s"], "rad/s"),
    Param("ACH_WASHOUT", "ach", "washout_rad_s", ACH_BOUNDS["washout_rad_s"], "rad/s"),
    Param("ACH_TRAVEL", "ach", "travel_limit_ft", ACH_BOUNDS["travel_limit_ft"], "ft"),
    Param("ACH_RATE", "ach", "rate_limit_ft_s", ACH_BOUNDS["rate_limit_ft_s"], "ft/s"),
    # a gain-scheduled ACH only: 1 its gains follow the schedule; a set of ACH_K/ZETA/OMEGA makes it 0 (they hold)
    Param("ACH_SCHED", "ach", "follow_schedule", SWITCH, "0/1"),
)


def add_args(g, flight: bool) -> None:
    """``--ach [KIND]``; ``flight``: the run flies the aircraft, so ``--ach`` alone means the flight schedule."""
    if flight:
        g.add_argument("--ach", nargs="?", const=FLIGHT, choices=(FLIGHT,) + tuple(ACH_KINDS), default=None,
                       metavar="KIND",
                       help="active cargo hook in the loop; alone: the gain schedule designed on the coupled "
                            "aircraft and load ([controllers.ach_flight]); 'lagged-roll' (paper eq. 6) or "
                            "'cable-angle': the fixed gains of the config's [controllers.ach_*]")
    else:
        g.add_argument("--ach", choices=tuple(ACH_KINDS), default=None,
                       help="active cargo hook in the loop: lagged roll-angle (paper eq. 6) or lagged cable-angle "
                            "feedback; gains from the config's [controllers.ach_*]")


def settings(cfg, on_s: float | None = None, off_s: float | None = None):
    """The paper's lagged-roll ACH of the configuration (``[controllers.ach_lagged_roll]``)."""
    return ach_settings(cfg, "lagged-roll", on_s, off_s)


def from_args(args, cfg):
    kind = getattr(args, "ach", None)
    if not kind:
        return None
    if kind == FLIGHT:
        from .schedule import flight_schedule_settings   # on use: the design tools import scipy's optimiser
        return flight_schedule_settings(cfg, args.ach_on, args.ach_off)
    return ach_settings(cfg, kind, args.ach_on, args.ach_off)


SPEC = ControllerSpec(
    key="ach", prefix="ach", label="ACH", mode="ACH", title="active cargo hook (ACH)", output=HOOK_LATERAL,
    measurements=("phi_rad", "phi_fwd_rad", "airspeed_fps"),
    command=Signal(COMMAND, "ACH lateral hook command, ft."), on=Signal(ON, "1 when the ACH is engaged."),
    params=PARAMS, settings=settings, flag="--ach KIND", add_args=add_args, from_args=from_args)
