"""The effect library: candidate corrections of the declared model, each "absent" by default.

:func:`library` lists every effect that can act on a configuration and a run's channels. One module per
effect kind; they share the interface of :mod:`conex_jsb.effects.base`.
"""

from __future__ import annotations

from typing import Iterable, Mapping

from .actuator_lag import ActuatorLag
from .airspeed_calibration import AirspeedCalibration
from .base import Applied, Effect, Parameter, apply_inputs, apply_model_effects, apply_sensors
from .cable_curve import CableCurve
from .cable_hysteresis import CableHysteresis
from .cable_length import CableLengthMismatch
from .cable_stiffness import CableStiffness
from .cg_offset import CgOffset
from .hook_position import HookSeparation, RearHookHeight
from .hook_station import RearHookStation
from .inertia_scale import InertiaScale
from .rate_damping import RateDamping
from .instruments import DEFAULT_GROUPS, instrument_groups
from ..channels import AIRCRAFT_QUANTITIES, SENSOR_QUANTITIES
from .sensor import GroupSensor, SensorBias, SensorDelay, SensorScale, group_effects
from .side_force import SideForceSlope
from .unsteady_yaw import UnsteadyYaw

# The channels a sensor bias/scale candidate may be fitted to: conex_jsb/channels.py's ``sensor`` ones (inputs and
# positions are excluded: positions and velocities are rarely measured directly, and a bias on an input is an
# input error).


def all_effects(channels: Iterable[str] = SENSOR_QUANTITIES, cfg=None,
                groups: Mapping[str, Iterable[str]] | None = None) -> list[Effect]:
    """Every effect of the library; sensor bias/scale once per quantity in ``channels``, and delay / bias /
    scale per instrument group (``groups``, default :data:`~conex_jsb.effects.instruments.DEFAULT_GROUPS`).
    With ``cfg`` (the declared configuration) the bounds that depend on it are set (rate damping, side-force
    slope: the physical total bounds)."""
    channels = list(channels)
    damping = [RateDamping.bounded_by(cfg, a) if cfg is not None else RateDamping(axis=a) for a in ("roll", "pitch", "yaw")]
    side_force = SideForceSlope.bounded_by(cfg) if cfg is not None else SideForceSlope()
    out: list[Effect] = [
        CableCurve(), CableStiffness(), CableHysteresis(), UnsteadyYaw(), *damping, side_force,
        CgOffset(), InertiaScale(), RearHookHeight(), HookSeparation(),
        RearHookStation(axis="x"), RearHookStation(axis="z"),
        CableLengthMismatch(pattern="left_minus_right"), CableLengthMismatch(pattern="rear_minus_front"),
        ActuatorLag(), AirspeedCalibration(), SensorDelay(),
    ]
    qs = [q for q in SENSOR_QUANTITIES if q in set(channels)]
    out += [SensorBias(quantity=q) for q in qs]
    out += [SensorScale(quantity=q) for q in qs]
    out += group_effects(DEFAULT_GROUPS if groups is None else groups, channels, cfg)
    return out


def library(cfg, channels: Mapping[str, object], groups: Mapping[str, Iterable[str]] | None = None) -> list[Effect]:
    """The effects applicable to configuration ``cfg`` and a run with these measured ``channels`` (instrument
    ``groups``: the run's, default by quantity)."""
    return [e for e in all_effects(channels, cfg, groups) if e.applicable(cfg, channels)]


_ALL_QUANTITIES = (*SENSOR_QUANTITIES, "airspeed", "y_hook_fwd", *AIRCRAFT_QUANTITIES)


def by_name(name: str, channels: Iterable[str] = _ALL_QUANTITIES,
            groups: Mapping[str, Iterable[str]] | None = None) -> Effect:
    channels = list(channels)
    for e in all_effects(channels, groups=groups):
        if e.name == name:
            return e
    known = ", ".join(e.name for e in all_effects(channels, groups=groups))
    from ..errors import ConfigError
    raise ConfigError(f"effect '{name}' is unknown; known: {known}")


__all__ = ["Effect", "Parameter", "Applied", "library", "all_effects", "by_name", "apply_model_effects",
           "apply_inputs", "apply_sensors", "SENSOR_QUANTITIES", "DEFAULT_GROUPS", "instrument_groups", "GroupSensor"]
