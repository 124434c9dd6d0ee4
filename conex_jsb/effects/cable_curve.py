"""Cable curve: linear springs -> the measured nonlinear tension table (the paper's first fix, Fig. 10).

Switches every cable to ``table`` and scales the table's tensions by ``table_tension_scale`` (1 = the
configured curve). Applicable only when some cable is not already ``table``/``hysteretic``.
"""

from __future__ import annotations

from dataclasses import dataclass


from .base import Effect, Parameter


@dataclass(frozen=True)
class CableCurve(Effect):
    name: str = "cable_curve"
    place: str = "model"
    switch: bool = True
    description: str = "cables follow the nonlinear tension table instead of a linear spring"
    parameters: tuple = (Parameter("table_tension_scale", 0.3, 3.0, 1.0, 0.1,
                                   "multiplies the configured table tensions"),)

    def applicable(self, cfg, channels):
        return any(m == "linear" for m in cfg.cable.model)

    def overrides(self, cfg, values):
        (scale,) = self.check(values)
        return {"cable.model": "table", "cable.curve": "table",   # the effective points, scaled, given as a table
                "cable.table_tension_lb": [float(v) for v in cfg.cable.table_tension_lb * scale]}
