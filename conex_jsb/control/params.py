"""The controllers' settings as named parameters a ground station can read and set during a run.

Names follow ArduPilot's style (upper case, a group prefix, at most 16 characters, MAVLink's limit). Each
parameter is one field of :class:`~.settings.AchSettings` or :class:`~.settings.CableLengthSettings`
(in its internal unit, named in ``unit``), or a controller's engage switch (``*_ENABLE``, 0 or 1). The
allowed ranges are the settings' own (``ACH_BOUNDS``, ``CABLE_LENGTH_BOUNDS``): one source. Pure: no I/O;
the MAVLink adapter (telemetry/mavlink/params.py) carries the requests here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .settings import ACH_BOUNDS, CABLE_LENGTH_BOUNDS, Bounds

SWITCH = Bounds(0.0, 1.0)


@dataclass(frozen=True)
class Param:
    name: str           # <= 16 characters
    block: str          # "ach" or "clc"
    field: str | None   # settings field; None: the engage switch
    bounds: Bounds
    unit: str

    @property
    def allowed(self) -> str:
        return "0 or 1" if self.bounds is SWITCH else str(self.bounds)


PARAMS = (
    Param("ACH_ENABLE", "ach", None, SWITCH, "0/1"),
    Param("ACH_K", "ach", "k_ft_per_rad", ACH_BOUNDS["k_ft_per_rad"], "ft/rad"),
    Param("ACH_ZETA", "ach", "zeta", ACH_BOUNDS["zeta"], "-"),
    Param("ACH_OMEGA", "ach", "omega_rad_s", ACH_BOUNDS["omega_rad_s"], "rad/s"),
    Param("ACH_WASHOUT", "ach", "washout_rad_s", ACH_BOUNDS["washout_rad_s"], "rad/s"),
    Param("ACH_TRAVEL", "ach", "travel_limit_ft", ACH_BOUNDS["travel_limit_ft"], "ft"),
    Param("ACH_RATE", "ach", "rate_limit_ft_s", ACH_BOUNDS["rate_limit_ft_s"], "ft/s"),
    # a gain-scheduled ACH only: 1 its gains follow the schedule; a set of ACH_K/ZETA/OMEGA makes it 0 (they hold)
    Param("ACH_SCHED", "ach", "follow_schedule", SWITCH, "0/1"),
    Param("CLC_ENABLE", "clc", None, SWITCH, "0/1"),
    Param("CLC_KP", "clc", "kp", CABLE_LENGTH_BOUNDS["kp"], "ft/force unit"),
    Param("CLC_KI", "clc", "ki", CABLE_LENGTH_BOUNDS["ki"], "ft/(force unit s)"),
    Param("CLC_TAU", "clc", "lowpass_tau_s", CABLE_LENGTH_BOUNDS["lowpass_tau_s"], "s"),
    Param("CLC_RATE", "clc", "length_rate_limit_ft_s", CABLE_LENGTH_BOUNDS["length_rate_limit_ft_s"], "ft/s"),
)
assert all(len(p.name) <= 16 for p in PARAMS)


class ParameterError(ValueError):
    """A parameter set that is refused; the text names the parameter, the value and the allowed range."""


class ControllerParameters:
    """The parameters of the controller blocks flying in one run (``ach``, ``clc``: blocks or None).

    ``values()`` reads them; ``set(name, value)`` checks and applies one (raises :class:`ParameterError`,
    leaving the block as it was). Call ``set`` from the simulation's thread, between control steps: the
    change acts from the next step on.
    """

    def __init__(self, ach=None, clc=None):
        self._blocks = {"ach": ach, "clc": clc}
        self.params = tuple(p for p in PARAMS if hasattr(self._blocks[p.block], "retune") and (
            p.field is None or p.bounds is not SWITCH or hasattr(self._blocks[p.block], p.field)))
        self._by_name = {p.name: p for p in self.params}

    def names(self) -> list[str]:
        return [p.name for p in self.params]

    def param(self, name: str) -> Param:
        try:
            return self._by_name[name]
        except KeyError:
            known = ", ".join(self.names()) or "none (no controller flies in this run)"
            raise ParameterError(f"{name}: no such parameter; known: {known}") from None

    def get(self, name: str) -> float:
        p = self.param(name)
        block = self._blocks[p.block]
        if p.field is None:
            return 1.0 if block.engaged else 0.0
        return float(getattr(block if p.bounds is SWITCH else block.settings, p.field))

    def values(self) -> dict[str, float]:
        return {p.name: self.get(p.name) for p in self.params}

    def set(self, name: str, value: float) -> tuple[float, float]:
        """Apply ``name = value``; returns ``(old, new)``. Refused (ParameterError) when out of range."""
        p = self.param(name)
        old = self.get(name)
        v = float(value)
        if not math.isfinite(v) or v not in p.bounds or (p.bounds is SWITCH and v not in (0.0, 1.0)):
            raise ParameterError(f"{name}={v:g} refused; allowed {p.allowed}")
        block = self._blocks[p.block]
        if p.field is None:
            block.enabled = v == 1.0
        elif p.bounds is SWITCH:
            setattr(block, p.field, v == 1.0)
        else:
            block.retune(replace(block.settings, **{p.field: v}))
        return old, self.get(name)
