"""The effect interface: a named, bounded, parametrised change to the declared model, "absent" by default.

An effect acts in exactly one of three places, all pure (no I/O):

* ``model``: dotted-key configuration overrides (``overrides(cfg, values)``), i.e. a change of the physics
  the core already knows how to compute (cable law, stiffness, c.g., inertia, hooks, aerodynamics, actuator);
* ``input``: a change of the measured inputs before they drive the replay (``transform_inputs``), e.g. an
  airspeed calibration error: the model must be driven by the true airspeed, not the indicated one;
* ``sensor``: a change of the simulated outputs into what the instruments would have recorded
  (``transform_outputs``), e.g. a delay, a bias or a scale factor.

Every parameter has a name with its unit suffix, bounds, and an ``absent`` value at which the effect changes
nothing. ``applicable(cfg, channels)`` says whether the effect can act on this configuration and run (the
unsteady-yaw effect cannot be added to a model that is already unsteady; the actuator lag is visible only
when the recorded command drives the replay).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..config import Config

@dataclass(frozen=True)
class Parameter:
    name: str            # with its unit suffix, e.g. "rear_hook_raise_offset_ft"
    lower: float
    upper: float
    absent: float        # the value at which the effect changes nothing
    typical: float       # a typical magnitude: finite-difference step scale and grid spacing
    description: str = ""

    def __post_init__(self):
        if not (self.lower < self.upper and self.lower <= self.absent <= self.upper):
            raise ValueError(f"parameter '{self.name}': bounds [{self.lower}, {self.upper}] must be increasing "
                             f"and hold the absent value {self.absent}")
        if not self.typical > 0:
            raise ValueError(f"parameter '{self.name}': typical magnitude {self.typical} must be > 0")


@dataclass(frozen=True)
class Effect:
    """Base class. Subclasses set ``name``, ``place``, ``parameters``, ``description`` and override the hook of
    their place. ``switch`` effects change a model choice (e.g. linear -> table cables); their parameters shape
    the new choice and their ``absent`` values describe the effect once switched on."""

    name: str = ""
    place: str = "model"
    parameters: tuple[Parameter, ...] = ()
    description: str = ""
    switch: bool = False
    channels: tuple[str, ...] = field(default=())   # sensor effects: the measured quantity they act on

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def absent_values(self) -> np.ndarray:
        return np.array([p.absent for p in self.parameters], dtype=float)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([p.lower for p in self.parameters], dtype=float),
                np.array([p.upper for p in self.parameters], dtype=float))

    def check(self, values: Sequence[float]) -> np.ndarray:
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape[0] != self.n_params:
            raise ValueError(f"effect '{self.name}' takes {self.n_params} parameter(s) "
                             f"({', '.join(self.parameter_names)}), got {v.shape[0]}")
        for p, x in zip(self.parameters, v):
            if not (np.isfinite(x) and p.lower <= x <= p.upper):
                raise ValueError(f"effect '{self.name}': parameter '{p.name}' = {x!r} is out of bounds; "
                                 f"allowed: [{p.lower:g}, {p.upper:g}]")
        return v

    def applicable(self, cfg: Config, channels: Mapping[str, Any]) -> bool:
        return True

    # --- the three places; the defaults change nothing ---------------------------------------------------
    def overrides(self, cfg: Config, values: np.ndarray) -> dict[str, Any]:
        """Dotted-key configuration overrides for ``values`` (model effects)."""
        return {}

    def transform_inputs(self, t_s: np.ndarray, inputs: dict[str, np.ndarray], values: np.ndarray
                         ) -> dict[str, np.ndarray]:
        """Measured inputs (``airspeed``, ``y_cmd``, ``y_hook_fwd``; internal units) -> the true inputs."""
        return inputs

    def transform_outputs(self, t_s: np.ndarray, outputs: dict[str, np.ndarray], values: np.ndarray
                          ) -> dict[str, np.ndarray]:
        """Simulated channels (by quantity, internal units) -> what the instruments record."""
        return outputs

    def describe(self, values: Sequence[float]) -> dict[str, float]:
        return {p.name: float(v) for p, v in zip(self.parameters, values)}


@dataclass(frozen=True)
class Applied:
    """An effect with parameter values."""

    effect: Effect
    values: tuple[float, ...]

    @property
    def name(self) -> str:
        return self.effect.name


def apply_model_effects(cfg: Config, applied: Sequence[Applied]) -> Config:
    """The declared configuration with every model effect's overrides applied in order (later ones win)."""
    merged: dict[str, Any] = {}
    current = cfg
    for a in applied:
        if a.effect.place != "model":
            continue
        ov = a.effect.overrides(current, np.asarray(a.values, dtype=float))
        if ov:
            merged.update(ov)
            current = cfg.replace(merged)
    return current


def apply_inputs(t_s, inputs, applied: Sequence[Applied]):
    for a in applied:
        if a.effect.place == "input":
            inputs = a.effect.transform_inputs(t_s, dict(inputs), np.asarray(a.values, dtype=float))
    return inputs


def apply_sensors(t_s, outputs, applied: Sequence[Applied]):
    for a in applied:
        if a.effect.place == "sensor":
            outputs = a.effect.transform_outputs(t_s, dict(outputs), np.asarray(a.values, dtype=float))
    return outputs
