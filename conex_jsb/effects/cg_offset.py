"""Vertical c.g. offset: the c.g. sits ``cg_offset_down_ft`` lower in the box than declared.

Moves the lift points and the aerodynamic centre relative to the c.g. (the core's ``load.cg_below_centre_ft``).
A fore-aft or lateral c.g. offset needs a core hook that moves the aerodynamic centre too (not available).
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class CgOffset(Effect):
    name: str = "cg_offset"
    place: str = "model"
    description: str = "load c.g. lower (positive) or higher than declared"
    parameters: tuple = (Parameter("cg_offset_down_ft", -1.5, 1.5, 0.0, 0.1, "added to load.cg_below_centre_ft"),)

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {"load.cg_below_centre_ft": float(cfg.load.cg_below_centre_ft + d)}
