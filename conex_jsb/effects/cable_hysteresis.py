"""Cable hysteresis: the tension loops about the averaged curve (Bouc-Wen), the paper's "ideal" model.

Switches every cable to ``hysteretic`` with loop half-width ``hysteresis_half_width`` (fraction of the
averaged tension). Applicable when every cable follows the table (then a zero width changes nothing);
linear cables first need the cable-curve effect.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class CableHysteresis(Effect):
    name: str = "cable_hysteresis"
    place: str = "model"
    switch: bool = True
    description: str = "hysteretic (Bouc-Wen) cable tension about the averaged loading/unloading curve"
    parameters: tuple = (Parameter("hysteresis_half_width", 0.0, 0.6, 0.0, 0.05,
                                   "loop half-width, fraction of the averaged tension"),)

    def applicable(self, cfg, channels):
        return all(m == "table" for m in cfg.cable.model)

    def overrides(self, cfg, values):
        (w,) = self.check(values)
        return {"cable.model": "hysteretic", "cable.hysteresis_half_width": float(w)}
