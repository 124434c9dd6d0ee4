"""Typed, validated controller settings read from the configuration's ``[controllers.*]`` sections.

The values live in ``presets/defaults.toml`` (the paper's gains) and ``presets/controllers.toml`` (on-times,
the cable-angle ACH, design floors). The configuration layer checks types and unit-suffix signs; this
module checks what only the controllers know (a damping ratio in (0, 10], a measurement that exists, a
length range that is not empty) and names the key, the value and the allowed range when it refuses one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

from ..config import Config, ConfigError

ACH_KINDS = {"lagged-roll": "ach_lagged_roll", "cable-angle": "ach_cable_angle"}
FORCE_UNITS = ("lb", "g")


@dataclass(frozen=True)
class Bounds:
    """The allowed range of one setting: ``[lo, hi]``, either end open when its flag says so."""

    lo: float
    hi: float
    lo_inclusive: bool = True
    hi_inclusive: bool = True

    def __contains__(self, v: float) -> bool:
        return ((v >= self.lo if self.lo_inclusive else v > self.lo)
                and (v <= self.hi if self.hi_inclusive else v < self.hi))

    def __str__(self) -> str:
        return (f"{'[' if self.lo_inclusive else '('}{self.lo:g}, {self.hi:g}"
                f"{']' if self.hi_inclusive else ')'}")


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


def _number(section: str, values: Mapping[str, Any], key: str, lo: float, hi: float,
            lo_inclusive: bool = True, hi_inclusive: bool = True) -> float:
    if key not in values:
        raise ConfigError(f"key 'controllers.{section}.{key}' is missing")
    v = values[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"key 'controllers.{section}.{key}' = {v!r} must be a finite number")
    b = Bounds(lo, hi, lo_inclusive, hi_inclusive)
    if v not in b:
        raise ConfigError(f"key 'controllers.{section}.{key}' = {v!r} is out of range; allowed: {b}")
    return float(v)


def _bounded(section: str, values: Mapping[str, Any], bounds: Mapping[str, Bounds]) -> None:
    for key, b in bounds.items():
        _number(section, values, key, b.lo, b.hi, b.lo_inclusive, b.hi_inclusive)


def check_times(name: str, on_s: float, off_s: float | None) -> None:
    """An on-time >= 0 and an off-time after it (or none)."""
    if not (math.isfinite(on_s) and on_s >= 0.0):
        raise ConfigError(f"{name} on-time on_s = {on_s!r} is out of range; allowed: [0, inf)")
    if off_s is not None and not (off_s > on_s):
        raise ConfigError(f"{name} off-time off_s = {off_s!r} must be later than on_s = {on_s!r}")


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
    on_s: float = 0.0
    off_s: float | None = None

    def __post_init__(self):
        s = self.name
        vals = {"k_ft_per_rad": self.k_ft_per_rad, "zeta": self.zeta, "omega_rad_s": self.omega_rad_s,
                "washout_rad_s": self.washout_rad_s, "travel_limit_ft": self.travel_limit_ft,
                "rate_limit_ft_s": self.rate_limit_ft_s}
        _bounded(s, vals, ACH_BOUNDS)
        from ..load.model import OUTPUT_NAMES  # on use: registering the CLI's options needs no numba
        if self.measurement not in OUTPUT_NAMES or not self.measurement.endswith("_rad"):
            allowed = ", ".join(n for n in OUTPUT_NAMES if n.endswith("_rad"))
            raise ConfigError(f"key 'controllers.{s}.measurement' = {self.measurement!r} is not an angle output; "
                              f"allowed: {allowed}")
        check_times(s, self.on_s, self.off_s)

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
    force_unit: str = "lb"
    on_s: float = 0.0
    off_s: float | None = None

    def __post_init__(self):
        s = "cable_length"
        vals = self.__dict__
        _bounded(s, vals, CABLE_LENGTH_BOUNDS)
        _number(s, vals, "min_length_ft", 0.0, 1e3, lo_inclusive=False)
        _number(s, vals, "max_length_ft", self.min_length_ft, 1e3, lo_inclusive=False)
        _number(s, vals, "reference_length_ft", self.min_length_ft, self.max_length_ft)
        if self.force_unit not in FORCE_UNITS:
            raise ConfigError(f"key 'controllers.cable_length.force_unit' = {self.force_unit!r} is not allowed; "
                              f"allowed: {', '.join(FORCE_UNITS)}")
        check_times(s, self.on_s, self.off_s)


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
    v = cfg.section(f"controllers.{sec}")
    keys = ("k_ft_per_rad", "zeta", "omega_rad_s", "washout_rad_s", "travel_limit_ft", "rate_limit_ft_s")
    for key in keys + ("on_s",):
        _number(sec, v, key, -math.inf, math.inf)
    return AchSettings(sec, *(float(v[k]) for k in keys), measurement=str(v["measurement"]),
                       on_s=float(v["on_s"] if on_s is None else on_s), off_s=off_s)


def cable_length_settings(cfg: Config, on_s: float | None = None, off_s: float | None = None) -> CableLengthSettings:
    v = cfg.section("controllers.cable_length")
    keys = ("lowpass_tau_s", "kp", "ki", "reference_length_ft", "min_length_ft", "max_length_ft",
            "length_rate_limit_ft_s")
    for key in keys + ("on_s",):
        _number("cable_length", v, key, -math.inf, math.inf)
    return CableLengthSettings(*(float(v[k]) for k in keys), force_unit=str(v["force_unit"]),
                               on_s=float(v["on_s"] if on_s is None else on_s), off_s=off_s)


def design_settings(cfg: Config) -> DesignSettings:
    v = cfg.section("controllers.design")
    gm = _number("design", v, "gain_margin_floor_db", 0.0, 60.0)
    pm = _number("design", v, "phase_margin_floor_deg", 0.0, 90.0)
    dist = _number("design", v, "disturbance_roll_rad", 0.0, 1.0, lo_inclusive=False)
    speeds = tuple(float(s) for s in v["airspeeds_kt"])
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise ConfigError(f"key 'controllers.design.airspeeds_kt' = {list(speeds)!r} must hold at least 2 "
                          f"strictly increasing airspeeds")
    return DesignSettings(gm, pm, dist, speeds)
