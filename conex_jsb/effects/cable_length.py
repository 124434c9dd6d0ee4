"""Cable length mismatch: the sling legs are not the declared equal lengths.

``rear_minus_front_ft`` lengthens the rear pair (cables 1, 2) by half of it and shortens the front pair
(3, 4) by half; ``left_minus_right_ft`` does the same to the left (1, 4) and right (2, 3) legs. Both are
relative to the declared per-cable offsets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Effect, Parameter

_PATTERN = {"rear_minus_front": np.array([0.5, 0.5, -0.5, -0.5]),
            "left_minus_right": np.array([0.5, -0.5, -0.5, 0.5])}


@dataclass(frozen=True)
class CableLengthMismatch(Effect):
    pattern: str = "left_minus_right"
    place: str = "model"

    def __post_init__(self):
        if self.pattern not in _PATTERN:
            raise ValueError(f"cable length pattern '{self.pattern}' is unknown; allowed: {', '.join(_PATTERN)}")
        object.__setattr__(self, "name", f"cable_length_{self.pattern}")
        object.__setattr__(self, "description", f"sling legs unequal: {self.pattern.replace('_', ' ')}")
        object.__setattr__(self, "parameters", (Parameter(f"{self.pattern}_ft", -1.5, 1.5, 0.0, 0.05,
                                                          "length difference between the two groups of legs"),))

    def overrides(self, cfg, values):
        (d,) = self.check(values)
        return {"rig.cable_length_offset_ft": [float(v) for v in cfg.rig.cable_length_offset_ft + d * _PATTERN[self.pattern]]}
