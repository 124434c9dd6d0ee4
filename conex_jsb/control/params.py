"""The controllers' settings as named parameters a ground station can read and set during a run: every
controller's parameters (:data:`PARAMS`, from the registry) and the parameters of the blocks flying in one run
(:class:`ControllerParameters`, sim/stages.py).

Each controller module declares its parameters (sim/stages.py Param: ArduPilot style, a group prefix, at
most 16 characters, MAVLink's limit), each one field of its settings in its internal unit (named in ``unit``),
or its engage switch (``*_ENABLE``, 0 or 1); the allowed ranges are the settings' own: one source. Pure: no I/O;
the MAVLink adapter (telemetry/mavlink/streamer.py) carries the requests here.
"""

from __future__ import annotations

from .registry import CONTROLLERS
from ..sim.stages import ControllerParameters, ParameterError

#: Every controller's parameters, in the registry's order.
PARAMS = tuple(p for s in CONTROLLERS for p in s.all_params)

__all__ = ["PARAMS", "ControllerParameters", "ParameterError"]
