"""The cable-length controller (CLC) as a stage of a run: the paper's Fig. 22 PI on the hook force difference,
commanding the rear cables' unstretched length (the block: CableLengthController), its
signals, its ground-station parameters and its command-line option. Settings: ``[controllers.cable_length]``
(presets/defaults.toml, controllers.toml)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from ..config import Config
from ..schema import NONNEGATIVE, Field, check
from .lti import DiscreteLTI
from .settings import Bounds, check_times, checked_section
from ..sim.stages import REAR_LENGTH, ControllerSpec, Param, Signal, SwitchedBlock, clip, rate_limited

FORCE_UNITS = ("lb", "g")
CABLE_LENGTH_BOUNDS = {
    "lowpass_tau_s": Bounds(0.0, 1e4, lo_inclusive=False),
    "kp": Bounds(0.0, 10.0),
    "ki": Bounds(0.0, 10.0),
    "length_rate_limit_ft_s": Bounds(0.0, 1e3, lo_inclusive=False),
}
LENGTH = Bounds(0.0, 1e3, lo_inclusive=False)
CABLE_LENGTH_FIELDS = {**{k: Field("number", range=b) for k, b in CABLE_LENGTH_BOUNDS.items()},
                       "reference_length_ft": Field("number", range=LENGTH),
                       "min_length_ft": Field("number", range=LENGTH), "max_length_ft": Field("number", range=LENGTH),
                       "force_unit": Field("str", choices=FORCE_UNITS), "on_s": Field("number", range=NONNEGATIVE)}


@dataclass(frozen=True)
class CableLengthSettings:
    """Paper Fig. 22: low-pass (tau) on the hook force difference, PI (kp, ki) on the rear cables' length."""

    lowpass_tau_s: float
    kp: float                    # ft per force unit
    ki: float                    # ft per (force unit s)
    reference_length_ft: float
    min_length_ft: float
    max_length_ft: float
    length_rate_limit_ft_s: float
    force_unit: str
    on_s: float
    off_s: float | None = None     # None: flies to the end of the run

    def __post_init__(self):
        s = "cable_length"
        checked_section(s, self.__dict__, CABLE_LENGTH_FIELDS)
        lo = self.min_length_ft
        check(f"controllers.{s}.max_length_ft", self.max_length_ft, Field("number", range=Bounds(lo, 1e3, False)))
        check(f"controllers.{s}.reference_length_ft", self.reference_length_ft,
              Field("number", range=Bounds(lo, self.max_length_ft)))
        check_times(s, self.on_s, self.off_s)

    def make_block(self, dt_s: float, cfg: Config):
        return CableLengthController(self, dt_s, cfg.load.weight_lb)


def cable_length_settings(cfg: Config, on_s: float | None = None, off_s: float | None = None) -> CableLengthSettings:
    v = checked_section("cable_length", cfg.section("controllers.cable_length"), CABLE_LENGTH_FIELDS)
    if on_s is not None:
        v["on_s"] = float(on_s)
    return CableLengthSettings(**v, off_s=off_s)


def cable_length_tf(s: CableLengthSettings):
    """Length shortening per unit force difference: ``(KP + KI/s) / (tau s + 1)`` (ft per force unit)."""
    import control                      # on use: python-control, heavy
    return control.tf([s.kp, s.ki], [1.0, 0.0]) * control.tf([1.0], [s.lowpass_tau_s, 1.0])



COMMAND = "clc_length_rear_ft"       # the rear cables' commanded unstretched length, ft
ON = "clc_on"

PARAMS = (
    Param("CLC_KP", "clc", "kp", CABLE_LENGTH_BOUNDS["kp"], "ft/force unit"),
    Param("CLC_KI", "clc", "ki", CABLE_LENGTH_BOUNDS["ki"], "ft/(force unit s)"),
    Param("CLC_TAU", "clc", "lowpass_tau_s", CABLE_LENGTH_BOUNDS["lowpass_tau_s"], "s"),
    Param("CLC_RATE", "clc", "length_rate_limit_ft_s", CABLE_LENGTH_BOUNDS["length_rate_limit_ft_s"], "ft/s"),
)


def add_args(g, flight: bool) -> None:
    g.add_argument("--cable-length-control", action="store_true",
                   help="rear cable-length PI controller (paper Fig. 22) in the loop")


