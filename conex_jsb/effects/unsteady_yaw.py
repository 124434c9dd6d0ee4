"""Unsteady yaw aerodynamics: static Cn(beta) -> the paper's eqs. (4)-(5) (the paper's second fix).

``Cn = Cn_static + g H(s) dbeta`` with ``H = G - a0`` the lagging part of the Table 1 fit and ``g`` the
``unsteady_gain`` (1 = the paper's coefficients). Scaling H by g keeps the denominator (the lag's time
scales) and moves the numerator: ``a2 -> a0 b2 + g (a2 - a0 b2)``, ``a1 -> a0 b1 + g (a1 - a0 b1)``.
Applicable only to a model declared with static yaw aerodynamics.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class UnsteadyYaw(Effect):
    name: str = "unsteady_yaw"
    place: str = "model"
    switch: bool = True
    description: str = "unsteady (lagged) yaw moment of the box, paper eqs. 4-5"
    parameters: tuple = (Parameter("unsteady_gain", 0.0, 2.5, 0.0, 0.1,
                                   "scale of the lagging part H = G - a0 of the yaw transfer function"),)

    def applicable(self, cfg, channels):
        return cfg.aero.enabled and cfg.aero.model == "static"

    def overrides(self, cfg, values):
        (g,) = self.check(values)
        uy = cfg.aero.unsteady_yaw
        a0 = uy.a0_per_deg
        return {"aero.model": "unsteady",
                "aero.unsteady_yaw.a2_s2_per_deg": float(a0 * uy.b2_s2 + g * (uy.a2_s2_per_deg - a0 * uy.b2_s2)),
                "aero.unsteady_yaw.a1_s_per_deg": float(a0 * uy.b1_s + g * (uy.a1_s_per_deg - a0 * uy.b1_s))}
