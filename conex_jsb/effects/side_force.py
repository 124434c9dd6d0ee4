"""Aerodynamic side-force slope: ``F_y += 1/2 rho S_ref CY_beta |u_a| v_a`` at the box centre (``aero.side_force_slope_per_rad``).

docs/model.md's cross-flow drag has no side force to first order in sideslip; a bluff box's axial drag turning with
the relative wind gives one (docs/paper-comparison.md, "Controllers"). The added value is bounded so the total
(declared + added) stays at or below ``validation.side_force_slope_total_max_per_rad`` (0: a quasi-steady side
force opposes the sideslip; provenance in presets/validation.toml); :func:`conex_jsb.effects.library` sets the
bound from the declared configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..config import preset_section
from .base import Effect, Parameter

KEY = "side_force_slope_per_rad"


@dataclass(frozen=True)
class SideForceSlope(Effect):
    place: str = "model"
    upper_per_rad: float | None = None   # upper bound of the added value; None: the shipped presets' (bounded_by)

    def __post_init__(self):
        object.__setattr__(self, "name", "side_force_slope")
        object.__setattr__(self, "description", "aerodynamic side-force slope CY_beta (per rad, on S_ref)")
        object.__setattr__(self, "parameters", (Parameter(f"d_{KEY}", -3.0, self._upper(), 0.0, 0.1,
                                                          "added to the declared slope"),))

    def _upper(self) -> float:
        if self.upper_per_rad is not None:
            return float(self.upper_per_rad)
        return upper_bound(preset_section("validation"), preset_section("aero")[KEY])

    @staticmethod
    def bounded_by(cfg) -> "SideForceSlope":
        """The effect with its upper bound from the declared slope and the physical total bound."""
        return SideForceSlope(upper_per_rad=upper_bound(cfg.section("validation"), getattr(cfg.aero, KEY)))

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {f"aero.{KEY}": float(getattr(cfg.aero, KEY) + d)}


def upper_bound(validation: dict, declared_per_rad: float) -> float:
    """``max(validation.side_force_slope_total_max_per_rad - declared, 0)``: the added value's upper bound."""
    return max(float(validation["side_force_slope_total_max_per_rad"]) - float(declared_per_rad), 0.0)