def from_args(args, cfg):
    if not getattr(args, "cable_length_control", False):
        return None
    return cable_length_settings(cfg, args.clc_on, args.clc_off)


SPEC = ControllerSpec(
    key="cable_length", prefix="clc", label="cable-length controller", mode="cable length",
    title="cable-length controller (CLC)", output=REAR_LENGTH, measurements=("tau_fwd_g", "tau_rear_g"),
    command=Signal(COMMAND, "Rear cables' unstretched length the cable-length controller commands, ft."),
    on=Signal(ON, "1 when the cable-length controller is engaged."),
    params=PARAMS, settings=cable_length_settings, flag="--cable-length-control", add_args=add_args,
    from_args=from_args)


def _lowpass_tf(tau_s: float):
    """The force difference's low-pass ``1 / (tau s + 1)``."""
    import control                          # on use: python-control, heavy
    return control.tf([1.0], [tau_s, 1.0])


class CableLengthController(SwitchedBlock):
    """Paper Fig. 22: ``e = tau_fwd - tau_rear`` (lb, or g), low-pass ``1/(tau s + 1)``, PI, and the rear
    cables' unstretched length ``L = L_ref - (KP e_f + KI int e_f)`` within [min, max] at the winch rate.

    The low-pass runs from the first step (a measurement filter, started at rest on the first sample); the
    PI acts from ``on_s`` with its integral at zero. Anti-windup: the integral is held while the length sits
    on a range limit and the error pushes further into it. Off, the length returns to the reference at
    the winch rate.
    """

    command_name = "length_rear_ft"
    spec = SPEC

    def __init__(self, settings: CableLengthSettings, dt_s: float, weight_lb: float):
        self.settings = settings
        self.weight_lb = float(weight_lb)
        self.dt_s = float(dt_s)
        self.lowpass = DiscreteLTI(_lowpass_tf(settings.lowpass_tau_s), dt_s)
        self.length_ft = settings.reference_length_ft
        self.integral_ft = 0.0
        self._e_prev: float | None = None
        self._started = False
        self._last = {"e": 0.0, "ef": 0.0}

    def retune(self, settings: CableLengthSettings) -> None:
        """New gains or limits from the next step on; the integral is kept (it is a length, ft). A new
        low-pass time constant restarts the filter at rest under the last force difference."""
        if settings.lowpass_tau_s != self.settings.lowpass_tau_s:
            self.lowpass = DiscreteLTI(_lowpass_tf(settings.lowpass_tau_s), self.dt_s)
            if self._started:
                self.lowpass.reset_steady(self._last["e"])
        self.settings = settings

    def _force_difference(self, m: Mapping[str, float]) -> float:
        d = float(m["tau_fwd_g"]) - float(m["tau_rear_g"])
        return d * self.weight_lb if self.settings.force_unit == "lb" else d

    def step(self, dt_s: float, measurements: Mapping[str, float]) -> float:
        s = self.settings
        if abs(dt_s - self.dt_s) > 1e-12 * max(1.0, dt_s):
            self.lowpass, self.dt_s, self._started = DiscreteLTI(self.lowpass.tf_c, dt_s), float(dt_s), False
        e = self._force_difference(measurements)
        if not self._started:
            self.lowpass.reset_steady(e)
            self._started = True
        ef = self.lowpass.output(e)
        self.lowpass.x = self.lowpass.next_state(e)
        on = self._switch(float(measurements["t_s"]))
        if on:
            if not self._on:
                self.integral_ft, self._e_prev = 0.0, ef
            shorten = s.kp * ef + self.integral_ft
            target = s.reference_length_ft - shorten
            limited = clip(target, s.min_length_ft, s.max_length_ft)
            increment = s.ki * 0.5 * (ef + self._e_prev) * dt_s     # trapezoidal integral
            if not (limited != target and increment * (limited - target) > 0.0):
                self.integral_ft += increment
            self._e_prev = ef
        else:
            limited = s.reference_length_ft
        self._on = on
        self.length_ft = rate_limited(self.length_ft, limited, s.length_rate_limit_ft_s, dt_s)
        self._last = {"e": e, "ef": ef}
        return self.length_ft

    def signals(self) -> dict[str, float]:
        u = self.settings.force_unit
        return {f"clc_force_diff_{u}": self._last["e"], f"clc_force_diff_filt_{u}": self._last["ef"],
                "clc_integral_ft": self.integral_ft, COMMAND: self.length_ft}
