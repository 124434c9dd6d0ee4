"""Sensor effects: a time delay of the whole acquisition, a bias or a scale factor of one channel, and per
instrument group a shared delay, bias or scale.

An output's error transforms the simulated channel into the recorded one; an input's (a quantity that drives
the replay: the hook position, the airspeed, on a flight the aircraft's motion) recovers the true input from
the recorded one before it drives the replay. Internal units, by quantity; pure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..runfile import QUANTITIES
from ..units import deg_to_rad
from .base import Effect, Parameter
from .instruments import INPUT_QUANTITIES, is_flight

# Typical magnitudes per quantity kind (internal units) for grid spacing and finite differences.
_TYPICAL = {"angle": 0.002, "angular_rate": 0.002, "force_ratio": 0.005, "force": 5.0, "length": 0.02,
            "velocity": 0.02}
_UNIT = {"angle": "rad", "angular_rate": "radps", "force_ratio": "g", "force": "lb", "length": "ft",
         "velocity": "fps"}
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
    return QUANTITIES[quantity][0]


def _is_input(quantity: str) -> bool:
    return quantity in INPUT_QUANTITIES


# what the aircraft's recorded attitude angles are, for the descriptions
_AIRCRAFT_AXIS = {"ac_phi": "roll", "ac_theta": "pitch", "ac_psi": "heading"}


@dataclass(frozen=True)
class _OneChannel(Effect):
    """A sensor effect on the recorded ``quantity`` alone: ``_record(true, value)`` on an output;
    ``_true(recorded, value)`` on an input (place ``input``: the replay is driven by the true input)."""

    quantity: str = "phi"
    place: str = "sensor"

    def applicable(self, cfg, channels):
        return self.quantity in channels

    def transform_outputs(self, t_s, outputs, values):
        (v,) = self.check(values)
        out = dict(outputs)
        if self.place == "sensor" and self.quantity in out:
            out[self.quantity] = self._record(out[self.quantity], v)
        return out

    def transform_inputs(self, t_s, inputs, values):
        (v,) = self.check(values)
        out = dict(inputs)
        if self.place == "input" and self.quantity in out:
            out[self.quantity] = self._true(np.asarray(out[self.quantity], dtype=float), v)
        return out


@dataclass(frozen=True)
class SensorBias(_OneChannel):
    """``recorded = true + bias``. On an input (e.g. the aircraft's attitude ``ac_theta`` on a flight, which
    places the hooks) the replay is driven by ``recorded - bias``. ``bound``: the bias's bound (internal
    units; default by the quantity's kind)."""

    bound: float | None = None

    def __post_init__(self):
        kind = _kind(self.quantity)
        b = _BIAS_BOUND[kind] if self.bound is None else float(self.bound)
        is_input = _is_input(self.quantity)
        object.__setattr__(self, "name", f"sensor_bias[{self.quantity}]")
        if self.quantity in _AIRCRAFT_AXIS:
            desc = (f"the aircraft's GPS/INS {_AIRCRAFT_AXIS[self.quantity]} attitude ({self.quantity}) is off by "
                    f"a constant: the hooks are replayed from the corrected attitude")
        else:
            desc = f"constant offset of the recorded {self.quantity}"
        object.__setattr__(self, "description", desc)
        object.__setattr__(self, "place", "input" if is_input else "sensor")
        object.__setattr__(self, "channels", () if is_input else (self.quantity,))
        object.__setattr__(self, "parameters", (Parameter(f"bias_{_UNIT[kind]}", -b, b, 0.0, _TYPICAL[kind],
                                                          "recorded = true + bias"),))

    @staticmethod
    def _record(true, b):
        return true + b

    @staticmethod
    def _true(recorded, b):
        return recorded - b


@dataclass(frozen=True)
class SensorScale(_OneChannel):
    def __post_init__(self):
        object.__setattr__(self, "name", f"sensor_scale[{self.quantity}]")
        object.__setattr__(self, "description", f"scale-factor error of the recorded {self.quantity}")
        object.__setattr__(self, "channels", (self.quantity,))
        object.__setattr__(self, "parameters", (Parameter("scale_error", -0.5, 0.5, 0.0, 0.01,
                                                          "recorded = (1 + error) * true"),))

    @staticmethod
    def _record(true, e):
        return true * (1.0 + e)


# ---- per instrument group (conex_jsb.effects.instruments) -------------------------------------------------

_HEADINGS = ("psi", "ac_psi")   # angles that may wrap at +-pi: unwrapped before a delay shifts them


