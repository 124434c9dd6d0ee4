"""Sensor effects (output side): a time delay of the whole acquisition, a bias or a scale factor of one channel.

The transforms act on the simulated channels (internal units, by quantity) and are pure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Effect, Parameter

# Typical magnitudes per quantity kind (internal units) for grid spacing and finite differences.
_TYPICAL = {"angle": 0.002, "angular_rate": 0.002, "force_ratio": 0.005, "force": 5.0, "length": 0.02,
            "velocity": 0.02}
_BIAS_BOUND = {"angle": 0.35, "angular_rate": 0.35, "force_ratio": 0.5, "force": 500.0, "length": 5.0,
               "velocity": 5.0}


@dataclass(frozen=True)
class SensorDelay(Effect):
    name: str = "sensor_delay"
    place: str = "sensor"
    description: str = "every recorded channel lags the physics by a fixed delay"
    parameters: tuple = (Parameter("delay_s", 0.0, 1.0, 0.0, 0.01, "recorded(t) = true(t - delay)"),)

    def transform_outputs(self, t_s, outputs, values):
        (d,) = self.check(values)
        t = np.asarray(t_s, dtype=float)
        return {k: np.interp(t - d, t, v) for k, v in outputs.items()}


def _kind(quantity: str) -> str:
    from ..runfile import QUANTITIES
    return QUANTITIES[quantity][0]


@dataclass(frozen=True)
class SensorBias(Effect):
    quantity: str = "phi"
    place: str = "sensor"

    def __post_init__(self):
        kind = _kind(self.quantity)
        unit = {"angle": "rad", "angular_rate": "radps", "force_ratio": "g", "force": "lb", "length": "ft",
                "velocity": "fps"}[kind]
        b = _BIAS_BOUND[kind]
        object.__setattr__(self, "name", f"sensor_bias[{self.quantity}]")
        object.__setattr__(self, "description", f"constant offset of the recorded {self.quantity}")
        object.__setattr__(self, "channels", (self.quantity,))
        object.__setattr__(self, "parameters", (Parameter(f"bias_{unit}", -b, b, 0.0, _TYPICAL[kind],
                                                          "recorded = true + bias"),))

    def applicable(self, cfg, channels):
        return self.quantity in channels

    def transform_outputs(self, t_s, outputs, values):
        (b,) = self.check(values)
        out = dict(outputs)
        if self.quantity in out:
            out[self.quantity] = out[self.quantity] + b
        return out


@dataclass(frozen=True)
class SensorScale(Effect):
    quantity: str = "phi"
    place: str = "sensor"

    def __post_init__(self):
        object.__setattr__(self, "name", f"sensor_scale[{self.quantity}]")
        object.__setattr__(self, "description", f"scale-factor error of the recorded {self.quantity}")
        object.__setattr__(self, "channels", (self.quantity,))
        object.__setattr__(self, "parameters", (Parameter("scale_error", -0.5, 0.5, 0.0, 0.01,
                                                          "recorded = (1 + error) * true"),))

    def applicable(self, cfg, channels):
        return self.quantity in channels

    def transform_outputs(self, t_s, outputs, values):
        (e,) = self.check(values)
        out = dict(outputs)
        if self.quantity in out:
            out[self.quantity] = out[self.quantity] * (1.0 + e)
        return out
