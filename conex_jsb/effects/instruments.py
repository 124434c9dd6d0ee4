"""Instrument groups: which measured quantities share one instrument (and so one latency, bias, scale).

A real acquisition system records the load's attitude and rates from one inertial unit, the hook forces and
cable tensions from load cells, the hook-force angles from gimbals, the hook position from its own sensor
and the airspeed from an air-data probe, each with its own latency and calibration; on a flight the aircraft's
motion (docs/model.md's aircraft columns) is the aircraft's GPS/INS solution, an input of the replay (it places the
hooks). The default groups are
by quantity (:data:`DEFAULT_GROUPS`); a run's sidecar may declare others in an ``[instruments]`` table::

    [instruments]
    rear_gimbal = ["theta_rear", "phi_rear"]     # group name = list of quantities (docs/model.md names)

A declared group takes its quantities out of their default groups; a declared group with a default group's
name redefines it. The command ``y_cmd`` is the rig's own output, recorded exactly, and belongs to no group.
"""

from __future__ import annotations

import re
from typing import Any, Mapping

from ..errors import ConfigError
from ..runfile import AIRCRAFT_QUANTITIES as _AIRCRAFT
from ..runfile import QUANTITIES
from ..units import to_internal

# the instruments of a slung-load test rig, by what they record (docs/model.md quantity names)
DEFAULT_GROUPS: dict[str, tuple[str, ...]] = {
    "load_imu": ("phi", "theta", "psi", "p", "q", "r"),
    "load_cells": ("tau_fwd", "tau_rear", "T1", "T2", "T3", "T4"),
    "hook_gimbals": ("theta_fwd", "phi_fwd", "theta_rear", "phi_rear"),
    "hook_position": ("y_hook_fwd",),
    "air_data": ("airspeed",),
    "aircraft_ins": _AIRCRAFT,
}
# quantities that drive the replay (an instrument error there is an input error) and those no group may hold
INPUT_QUANTITIES = ("airspeed", "y_hook_fwd", *_AIRCRAFT)
UNGROUPED = ("t", "y_cmd")
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


# the unit of each quantity kind's resolution key (presets/validation.toml: instrument_resolution_<kind>_<unit>)
_RESOLUTION_UNIT = {"angle": "deg", "angular_rate": "dps", "force_ratio": "g", "force": "lb", "length": "ft",
                    "velocity": "fps"}


def resolution(cfg, quantity: str) -> float:
    """The smallest change of ``quantity`` (docs/model.md name) its instrument resolves, internal units: the
    configuration's ``validation.instrument_resolution_<kind>_<unit>``. Below it a residual or an effect's
    signature is no evidence of anything."""
    kind = QUANTITIES[quantity][0]
    unit = _RESOLUTION_UNIT[kind]
    return float(to_internal(float(cfg.value(f"validation.instrument_resolution_{kind}_{unit}")), unit))


def is_flight(channels) -> bool:
    """A flight record: the aircraft's motion drives the hooks (docs/model.md's aircraft columns, runfile's
    ``AIRCRAFT_QUANTITIES``). On a flight the load's airspeed is the hooks' speed through the air and the
    recorded airspeed drives nothing (replay.flight_hooks)."""
    return any(q in _AIRCRAFT for q in channels)


def groupable_quantities() -> tuple[str, ...]:
    return tuple(q for q in QUANTITIES if q not in UNGROUPED)


def instrument_groups(declared: Mapping[str, Any] | None = None, where: str = "sidecar") -> dict[str, tuple[str, ...]]:
    """The run's instrument groups: the defaults with ``declared`` (the sidecar's ``[instruments]`` table)
    applied. A bad declaration raises :class:`ConfigError` naming ``where``, the group and what is allowed."""
    groups = {k: tuple(v) for k, v in DEFAULT_GROUPS.items()}
    if not declared:
        return groups
    if not isinstance(declared, Mapping):
        raise ConfigError(f"{where}: [instruments] must be a table of group = [quantities], got {declared!r}")
    allowed = groupable_quantities()
    owner: dict[str, str] = {}
    for name, qs in declared.items():
        label = f"{where}: [instruments] group '{name}'"
        if not isinstance(name, str) or not _NAME.match(name) or name in allowed:
            raise ConfigError(f"{label}: the name must be lower-case letters, digits and '_' (starting with a "
                              f"letter) and not a quantity's name")
        if isinstance(qs, str) or not isinstance(qs, (list, tuple)) or not qs:
            raise ConfigError(f"{label} = {qs!r}: must be a non-empty list of quantities, e.g. [\"phi\", \"p\"]")
        for q in qs:
            if not isinstance(q, str) or q not in allowed:
                raise ConfigError(f"{label}: quantity {q!r} is not allowed; allowed: {', '.join(allowed)}")
            if q in owner:
                raise ConfigError(f"{label}: quantity '{q}' is already in group '{owner[q]}'; a quantity belongs "
                                  f"to one instrument")
            owner[q] = name
        kinds = {q in INPUT_QUANTITIES for q in qs}
        if len(kinds) > 1:
            raise ConfigError(f"{label}: mixes measured inputs ({', '.join(q for q in qs if q in INPUT_QUANTITIES)}) "
                              f"with outputs; an input's sensor error is an input error, give it its own group")
        ac = [q for q in qs if q in _AIRCRAFT]
        if ac and len(ac) != len(qs):
            raise ConfigError(f"{label}: mixes the aircraft's motion ({', '.join(ac)}: its GPS/INS solution) with "
                              f"{', '.join(q for q in qs if q not in _AIRCRAFT)}; group aircraft quantities only "
                              f"with each other")
    out: dict[str, tuple[str, ...]] = {}
    for name, qs in groups.items():
        if name in declared:
            continue
        rest = tuple(q for q in qs if q not in owner)
        if rest:
            out[name] = rest
    out.update({name: tuple(qs) for name, qs in declared.items()})
    return out

