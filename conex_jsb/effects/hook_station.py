"""A flight's rear-hook station offset: the rear hook sits elsewhere on the aircraft than the record declares.

On a flight the hooks move with the aircraft: hook h is at ``r_cg + R_eb s_h`` with ``s_h`` its station from
the aircraft's c.g. in body axes B (x forward, z down; the measured run's sidecar ``[aircraft]``
``hook_rear_b_ft``). The tunnel's :class:`~conex_jsb.effects.hook_position.RearHookHeight` moves a fixed hook in
the tunnel frame and has nothing to act on there; this effect moves the declared station instead, an input of
the flight replay (``hook_stations_b_ft`` among the replay's inputs, :meth:`Replayer.inputs`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Effect, Parameter

STATIONS = "hook_stations_b_ft"   # the replay's input: (2, 3) forward and rear hook stations, body axes, ft


AXES = {"x": (0, "aft (-) or forward (+)"), "z": (2, "higher (-) or lower (+)")}


@dataclass(frozen=True)
class RearHookStation(Effect):
    """One axis of the rear hook's station offset (body x forward, z down; ft), one parameter each (the
    attribution fits one-parameter effects): ``rear_hook_station[x]``, ``rear_hook_station[z]``."""

    axis: str = "x"
    place: str = "input"

    def __post_init__(self):
        if self.axis not in AXES:
            raise ValueError(f"rear_hook_station: axis '{self.axis}' is unknown; allowed: {', '.join(AXES)}")
        _, words = AXES[self.axis]
        object.__setattr__(self, "name", f"rear_hook_station[{self.axis}]")
        object.__setattr__(self, "description", f"the rear hook's station on the aircraft {words} of the declared "
                                                f"one, body {self.axis}")
        object.__setattr__(self, "parameters", (Parameter(f"rear_hook_d{self.axis}_b_ft", -2.5, 2.5, 0.0, 0.1,
                                                          f"added to hook_rear_b_ft's {self.axis}"),))

    def applicable(self, cfg, channels):
        return any(q.startswith("ac_") for q in channels)

    def transform_inputs(self, t_s, inputs, values):
        (d,) = self.check(values)
        out = dict(inputs)
        if STATIONS in inputs:
            s = np.array(inputs[STATIONS], dtype=float)
            s[1, AXES[self.axis][0]] += d
            out[STATIONS] = s
        return out
