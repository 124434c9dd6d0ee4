"""Airspeed calibration error: the recorded airspeed is ``(1 + error)`` times the true airspeed. Not on a flight:
there the hooks' speed through the air is the load's airspeed and the recorded airspeed drives nothing (a 10 %
error moved no replayed channel: exactly zero change)."""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter
from .instruments import is_flight


@dataclass(frozen=True)
class AirspeedCalibration(Effect):
    name: str = "airspeed_calibration"
    place: str = "input"
    description: str = "recorded airspeed reads high (positive) or low by a fraction"
    parameters: tuple = (Parameter("airspeed_scale_error", -0.3, 0.3, 0.0, 0.02,
                                   "recorded = (1 + error) * true"),)

    def applicable(self, cfg, channels):
        return not is_flight(channels)

    def transform_inputs(self, t_s, inputs, values):
        (e,) = self.check(values)
        out = dict(inputs)
        out["airspeed"] = inputs["airspeed"] / (1.0 + e)
        return out
