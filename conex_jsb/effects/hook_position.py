"""Hook position offsets on the tunnel: the rear hook higher, or the hooks further apart, than declared.

Both move the tunnel's fixed hooks (``rig``); on a flight the recorded aircraft motion places the hooks and
these change nothing (a flight's station offset is :mod:`conex_jsb.effects.hook_station`)."""

from __future__ import annotations

from dataclasses import dataclass

from ..units import FT_PER_IN
from .base import Effect, Parameter


def _tunnel(channels) -> bool:
    return not any(q.startswith("ac_") for q in channels)


@dataclass(frozen=True)
class RearHookHeight(Effect):
    name: str = "rear_hook_height"
    place: str = "model"
    description: str = "rear hook higher (positive) than declared"
    parameters: tuple = (Parameter("rear_hook_raise_offset_ft", -2.5, 2.5, 0.0, 0.1,
                                   "added to rig.rear_hook_raise_in"),)

    def applicable(self, cfg, channels):
        return _tunnel(channels)

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {"rig.rear_hook_raise_in": float(cfg.rig.rear_hook_raise_in + d / FT_PER_IN)}


@dataclass(frozen=True)
class HookSeparation(Effect):
    name: str = "hook_separation"
    place: str = "model"
    description: str = "hooks further apart (positive) than declared"
    parameters: tuple = (Parameter("hook_separation_offset_ft", -3.0, 3.0, 0.0, 0.1,
                                   "added to rig.hook_separation_in"),)

    def applicable(self, cfg, channels):
        return _tunnel(channels)

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {"rig.hook_separation_in": float(cfg.rig.hook_separation_in + d / FT_PER_IN)}
