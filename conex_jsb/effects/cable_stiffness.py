"""Cable stiffness scale: every cable's elastic law is ``scale`` times the declared one.

Linear cables scale ``k``; table and hysteretic cables scale the tension table (same strain points).
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class CableStiffness(Effect):
    name: str = "cable_stiffness"
    place: str = "model"
    description: str = "cable elastic force scaled (stiffer or softer slings than declared)"
    parameters: tuple = (Parameter("stiffness_scale", 0.3, 3.0, 1.0, 0.1, "multiplies k or the tension table"),)

    def overrides(self, cfg, values):
        (scale,) = self.check(values)
        out = {}
        if any(m == "linear" for m in cfg.cable.model):
            out["cable.linear_stiffness_lb_ft"] = float(cfg.cable.linear_stiffness_lb_ft * scale)
        if any(m != "linear" for m in cfg.cable.model):
            out["cable.table_tension_lb"] = [float(v) for v in cfg.cable.table_tension_lb * scale]
            out["cable.curve"] = "table"   # the effective points, scaled, given as a table
        return out
