"""What every controller's settings share: a ``[controllers.*]`` section read key by key and checked, the on/off
times, and the design floors of ``[controllers.design]``. Each controller module (ach.py, cable_length.py,
yaw_damper.py) declares its own fields and ranges with these.

The values live in ``presets/defaults.toml`` (the paper's gains) and ``presets/controllers.toml`` (on-times,
the cable-angle ACH, design floors). The configuration layer checks types and unit-suffix signs; this
module checks what only the controllers know (a damping ratio in (0, 10], a measurement that exists, a
length range that is not empty) and names the key, the value and the allowed range when it refuses one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from ..config import Config
from ..schema import LOAD_AIRSPEED, NONNEGATIVE, Field, Range, check, error, missing


Bounds = Range      # the allowed range of one setting (the ground station's parameters use the same)

LENGTH = Bounds(0.0, 1e3, lo_inclusive=False)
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
class DesignSettings:
    gain_margin_floor_db: float
    phase_margin_floor_deg: float
    disturbance_roll_rad: float
    airspeeds_kt: tuple[float, ...]


def design_settings(cfg: Config) -> DesignSettings:
    v = checked_section("design", cfg.section("controllers.design"), DESIGN_FIELDS)
    speeds = tuple(v["airspeeds_kt"])
    if len(speeds) < 2 or any(b <= a for a, b in zip(speeds, speeds[1:])):
        raise error("controllers.design.airspeeds_kt", list(speeds), "is not allowed",
                    "at least 2 strictly increasing airspeeds")
    return DesignSettings(v["gain_margin_floor_db"], v["phase_margin_floor_deg"], v["disturbance_roll_rad"], speeds)
