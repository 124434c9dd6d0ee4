"""Inputs in flight: the forward hook's command in the tunnel's vocabulary (conex_jsb.sim.inputs.HookInput:
step, doublet, Tischler's exponential sweep, a user's CSV; its shape settings the configuration's ``[inputs]``)
through the hook's actuator, added to the active cargo hook's command when one flies; and a pilot input of the
same shapes on one rotor control of the CH-47 on top of the autopilot (aircraft/ch47/systems/ch47_controls.xml:
rotor control = trim + autopilot + pilot), its amplitude ``[pilot_inputs]`` (presets/flight_inputs.toml).

The tandem rotor's axes: lateral cyclic (roll), differential collective (pitch: the longitudinal control),
differential lateral cyclic (yaw: the pedals), collective (heave)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..sim.inputs import INPUT_KINDS, HookInput

# the pilot's axis -> the logical property of its control (conex_jsb.host.properties)
PILOT_AXES = {"lateral": "pilot_lat_cyclic_deg", "longitudinal": "pilot_diff_collective_deg",
              "pedal": "pilot_diff_lat_cyclic_deg", "collective": "pilot_collective_deg"}
PILOT_KINDS = tuple(k for k in INPUT_KINDS if k not in ("none", "csv"))


def check_hook_input(hook: HookInput, cfg, where: str = "--input") -> None:
    """A hook input the actuator can follow: its amplitude within the travel limit, a sweep's peak rate
    (amplitude x end frequency) within the rate limit (ConfigError naming it otherwise: a saturated actuator
    is not the input asked for)."""
    act = cfg.fwd_hook_actuator
    if hook.kind in ("none", "csv"):
        peak = 0.0 if hook.kind == "none" else float(np.max(np.abs(hook.table_y_cmd_ft)))
    else:
        peak = abs(hook.amplitude_ft)
    if peak > act.travel_limit_ft:
        raise ConfigError(f"{where} {hook.kind}: amplitude {peak:g} ft is beyond the forward hook's travel; allowed: "
                          f"up to actuator.fwd_hook.travel_limit_ft = {act.travel_limit_ft:g} ft")
    if hook.kind == "sweep":
        rate = abs(hook.amplitude_ft) * hook.sweep_omega_end_rad_s
        if rate > act.rate_limit_ft_s:
            raise ConfigError(f"{where} sweep: amplitude {hook.amplitude_ft:g} ft at {hook.sweep_omega_end_rad_s:g} "
                              f"rad/s asks {rate:g} ft/s of the forward hook; allowed: up to actuator.fwd_hook."
                              f"rate_limit_ft_s = {act.rate_limit_ft_s:g} ft/s (a smaller amplitude or end frequency)")


@dataclass
class FlightInputs:
    """The inputs of one flight: ``hook`` (the forward hook's command, ft, or None) and ``pilot_axis`` with
    ``pilot`` (its shape, unit amplitude) times ``pilot_amplitude_deg``."""

    hook: HookInput | None = None
    pilot_axis: str | None = None
    pilot: HookInput | None = None
    pilot_amplitude_deg: float = 0.0

    def hook_command_ft(self, t_s: float) -> float | None:
        """The forward hook's input command at flight time ``t_s`` (None without one)."""
        return None if self.hook is None else float(self.hook(t_s))

    def apply_pilot(self, fdm, t_s: float) -> None:
        """The pilot input at ``t_s`` onto its rotor control."""
        if self.pilot is not None:
            fdm.set(PILOT_AXES[self.pilot_axis], self.pilot_deg(t_s))

    def pilot_deg(self, t_s: float) -> float:
        return 0.0 if self.pilot is None else self.pilot_amplitude_deg * float(self.pilot(t_s))

    def describe(self) -> dict[str, str]:
        """What the sidecar's ``[run]`` names of the inputs (their shapes: the configuration's sections)."""
        return {"hook": "none" if self.hook is None else self.hook.kind,
                "pilot": "none" if self.pilot is None else f"{self.pilot_axis}:{self.pilot.kind}"}

    def columns(self, t_s: float) -> dict[str, float]:
        """The pilot input a flight record carries (its axis' control, deg)."""
        return {} if self.pilot is None else {f"{PILOT_AXES[self.pilot_axis]}": self.pilot_deg(t_s)}


def flight_inputs(cfg, hook_kind: str = "none", table=None, pilot: str | None = None) -> FlightInputs | None:
    """The inputs of a flight: the hook input ``hook_kind`` (``table`` (t_s, y_cmd_ft) for ``csv``) with the
    shape settings of ``cfg``'s ``[inputs]``, checked against the actuator; ``pilot`` ``AXIS:KIND`` (e.g.
    ``lateral:doublet``) with the same timing and ``[pilot_inputs]``'s amplitude. None: no input."""
    shape = cfg.section("inputs")
    hook = None
    if hook_kind != "none":
        if hook_kind == "csv":
            hook = HookInput(kind="csv", start_s=shape["start_s"], table_t_s=table[0], table_y_cmd_ft=table[1])
        else:
            hook = HookInput(kind=hook_kind, **shape)
        check_hook_input(hook, cfg)
    axis = kind = None
    if pilot:
        axis, _, kind = pilot.partition(":")
        if axis not in PILOT_AXES or kind not in PILOT_KINDS:
            raise ConfigError(f"--pilot {pilot!r} is not an input; allowed: AXIS:KIND with AXIS one of "
                              f"{', '.join(PILOT_AXES)} and KIND one of {', '.join(PILOT_KINDS)}")
    if hook is None and axis is None:
        return None
    amplitude = float(cfg.section("pilot_inputs")["amplitude_deg"])
    if not math.isfinite(amplitude):
        raise ConfigError(f"pilot_inputs.amplitude_deg = {amplitude!r} must be finite")
    unit = None if axis is None else HookInput(kind=kind, **{**shape, "amplitude_ft": 1.0})
    return FlightInputs(hook, axis, unit, amplitude)


def add_input_args(p) -> None:
    """``fly``'s input options (the shapes' settings: ``[inputs]`` and ``[pilot_inputs]`` of the configuration,
    or these options)."""
    g = p.add_argument_group("inputs", "test inputs in flight (the tunnel's shapes; settings in [inputs])")
    g.add_argument("--input", choices=INPUT_KINDS, default="none",
                   help="forward hook input through its actuator (added to the ACH's command when one flies)")
    g.add_argument("--input-csv", type=Path, default=None, help="user command for --input csv (t_s, y_cmd_ft)")
    g.add_argument("--input-start", type=float, default=None, metavar="S", help="when the inputs start, s of flight")
    g.add_argument("--input-amplitude", type=float, default=None, metavar="FT", help="the hook input's amplitude, ft")
    g.add_argument("--sweep-to", type=float, default=None, metavar="RAD_S", help="a sweep's end frequency, rad/s")
    g.add_argument("--sweep-duration", type=float, default=None, metavar="S", help="a sweep's length, s")
    g.add_argument("--pilot", default=None, metavar="AXIS:KIND",
                   help=f"a pilot input on top of the autopilot: AXIS {', '.join(PILOT_AXES)}; KIND "
                        f"{', '.join(PILOT_KINDS)} (e.g. lateral:doublet)")
    g.add_argument("--pilot-amplitude", type=float, default=None, metavar="DEG",
                   help="the pilot input's amplitude, deg of its rotor control")


_OPTION_KEYS = {"input_start": "inputs.start_s", "input_amplitude": "inputs.amplitude_ft",
                "sweep_to": "inputs.sweep_omega_end_rad_s", "sweep_duration": "inputs.sweep_duration_s",
                "pilot_amplitude": "pilot_inputs.amplitude_deg"}


def inputs_from_args(args, cfg):
    """(``cfg`` with the input options applied, the flight's inputs or None); ConfigError naming a bad one."""
    over = {key: getattr(args, opt) for opt, key in _OPTION_KEYS.items() if getattr(args, opt, None) is not None}
    if over:
        cfg = cfg.replace(over)
    table = None
    if args.input == "csv":
        from ..runfile import read_hook_command
        table = read_hook_command(args.input_csv)
    return cfg, flight_inputs(cfg, args.input, table, args.pilot)
