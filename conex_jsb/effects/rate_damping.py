"""Aerodynamic rate damping about one body axis: ``M_i += qbar S l C_i omega_i l / (2 V)``.

One effect per axis (roll ``Cl_p``, pitch ``Cm_q``, yaw ``Cn_r``), added to the declared coefficient.
Negative values damp. The total (declared + added) is bounded above by ``max_total_per_rad``
(``validation.rate_damping_total_max_per_rad``, 0: a quasi-steady rate derivative of a bluff box stabilises;
see its provenance in presets/validation.toml). The upper bound of the added value is therefore
``max(max_total - declared, 0)`` (never below "absent"); :func:`conex_jsb.effects.library` sets it from the
declared configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import preset_section
from .base import Effect, Parameter

AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class RateDamping(Effect):
    axis: str = "yaw"
    place: str = "model"
    upper_per_rad: float | None = None   # upper bound of the added value; None: the shipped presets' (bounded_by)

    def __post_init__(self):
        if self.axis not in AXES:
            raise ValueError(f"rate damping axis '{self.axis}' is unknown; allowed: {', '.join(AXES)}")
        object.__setattr__(self, "name", f"rate_damping_{self.axis}")
        object.__setattr__(self, "description", f"aerodynamic {self.axis} rate damping (per rad of reduced rate)")
        object.__setattr__(self, "parameters", (Parameter(f"d_rate_damping_{self.axis}_per_rad", -6.0,
                                                          self._upper(), 0.0, 0.2,
                                                          "added to the declared coefficient"),))

    def _upper(self) -> float:
        if self.upper_per_rad is not None:
            return float(self.upper_per_rad)
        return upper_bound(preset_section("validation"), preset_section("aero")[f"rate_damping_{self.axis}_per_rad"])

    @staticmethod
    def bounded_by(cfg, axis: str) -> "RateDamping":
        """The effect with its upper bound from the declared coefficient and the physical total bound."""
        return RateDamping(axis=axis, upper_per_rad=upper_bound(cfg.section("validation"),
                                                                getattr(cfg.aero, f"rate_damping_{axis}_per_rad")))

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        key = f"rate_damping_{self.axis}_per_rad"
        return {f"aero.{key}": float(getattr(cfg.aero, key) + d)}


def upper_bound(validation: dict, declared_per_rad: float) -> float:
    """``max(validation.rate_damping_total_max_per_rad - declared, 0)``: the added value's upper bound."""
    return max(float(validation["rate_damping_total_max_per_rad"]) - float(declared_per_rad), 0.0)
