"""The yaw-rate damper (YRD): the forward hook's lateral command proportional to the load's measured yaw rate,
``Y_cmd = -K r`` (ft; ``r`` the load's yaw rate about its z axis, rad/s, ``r_radps``), within a travel limit
and at the hook's rate limit. Beyond the paper: a proportional damper on the roll-yaw mode the paper's ACH
reaches through the roll angle. With docs/model.md's signs (Y positive right, r positive nose right) a
positive ``K`` moves the hook against the yaw rate and damps the mode (tests/control/test_yaw_damper.py:
the linear model's weakest mode at 78 kt). Settings ``[controllers.yaw_damper]`` (presets/controllers.toml);
off unless a run asks for it (``--yaw-damper``). Pure: no I/O; light (no python-control).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..schema import NONNEGATIVE, Field, Range
from .settings import checked_section, check_times
from ..sim.stages import HOOK_LATERAL, ControllerSpec, Param, Signal, SwitchedBlock, clip, rate_limited

SECTION = "yaw_damper"
COMMAND = "yrd_y_cmd_ft"        # the damper's lateral hook command, ft (added to the open-loop input)
ON = "yrd_on"
MEASUREMENT = "r_radps"

BOUNDS = {
    "gain_ft_per_radps": Range(0.0, 100.0),
    "travel_limit_ft": Range(0.0, 100.0, lo_inclusive=False),
    "rate_limit_ft_s": Range(0.0, 1e3, lo_inclusive=False),
}
FIELDS = {**{k: Field("number", range=b) for k, b in BOUNDS.items()}, "on_s": Field("number", range=NONNEGATIVE)}


@dataclass(frozen=True)
class YawDamperSettings:
    """``Y_cmd = -gain r`` within +-``travel_limit_ft`` at ``rate_limit_ft_s``, on from ``on_s`` to ``off_s``."""

    gain_ft_per_radps: float
    travel_limit_ft: float
    rate_limit_ft_s: float
    on_s: float
    off_s: float | None = None     # None: flies to the end of the run

    def __post_init__(self):
        checked_section(SECTION, self.__dict__, FIELDS)
        check_times(SECTION, self.on_s, self.off_s)

    def make_block(self, dt_s: float, cfg) -> "YawRateDamper":
        return YawRateDamper(self)


def settings(cfg, on_s: float | None = None, off_s: float | None = None) -> YawDamperSettings:
    v = checked_section(SECTION, cfg.section(f"controllers.{SECTION}"), FIELDS)
    if on_s is not None:
        v["on_s"] = float(on_s)
    return YawDamperSettings(**v, off_s=off_s)


def add_args(g, flight: bool) -> None:
    g.add_argument("--yaw-damper", action="store_true",
                   help="yaw-rate damper on the forward hook in the loop (lateral command against the load's "
                        "yaw rate; [controllers.yaw_damper])")


def from_args(args, cfg):
    return settings(cfg, args.yrd_on, args.yrd_off) if getattr(args, "yaw_damper", False) else None


SPEC = ControllerSpec(
    key=SECTION, prefix="yrd", label="yaw-rate damper", mode="yaw damper", title="yaw-rate damper (YRD)",
    output=HOOK_LATERAL, measurements=(MEASUREMENT,),
    command=Signal(COMMAND, "Yaw-rate damper lateral hook command, ft."),
    on=Signal(ON, "1 when the yaw-rate damper is engaged."),
    params=(Param("YRD_GAIN", "yrd", "gain_ft_per_radps", BOUNDS["gain_ft_per_radps"], "ft/(rad/s)"),
            Param("YRD_TRAVEL", "yrd", "travel_limit_ft", BOUNDS["travel_limit_ft"], "ft"),
            Param("YRD_RATE", "yrd", "rate_limit_ft_s", BOUNDS["rate_limit_ft_s"], "ft/s")),
    settings=settings, flag="--yaw-damper", add_args=add_args, from_args=from_args)


class YawRateDamper(SwitchedBlock):
    """The damper's block: the command moves toward ``-gain r`` (clipped to the travel) at the rate limit; off,
    it returns to zero at the rate limit."""

    spec = SPEC

    def __init__(self, settings: YawDamperSettings):
        self.settings = settings
        self.y_cmd_ft = 0.0
        self._r_radps = 0.0

    def retune(self, settings: YawDamperSettings) -> None:
        """New gain or limits from the next step on (the block has no state but its command)."""
        self.settings = settings

    def step(self, dt_s: float, measurements) -> float:
        s = self.settings
        r = float(measurements[MEASUREMENT])
        on = self._switch(float(measurements["t_s"]))
        target = clip(-s.gain_ft_per_radps * r, -s.travel_limit_ft, s.travel_limit_ft) if on else 0.0
        self._on = on
        self.y_cmd_ft = rate_limited(self.y_cmd_ft, target, s.rate_limit_ft_s, dt_s)
        self._r_radps = r
        return self.y_cmd_ft

    def signals(self) -> dict[str, float]:
        return {"yrd_input_radps": self._r_radps, COMMAND: self.y_cmd_ft}
