"""Hook actuator lag: the forward hook follows its command with a longer first-order lag than declared.

Only visible when the replay is driven by the recorded command (``y_cmd``); the measured hook position
drives only when no command was recorded, and then the lag is invisible.
"""

from __future__ import annotations

from dataclasses import dataclass

from .base import Effect, Parameter


@dataclass(frozen=True)
class ActuatorLag(Effect):
    name: str = "actuator_lag"
    place: str = "model"
    description: str = "forward hook drive slower than declared"
    parameters: tuple = (Parameter("extra_time_constant_s", -0.08, 1.5, 0.0, 0.02,
                                   "added to actuator.fwd_hook.time_constant_s"),)

    def applicable(self, cfg, channels):
        return "y_cmd" in channels

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        tc = cfg.fwd_hook_actuator.time_constant_s + d
        if tc <= 0.015:
            raise ValueError(f"effect '{self.name}': time constant {tc:.4f} s would be below 0.015 s")
        return {"actuator.fwd_hook.time_constant_s": float(tc)}
