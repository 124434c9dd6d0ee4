"""Inertia scale: all three principal moments of inertia are ``inertia_scale`` times the declared ones."""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class InertiaScale(Effect):
    name: str = "inertia_scale"
    place: str = "model"
    description: str = "moments of inertia scaled (mass distribution differs from the declared one)"
    parameters: tuple = (Parameter("inertia_scale", 0.4, 2.5, 1.0, 0.1, "multiplies Ixx, Iyy, Izz"),)

    def overrides(self, cfg, values):
        (s,) = self.check(values)
        return {"load.inertia_slug_ft2": [float(v) for v in cfg.load.inertia_slug_ft2 * s]}
