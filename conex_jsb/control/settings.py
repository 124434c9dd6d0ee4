"""Typed, validated controller settings read from the configuration's ``[controllers.*]`` sections.

The values live in ``presets/defaults.toml`` (the paper's gains) and ``presets/controllers.toml`` (on-times,
the cable-angle ACH, design floors). The configuration layer checks types and unit-suffix signs; this
module checks what only the controllers know (a damping ratio in (0, 10], a measurement that exists, a
length range that is not empty) and names the key, the value and the allowed range when it refuses one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

from ..config import Config, ConfigError
from ..schema import LOAD_AIRSPEED, NONNEGATIVE, Field, Range, check, error, missing

ACH_KINDS = {"lagged-roll": "ach_lagged_roll", "cable-angle": "ach_cable_angle"}
FORCE_UNITS = ("lb", "g")

Bounds = Range      # the allowed range of one setting (the ground station's parameters use the same)

#: The ranges the controllers accept (one source: the settings' checks and the ground station's parameters).
ACH_BOUNDS = {
    "k_ft_per_rad": Bounds(-1e4, 1e4),
    "zeta": Bounds(0.0, 10.0, lo_inclusive=False),
    "omega_rad_s": Bounds(0.0, 1e3, lo_inclusive=False),
    "washout_rad_s": Bounds(0.0, 1e3, lo_inclusive=False),
    "travel_limit_ft": Bounds(0.0, 100.0, lo_inclusive=False),
    "rate_limit_ft_s": Bounds(0.0, 1e3, lo_inclusive=False),
}
CABLE_LENGTH_BOUNDS = {
    "lowpass_tau_s": Bounds(0.0, 1e4, lo_inclusive=False),
    "kp": Bounds(0.0, 10.0),
    "ki": Bounds(0.0, 10.0),
    "length_rate_limit_ft_s": Bounds(0.0, 1e3, lo_inclusive=False),
}
LENGTH = Bounds(0.0, 1e3, lo_inclusive=False)
ACH_FIELDS = {**{k: Field("number", range=b) for k, b in ACH_BOUNDS.items()},
              "measurement": Field("str"), "on_s": Field("number", range=NONNEGATIVE)}
CABLE_LENGTH_FIELDS = {**{k: Field("number", range=b) for k, b in CABLE_LENGTH_BOUNDS.items()},
                       "reference_length_ft": Field("number", range=LENGTH),
                       "min_length_ft": Field("number", range=LENGTH), "max_length_ft": Field("number", range=LENGTH),
                       "force_unit": Field("str", choices=FORCE_UNITS), "on_s": Field("number", range=NONNEGATIVE)}
DESIGN_FIELDS = {"gain_margin_floor_db": Field("number", range=Bounds(0.0, 60.0)),
                 "phase_margin_floor_deg": Field("number", range=Bounds(0.0, 90.0)),
                 "disturbance_roll_rad": Field("number", range=Bounds(0.0, 1.0, lo_inclusive=False)),
                 "airspeeds_kt": Field("list", item=LOAD_AIRSPEED)}


def checked_section(section: str, values: Mapping[str, Any], fields: Mapping[str, Field]) -> dict[str, Any]:
    """The keys of ``fields`` in ``values`` (the section ``[controllers.<section>]``), each checked."""
    out = {}
    for key, f in fields.items():
        dotted = f"controllers.{section}.{key}"
        if key not in values:
            raise missing(dotted, f)
        out[key] = check(dotted, values[key], f)
    return out


def check_times(name: str, on_s: float, off_s: float | None) -> None:
    """An on-time >= 0 and an off-time after it (or none)."""
    check(f"controllers.{name}.on_s", on_s, Field("number", range=NONNEGATIVE))
    if off_s is not None and not (off_s > on_s):
        raise error(f"controllers.{name}.off_s", off_s, f"must be later than on_s = {on_s!r}",
                    str(Bounds(on_s, float("inf"), lo_inclusive=False)))


@dataclass(frozen=True)
class AchSettings:
    """Eq. (6), ``Y_cmd / dm = K w^2 s / ((s + w_wo)(s^2 + 2 zeta w s + w^2))``, with hook limits and on/off times.

    ``measurement`` is the output fed back (``phi_rad`` for the lagged-roll ACH, ``phi_fwd_rad`` for the
    cable-angle ACH); ``k_ft_per_rad`` may be negative (the sign is part of the design).
    """

    name: str
    k_ft_per_rad: float
    zeta: float
    omega_rad_s: float
    washout_rad_s: float
    travel_limit_ft: float
    rate_limit_ft_s: float
    measurement: str
    on_s: float
    off_s: float | None = None     # None: flies to the end of the run

    def __post_init__(self):
        s = self.name
        checked_section(s, self.__dict__, ACH_FIELDS)
        from ..load.model import OUTPUT_NAMES  # on use: registering the CLI's options needs no numba
        if self.measurement not in OUTPUT_NAMES or not self.measurement.endswith("_rad"):
            raise error(f"controllers.{s}.measurement", self.measurement, "is not an angle output",
                        ", ".join(n for n in OUTPUT_NAMES if n.endswith("_rad")))
        check_times(s, self.on_s, self.off_s)

    def make_block(self, dt_s: float, cfg: Config):
        from .blocks import LaggedFeedbackACH    # on use: python-control (the blocks' filters)
        return LaggedFeedbackACH(self, dt_s)

    def with_gains(self, k_ft_per_rad: float, zeta: float, omega_rad_s: float) -> "AchSettings":
        return replace(self, k_ft_per_rad=float(k_ft_per_rad), zeta=float(zeta), omega_rad_s=float(omega_rad_s))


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
        from .blocks import CableLengthController    # on use: python-control (the blocks' filters)
        return CableLengthController(self, dt_s, cfg.load.weight_lb)


@dataclass(frozen=True)
class DesignSettings:
    gain_margin_floor_db: float
    phase_margin_floor_deg: float
    disturbance_roll_rad: float
    airspeeds_kt: tuple[float, ...]


def ach_settings(cfg: Config, kind: str = "lagged-roll", on_s: float | None = None,
                 off_s: float | None = None) -> AchSettings:
    """The ACH of ``kind`` ('lagged-roll' or 'cable-angle') from ``cfg``; ``on_s`` overrides the config's."""
    if kind not in ACH_KINDS:
        raise ConfigError(f"ACH kind '{kind}' is unknown; allowed: {', '.join(ACH_KINDS)}")
    sec = ACH_KINDS[kind]
    v = checked_section(sec, cfg.section(f"controllers.{sec}"), ACH_FIELDS)
    if on_s is not None:
        v["on_s"] = float(on_s)
    return AchSettings(sec, **v, off_s=off_s)


def cable_length_settings(cfg: Config, on_s: float | None = None, off_s: float | None = None) -> CableLengthSettings:
    v = checked_section("cable_length", cfg.section("controllers.cable_length"), CABLE_LENGTH_FIELDS)
    if on_s is not None:
        v["on_s"] = float(on_s)
    return CableLengthSettings(**v, off_s=off_s)


def design_settings(cfg: Config) -> DesignSettings:
    v = checked_section("design", cfg.section("controllers.design"), DESIGN_FIELDS)
    speeds = tuple(v["airspeeds_kt"])
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise error("controllers.design.airspeeds_kt", list(speeds), "is not allowed",
                    "at least 2 strictly increasing airspeeds")
    return DesignSettings(v["gain_margin_floor_db"], v["phase_margin_floor_deg"], v["disturbance_roll_rad"], speeds)
