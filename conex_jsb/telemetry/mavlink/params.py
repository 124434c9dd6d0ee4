"""The MAVLink parameter protocol for the controllers: a ground station lists, reads and sets them.

Two threads meet here. The MAVLink sender thread (streamer.py) reads what the ground station sends
(non-blocking, a bounded number of datagrams per pass) and calls :meth:`ParamLink.receive`:
PARAM_REQUEST_LIST and PARAM_REQUEST_READ are answered with PARAM_VALUE from the values the simulation
last published; a PARAM_SET is queued. The simulation calls :meth:`ParamLink.control_step` before every
control step (``on_control_step`` of ``simulate_closed_loop``): it applies the queued sets through
:class:`~conex_jsb.control.params.ControllerParameters` (which checks the range), logs each as a
``param`` event (MCAP event and STATUSTEXT) and has the new value -- or, refused, the old one -- echoed
as PARAM_VALUE. Nothing here waits on the network: the simulation only pops a deque.
"""
from __future__ import annotations

import collections
from typing import Any, Callable

MAV_PARAM_TYPE_REAL32 = 9
PARAM_ID_LEN = 16


def param_name(raw: Any) -> str:
    """A PARAM_* message's ``param_id`` (str or bytes, NUL-padded to 16) as a name."""
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()


class ParamLink:
    """Between the ground station (sender thread) and the simulation (its thread)."""

    def __init__(self, system_id: int, component_id: int):
        self.system_id, self.component_id = system_id, component_id
        self._sets: collections.deque = collections.deque(maxlen=64)   # (name, value): station -> simulation
        self._names: tuple[str, ...] | None = None                     # published by the simulation
        self._values: dict[str, float] = {}
        self._next_publish_s = 0.0
        self.sets_received = 0
        self.not_for_us = 0

    # -- sender thread ------------------------------------------------------
    def _for_us(self, msg) -> bool:
        ok = (getattr(msg, "target_system", 0) in (0, self.system_id)
              and getattr(msg, "target_component", 0) in (0, self.component_id))
        if not ok:
            self.not_for_us += 1
        return ok

    def receive(self, msg, reply: Callable[[str], None], say: Callable[[int, str], None]) -> None:
        """Handle one message from the ground station. ``reply(name)`` sends that parameter's PARAM_VALUE,
        ``say(severity, text)`` a STATUSTEXT."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET") or not self._for_us(msg):
            return
        names = self._names
        if names is None:
            say(4, "no controller parameters: none flies yet")
            return
        if kind == "PARAM_REQUEST_LIST":
            for name in names:
                reply(name)
        elif kind == "PARAM_REQUEST_READ":
            i = int(msg.param_index)
            name = names[i] if 0 <= i < len(names) else param_name(msg.param_id)
            if name in self._values:
                reply(name)
        else:
            self.sets_received += 1
            self._sets.append((param_name(msg.param_id), float(msg.param_value)))

    def value_of(self, name: str) -> tuple[float, int, int]:
        """(value, count, index) for PARAM_VALUE."""
        names = self._names or ()
        return self._values[name], len(names), names.index(name)

    # -- simulation thread --------------------------------------------------
    def control_step(self, t_s: float, parameters, log: Callable[[float, str, str], None],
                     echo: Callable[[str], None]) -> None:
        if self._names is None or t_s >= self._next_publish_s:
            self._values = parameters.values()     # also an *_ENABLE switched by the controller's own times
            self._names = tuple(parameters.names())
            self._next_publish_s = t_s + 0.1
        if not self._sets:
            return
        from ...control.params import ParameterError

        while self._sets:
            name, v = self._sets.popleft()
            try:
                old, new = parameters.set(name, v)
                text = f"{name} = {new:g} (was {old:g})"
            except ParameterError as exc:
                text = str(exc)
            self._values = parameters.values()
            log(t_s, "param", text)
            if name in self._values:
                echo(name)