@dataclass(frozen=True)
class GroupSensor(Effect):
    """A delay, a bias or a scale-factor error shared by the channels of one instrument group.

    Output groups (the load's IMU, load cells, gimbals) act on the simulated channels: recorded(t) =
    (1 + scale) true(t - delay) + bias. Input groups (hook position, air data, the aircraft's GPS/INS) record an
    input: the replay is driven by the true input recovered from the recorded one,
    true(t) = (recorded(t + delay) - bias) / (1 + scale) (a heading unwrapped before it is shifted).
    ``kind``: ``delay``, ``bias`` (one unit: the group's quantities share one kind) or ``scale``."""

    group: str = "load_imu"
    quantities: tuple[str, ...] = ("phi",)
    kind: str = "delay"
    input_group: bool = False

    def __post_init__(self):
        qs = tuple(self.quantities)
        object.__setattr__(self, "name", f"sensor_{self.kind}[{self.group}]")
        object.__setattr__(self, "place", "input" if self.input_group else "sensor")
        object.__setattr__(self, "channels", () if self.input_group else qs)
        what = ", ".join(qs)
        if self.kind == "delay":
            par = Parameter("delay_s", 0.0, 1.0, 0.0, 0.01, "recorded(t) = true(t - delay)")
            desc = f"the {self.group} instrument ({what}) lags the physics by a fixed delay"
        elif self.kind == "scale":
            par = Parameter("scale_error", -0.5, 0.5, 0.0, 0.01, "recorded = (1 + error) * true")
            desc = f"scale-factor error shared by the {self.group} instrument ({what})"
        elif self.kind == "bias":
            kinds = {_kind(q) for q in qs}
            if len(kinds) != 1:
                raise ValueError(f"group '{self.group}': a shared bias needs one kind of quantity, got {sorted(kinds)}")
            (k,) = kinds
            par = Parameter(f"bias_{_UNIT[k]}", -_BIAS_BOUND[k], _BIAS_BOUND[k], 0.0, _TYPICAL[k],
                            "recorded = true + bias")
            desc = f"constant offset shared by the {self.group} instrument ({what})"
        else:
            raise ValueError(f"group effect kind {self.kind!r}; allowed: delay, bias, scale")
        object.__setattr__(self, "parameters", (par,))
        object.__setattr__(self, "description", desc)

    def applicable(self, cfg, channels):
        present = [q for q in self.quantities if q in channels]
        if not present:
            return False
        if "y_hook_fwd" in present and "y_cmd" in channels:
            return False      # the recorded command drives the replay: the hook position sensor is not used
        if "airspeed" in present and is_flight(channels):
            return False      # a flight: the hooks' speed through the air drives, the recorded airspeed does not
        return True

    def _apply(self, t_s, series, v, inverse):
        t = np.asarray(t_s, dtype=float)
        out = dict(series)
        for q in self.quantities:
            if q not in out:
                continue
            x = np.asarray(out[q], dtype=float)
            if self.kind == "delay":
                if x.size == t.size:
                    x = np.unwrap(x) if inverse and q in _HEADINGS else x
                    out[q] = np.interp(t + v if inverse else t - v, t, x)
                    if inverse and q.startswith("ac_") and v > 0:   # after its last sample the aircraft moves on
                        late = t + v > t[-1]                        # (held, the hooks would stop at flight speed)
                        out[q][late] = x[-1] + (x[-1] - x[-2]) / (t[-1] - t[-2]) * (t[late] + v - t[-1])
            elif self.kind == "scale":
                out[q] = x / (1.0 + v) if inverse else x * (1.0 + v)
            else:
                out[q] = x - v if inverse else x + v
        return out

    def transform_outputs(self, t_s, outputs, values):
        (v,) = self.check(values)
        return outputs if self.input_group else self._apply(t_s, outputs, v, inverse=False)

    def transform_inputs(self, t_s, inputs, values):
        (v,) = self.check(values)
        return self._apply(t_s, inputs, v, inverse=True) if self.input_group else inputs


def aircraft_attitude_bias_bound_rad(cfg) -> float | None:
    """The aircraft attitude bias's bound, ``validation.aircraft_attitude_bias_max_deg`` (rad); None without
    ``cfg`` (the angle's generic bound)."""
    return None if cfg is None else float(deg_to_rad(float(cfg.value("validation.aircraft_attitude_bias_max_deg"))))


def group_effects(groups, channels, cfg=None) -> list[Effect]:
    """The per-group sensor effects for the measured ``channels``: a delay for every group; a shared scale and
    (one kind of quantity) a shared bias for output groups of two or more measured quantities (one quantity:
    that is ``sensor_scale[q]`` / ``sensor_bias[q]``) and for the hook position; for the air data a delay and a
    bias (its scale is ``airspeed_calibration``); for the aircraft's GPS/INS (a flight's aircraft columns) a
    delay and a bias per attitude angle, ``sensor_bias[ac_phi]`` etc. (angles of different axes share no bias;
    a position or velocity bias only moves the whole flight; bounded by the declared configuration ``cfg``'s
    :func:`aircraft_attitude_bias_bound_rad`)."""
    out: list[Effect] = []
    for name, qs in groups.items():
        present = tuple(q for q in qs if q in channels)
        if not present:
            continue
        is_input = present[0] in INPUT_QUANTITIES
        out.append(GroupSensor(group=name, quantities=present, kind="delay", input_group=is_input))
        one_kind = len({_kind(q) for q in present}) == 1
        if any(q.startswith("ac_") for q in present):   # the aircraft's motion (instruments: never mixed)
            bound = aircraft_attitude_bias_bound_rad(cfg)
            out += [SensorBias(quantity=q, bound=bound) for q in _AIRCRAFT_AXIS if q in present]
        elif is_input:
            if one_kind:
                out.append(GroupSensor(group=name, quantities=present, kind="bias", input_group=True))
            if "airspeed" not in present:
                out.append(GroupSensor(group=name, quantities=present, kind="scale", input_group=True))
        elif len(present) >= 2:
            out.append(GroupSensor(group=name, quantities=present, kind="scale"))
            if one_kind:
                out.append(GroupSensor(group=name, quantities=present, kind="bias"))
    return out
