"""Aerodynamic side-force slope: ``F_y += 1/2 rho S_ref CY_beta |u_a| v_a`` at the box centre (``aero.side_force_slope_per_rad``).

MODEL.md's cross-flow drag has no side force to first order in sideslip; a bluff box's axial drag turning with
the relative wind gives one (docs/paper-comparison.md, "Controllers"). The added value is bounded so the total
(declared + added) stays at or below ``validation.side_force_slope_total_max_per_rad`` (0: a quasi-steady side
force opposes the sideslip; provenance in presets/validation.toml); :func:`conex_jsb.effects.library` sets the
bound from the declared configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter

KEY = "side_force_slope_per_rad"


@dataclass(frozen=True)
class SideForceSlope(Effect):
    place: str = "model"
    upper_per_rad: float = 3.0    # upper bound of the added value (library(): from the declared slope)

    def __post_init__(self):
        object.__setattr__(self, "name", "side_force_slope")
        object.__setattr__(self, "description", "aerodynamic side-force slope CY_beta (per rad, on S_ref)")
        object.__setattr__(self, "parameters", (Parameter(f"d_{KEY}", -3.0, float(self.upper_per_rad), 0.0, 0.1,
                                                          "added to the declared slope"),))

    @staticmethod
    def bounded_by(cfg) -> "SideForceSlope":
        """The effect with its upper bound from the declared slope and the physical total bound."""
        max_total = float(cfg.section("validation").get("side_force_slope_total_max_per_rad", 3.0))
        return SideForceSlope(upper_per_rad=max(max_total - float(getattr(cfg.aero, KEY)), 0.0))

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {f"aero.{KEY}": float(getattr(cfg.aero, KEY) + d)}
