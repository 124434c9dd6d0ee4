"""Aerodynamic rate damping about one body axis: ``M_i += qbar S l C_i omega_i l / (2 V)``.

One effect per axis (roll ``Cl_p``, pitch ``Cm_q``, yaw ``Cn_r``), added to the declared coefficient.
Negative values damp.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter

AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class RateDamping(Effect):
    axis: str = "yaw"
    place: str = "model"

    def __post_init__(self):
        if self.axis not in AXES:
            raise ValueError(f"rate damping axis '{self.axis}' is unknown; allowed: {', '.join(AXES)}")
        object.__setattr__(self, "name", f"rate_damping_{self.axis}")
        object.__setattr__(self, "description", f"aerodynamic {self.axis} rate damping (per rad of reduced rate)")
        object.__setattr__(self, "parameters", (Parameter(f"d_rate_damping_{self.axis}_per_rad", -6.0, 6.0, 0.0, 0.2,
                                                          "added to the declared coefficient"),))

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        key = f"rate_damping_{self.axis}_per_rad"
        return {f"aero.{key}": float(getattr(cfg.aero, key) + d)}
