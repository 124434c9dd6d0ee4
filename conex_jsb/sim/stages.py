"""What a controller declares to plug into a run (:class:`ControllerSpec`, one per controller module, listed in
control/registry.py) and the one closed-loop driver that runs any ordered list of controller blocks at every
control step, in the tunnel (sim/closed_loop.py) and in flight (host/flight.py): :class:`Stages`. Light (no
python-control, no numba): the telemetry, the dialect's generator and the CLI's options read the declarations
without loading the blocks.

A stage is any block with
- ``output``: what it commands, one of :data:`OUTPUTS` -- :data:`HOOK_LATERAL` (ft, the forward hook's lateral
  position along its lateral axis, added to the open-loop hook input; several such stages add up) or
  :data:`REAR_LENGTH` (ft, the unstretched length of the rear cables, :data:`REAR_CABLES`, each keeping its
  rigging offset from the rig's ``cable_length_ft``; at most one such stage);
- ``step(dt_s, measurements) -> command`` (``measurements``: the load's outputs by ``OUTPUT_NAMES`` plus ``t_s``),
  held over the next step;
- ``signals()``: its internal signals after the last step (unit-suffixed: the run's columns), and
  ``switch_signal()``: its on flag (``{name: 1.0 or 0.0}``, telemetry only).

From the declarations follow, with no list kept by hand: the closed-loop driver's stages, the
telemetry's controller signals and on/off events (control/signals.py), the MAVLink dialect's CONEX_CONTROLLERS
fields (telemetry/mavlink/generate.py), the ground station's parameters (control/params.py), the run's
columns (each block's ``signals()``) and the command-line options (control/cli.py).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from ..errors import ConfigError
from ..schema import Range

SWITCH = Range(0.0, 1.0)       # an engage switch or a flag parameter: 0 or 1

HOOK_LATERAL = "hook_fwd_lateral_ft"     # the forward hook's lateral command, ft (docs/model.md y_cmd)
REAR_LENGTH = "rear_cable_length_ft"     # the rear cables' unstretched length, ft
OUTPUTS = (HOOK_LATERAL, REAR_LENGTH)
REAR_CABLES = (0, 1)                     # cables 1 and 2 hang from the rear hook (docs/model.md "Rigging")



@dataclass(frozen=True)
class Signal:
    """A telemetry signal: its name (a command carries its unit, ``ach_y_cmd_ft``; an on flag none, ``ach_on``)
    and the sentence the dialect gives its field."""

    name: str
    description: str


@dataclass(frozen=True)
class Param:
    """A parameter a ground station reads and sets: ArduPilot style (upper case, the controller's prefix, at
    most 16 characters, MAVLink's limit), one field of the controller's settings in its internal unit
    (``field`` None: the engage switch), the settings' own range."""

    name: str           # <= 16 characters
    block: str          # the controller's prefix ("ach", "clc", ...)
    field: str | None   # settings field; None: the engage switch
    bounds: Range
    unit: str

    @property
    def allowed(self) -> str:
        return "0 or 1" if self.bounds is SWITCH else str(self.bounds)


@dataclass(frozen=True)
class ControllerSpec:
    """One controller as a run sees it.

    ``key``: its name in a ControllerSet and in a run's sidecar (``[run.controllers.<key>]``); ``prefix``: of
    its signals (``<prefix>_*``), its parameters (``<PREFIX>_*``) and its switch-time options
    (``--<prefix>-on``, ``--<prefix>-off``); ``label``: its name in events and messages ("ACH on");
    ``mode``: its name in a sweep's mode ("ACH + cable length"); ``title``: in the dialect's description;
    ``output``: what it commands (:data:`HOOK_LATERAL` or :data:`REAR_LENGTH`); ``measurements``: the load
    outputs it reads (OUTPUT_NAMES; ``t_s`` always comes too); ``command``, ``on``: its telemetry signals;
    ``params``: its settable parameters (the engage switch ``<PREFIX>_ENABLE`` is added to them);
    ``settings(cfg, on_s=None, off_s=None)``: its settings from the configuration's section (``on_s``, ``off_s``
    override the section's switch times); ``flag``: the option that puts it in the loop, as an error names it
    ("--ach KIND"); ``add_args(group, flight)`` adds that option; ``from_args(args, cfg)`` returns its settings
    (with ``args.<prefix>_on``/``_off``) or None when the option is not given.
    """

    key: str
    prefix: str
    label: str
    mode: str
    title: str
    output: str
    measurements: tuple[str, ...]
    command: Signal
    on: Signal
    params: tuple[Param, ...]
    settings: Callable[..., Any]
    flag: str
    add_args: Callable[[Any, bool], None]
    from_args: Callable[[argparse.Namespace, Any], Any]

    def __post_init__(self):
        too_long = [p.name for p in self.all_params if len(p.name) > 16]
        if too_long:
            raise ValueError(f"controller {self.key}: parameter names longer than MAVLink's 16 characters: {too_long}")

    @property
    def all_params(self) -> tuple[Param, ...]:
        """The engage switch, then the declared parameters."""
        return (Param(f"{self.prefix.upper()}_ENABLE", self.prefix, None, SWITCH, "0/1"),) + self.params


# ------------------------------------------------------------------------------------------------------
def clip(v: float, lo: float, hi: float) -> float:
    """``v`` within [lo, hi]."""
    return lo if v < lo else hi if v > hi else v


def rate_limited(current: float, target: float, rate_per_s: float, dt_s: float) -> float:
    """``current`` moved toward ``target`` by at most ``rate_per_s * dt_s`` (an actuator's rate limit over a step)."""
    step = rate_per_s * dt_s
    return current + clip(target - current, -step, step)


class SwitchedBlock:
    """A block on and off by its settings' ``on_s``/``off_s`` (``enabled`` None) or engaged by hand (True/False);
    a stage of the closed-loop driver (:class:`Stages`) as its ``spec`` declares it; the blocks' common base."""

    enabled: bool | None = None
    _on = False
    spec: ControllerSpec | None = None      # the controller's declaration

    @property
    def output(self) -> str:
        """What the block commands (:data:`OUTPUTS`)."""
        return self.spec.output

    @property
    def on_signal(self) -> str:
        """The name of its on flag."""
        return self.spec.on.name

    def switch_signal(self) -> dict[str, float]:
        """The on flag after the last step: ``{on_signal: 1.0 or 0.0}`` (telemetry only: no unit, no CSV column)."""
        return {self.on_signal: 1.0 if self._on else 0.0}

    @property
    def engaged(self) -> bool:
        """On at the next step (by hand) or at the last one (by the times)."""
        return self._on if self.enabled is None else self.enabled

    def _switch(self, t_s: float) -> bool:
        s = self.settings
        if self.enabled is not None:
            return self.enabled
        return t_s >= s.on_s - 1e-9 and (s.off_s is None or t_s < s.off_s - 1e-9)


# ------------------------------------------------------------------------------------------------------
class Stages:
    """The controller stages of one run, in the order they step (``blocks``), and ``parameters`` (what a ground
    station reads and sets of them: :class:`ControllerParameters`)."""

    def __init__(self, blocks: Sequence = ()):
        self.blocks = tuple(blocks)
        for b in self.blocks:
            if b.output not in OUTPUTS:
                raise ConfigError(f"controller {type(b).__name__}: output '{b.output}' is unknown; allowed: "
                                  f"{', '.join(OUTPUTS)}")
        self.hook = tuple(b for b in self.blocks if b.output == HOOK_LATERAL)
        self.rear = tuple(b for b in self.blocks if b.output == REAR_LENGTH)
        if len(self.rear) > 1:
            raise ConfigError(f"{len(self.rear)} controllers command the rear cables' length "
                              f"({', '.join(type(b).__name__ for b in self.rear)}); allowed: at most one")
        self.parameters = ControllerParameters(*self.blocks)
        self._plan = tuple((b, b.output == HOOK_LATERAL) for b in self.blocks)
        self._base_rear = np.zeros(len(REAR_CABLES))

    def __bool__(self) -> bool:
        return bool(self.blocks)

    def rig(self, length_ft: np.ndarray, cable_length_ft: float) -> None:
        """Note the rear cables' rigging offsets from the rig's nominal length (``length_ft``: the run's
        unstretched lengths, ft) before the first step."""
        self._base_rear = np.asarray(length_ft)[list(REAR_CABLES)] - cable_length_ft

    def step(self, dt_s: float, measurements: Mapping[str, float], length_ft: np.ndarray | None) -> float | None:
        """One control step of every stage in order. Writes the rear cables' commanded lengths into
        ``length_ft`` (in place; may be None without a rear-length stage) and returns the hook stages' summed
        lateral command, ft (None: no hook stage)."""
        hook = None
        for b, to_hook in self._plan:
            command = b.step(dt_s, measurements)
            if to_hook:
                hook = command if hook is None else hook + command
            else:
                for j, c in enumerate(REAR_CABLES):
                    length_ft[c] = command + self._base_rear[j]
        return hook

    def signals(self) -> dict[str, float]:
        """Every stage's internal signals after the last step (unit-suffixed: the run's columns)."""
        out: dict[str, float] = {}
        for b in self.blocks:
            out.update(b.signals())
        return out

    def switches(self) -> dict[str, float]:
        """Every stage's on flag after the last step (telemetry only: no unit, no column)."""
        out: dict[str, float] = {}
        for b in self.blocks:
            out.update(b.switch_signal())
        return out


# ------------------------------------------------------------------------------------------------------
class ParameterError(ValueError):
    """A parameter set that is refused; the text names the parameter, the value and the allowed range."""


class ControllerParameters:
    """The parameters of the controller blocks flying in one run (``blocks``: each with its ``spec``; None
    entries are skipped).

    ``values()`` reads them; ``set(name, value)`` checks and applies one (raises :class:`ParameterError`,
    leaving the block as it was). Call ``set`` from the simulation's thread, between control steps: the
    change acts from the next step on.
    """

    def __init__(self, *blocks):
        owned = [(p, b) for b in blocks if b is not None and hasattr(b, "retune") for p in b.spec.all_params
                 if p.field is None or p.bounds is not SWITCH or hasattr(b, p.field)]
        self.params = tuple(p for p, _ in owned)
        self._by_name = {p.name: p for p in self.params}
        self._owner = {p.name: b for p, b in owned}

    def names(self) -> list[str]:
        return [p.name for p in self.params]

    def param(self, name: str) -> Param:
        try:
            return self._by_name[name]
        except KeyError:
            known = ", ".join(self.names()) or "none (no controller flies in this run)"
            raise ParameterError(f"{name}: no such parameter; known: {known}") from None

    def get(self, name: str) -> float:
        p = self.param(name)
        block = self._owner[p.name]
        if p.field is None:
            return 1.0 if block.engaged else 0.0
        return float(getattr(block if p.bounds is SWITCH else block.settings, p.field))

    def values(self) -> dict[str, float]:
        return {p.name: self.get(p.name) for p in self.params}

    def set(self, name: str, value: float) -> tuple[float, float]:
        """Apply ``name = value``; returns ``(old, new)``. Refused (ParameterError) when out of range."""
        p = self.param(name)
        old = self.get(name)
        v = float(value)
        if not math.isfinite(v) or v not in p.bounds or (p.bounds is SWITCH and v not in (0.0, 1.0)):
            raise ParameterError(f"{name}={v:g} refused; allowed {p.allowed}")
        block = self._owner[p.name]
        if p.field is None:
            block.enabled = v == 1.0
        elif p.bounds is SWITCH:
            setattr(block, p.field, v == 1.0)
        else:
            block.retune(replace(block.settings, **{p.field: v}))
        return old, self.get(name)


class StageSource(Protocol):
    """What a closed-loop run is given to fly: anything that builds fresh :class:`Stages` for a run
    (control/registry.py ControllerSet: the registered controllers a run asked for)."""

    def stages(self, dt_s: float, cfg) -> Stages: ...
