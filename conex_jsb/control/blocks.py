"""Controller blocks that run inside the simulation loop at the simulation step. Pure: no I/O.

Every block has ``step(dt_s, measurements) -> command``: ``measurements`` maps output names
(``OUTPUT_NAMES``, internal units) plus ``t_s`` to floats; the command is held over the next step.
``signals()`` gives the internal signals of the last step, unit-suffixed, for the run's CSV.

- :class:`LaggedFeedbackACH` -- the paper's eq. (6) on a measured angle (roll ``phi_rad`` or the forward
  hook's lateral force angle ``phi_fwd_rad``) in negative feedback, Tustin-discretized at the loop step,
  then the hook's travel and rate limits.
- :class:`CableLengthController` -- the paper's Fig. 22: a first-order low-pass on the hook force
  difference, PI gains (integrator with anti-windup), the rear cables' unstretched length within a range
  and a winch rate.
"""

from __future__ import annotations

import math
from typing import Mapping

import control
import numpy as np

from .settings import AchSettings, CableLengthSettings
from . import ach, cable_length
from .stage import SwitchedBlock, clip


# ------------------------------------------------------------------------------------------------------
# Continuous transfer functions (python-control)
# ------------------------------------------------------------------------------------------------------
def lagged_feedback_tf(k_ft_per_rad: float, zeta: float, omega_rad_s: float, washout_rad_s: float
                       ) -> control.TransferFunction:
    """Eq. (6): ``K w^2 s / ((s + w_wo)(s^2 + 2 zeta w s + w^2))``, ft per rad of the measured angle; the
    wash-out ``w_wo`` (rad/s) comes from the controller's settings (``controllers.*.washout_rad_s``)."""
    w = omega_rad_s
    den = np.polymul([1.0, washout_rad_s], [1.0, 2.0 * zeta * w, w * w])
    return control.tf([k_ft_per_rad * w * w, 0.0], den)


def ach_tf(s: AchSettings) -> control.TransferFunction:
    return lagged_feedback_tf(s.k_ft_per_rad, s.zeta, s.omega_rad_s, s.washout_rad_s)


def cable_length_tf(s: CableLengthSettings) -> control.TransferFunction:
    """Length shortening per unit force difference: ``(KP + KI/s) / (tau s + 1)`` (ft per force unit)."""
    return control.tf([s.kp, s.ki], [1.0, 0.0]) * control.tf([1.0], [s.lowpass_tau_s, 1.0])


class DiscreteLTI:
    """A SISO transfer function discretized by Tustin at ``dt_s`` and realised as ``x+ = A x + B u``,
    ``y = C x + D u`` (python-control's ``sample_system`` then ``tf2ss``)."""

    def __init__(self, tf_c: control.TransferFunction, dt_s: float):
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"loop step dt_s = {dt_s!r} must be a finite number > 0")
        self.dt_s = float(dt_s)
        self.tf_c = tf_c
        self.tf_d = control.sample_system(tf_c, dt_s, method="tustin")
        ss = control.tf2ss(self.tf_d)
        self.a, self.b = np.asarray(ss.A, float), np.asarray(ss.B, float)[:, 0]
        self.c, self.d = np.asarray(ss.C, float)[0], float(np.asarray(ss.D)[0, 0])
        self.x = np.zeros(self.a.shape[0])

    def reset_steady(self, u: float) -> None:
        """The state at rest under the constant input ``u``: ``x = (I - A)^-1 B u`` (a washout then outputs 0)."""
        n = self.a.shape[0]
        self.x = np.linalg.solve(np.eye(n) - self.a, self.b * u)

    def output(self, u: float) -> float:
        return float(self.c @ self.x + self.d * u)

    def next_state(self, u: float) -> np.ndarray:
        return self.a @ self.x + self.b * u


# ------------------------------------------------------------------------------------------------------
class LaggedFeedbackACH(SwitchedBlock):
    """The active cargo hook: ``Y_cmd = -C(s) m``, ``C`` eq. (6), ``m`` = ``settings.measurement``.

    Negative feedback, as the paper's root locus and margins (``1 + C P = 0``) imply; with docs/model.md's signs
    (Y positive right, phi positive right side down) the paper's ``K = +23.3 ft/rad`` is stabilising.
    Switch-on is bumpless: the filter starts at rest under the current measurement (the washout then
    outputs zero). Off, the command returns to zero at the rate limit. The travel limit clips the filter's
    output; eq. (6) has no integrator (its wash-out zero cancels the slow pole's low-frequency gain), so
    its state is a bounded function of the measurement alone and needs no anti-windup: the command
    leaves the limit as soon as the filtered measurement does (tests/control check it).
    """

    command_name = "y_cmd_ft"
    spec = ach.SPEC

    def __init__(self, settings: AchSettings, dt_s: float):
        self.settings = settings
        self.filter = DiscreteLTI(ach_tf(settings), dt_s)
        self.y_cmd_ft = 0.0
        self._last = {"u": 0.0, "raw": 0.0}

    def retune(self, settings: AchSettings) -> None:
        """New gains or limits from the next step on. The filter is re-discretized; its state is kept when
        the new realisation has the same dynamics (``A``, ``B``: a change of ``K`` only scales ``C``, ``D``),
        else it restarts at rest under the last measurement (the command then moves at the rate limit)."""
        new = DiscreteLTI(ach_tf(settings), self.filter.dt_s)
        same = new.a.shape == self.filter.a.shape and np.allclose(new.a, self.filter.a, rtol=1e-12, atol=0.0) \
            and np.allclose(new.b, self.filter.b, rtol=1e-12, atol=0.0)
        if same:
            new.x = self.filter.x.copy()
        elif self._on:
            new.reset_steady(self._last["u"])
        self.settings, self.filter = settings, new

    def reset(self) -> None:
        self.y_cmd_ft, self._on = 0.0, False
        self.filter.x[:] = 0.0

    def step(self, dt_s: float, measurements: Mapping[str, float]) -> float:
        s = self.settings
        if abs(dt_s - self.filter.dt_s) > 1e-12 * max(1.0, dt_s):
            self.filter, self._on = DiscreteLTI(self.filter.tf_c, dt_s), False  # re-discretize at the new rate
        u = float(measurements[s.measurement])
        on = self._switch(float(measurements["t_s"]))
        raw = 0.0
        if on:
            if not self._on:
                self.filter.reset_steady(u)
            raw = -self.filter.output(u)
            self.filter.x = self.filter.next_state(u)
            target = clip(raw, -s.travel_limit_ft, s.travel_limit_ft)
        else:
            target = 0.0
        self._on = on
        dy = s.rate_limit_ft_s * dt_s
        self.y_cmd_ft = self.y_cmd_ft + clip(target - self.y_cmd_ft, -dy, dy)
        self._last = {"u": u, "raw": raw}
        return self.y_cmd_ft

    def signals(self) -> dict[str, float]:
        unit = self.settings.measurement.rpartition("_")[2]
        return {f"ach_input_{unit}": self._last["u"], "ach_y_raw_ft": self._last["raw"],
                ach.COMMAND: self.y_cmd_ft}


class CableLengthController(SwitchedBlock):
    """Paper Fig. 22: ``e = tau_fwd - tau_rear`` (lb, or g), low-pass ``1/(tau s + 1)``, PI, and the rear
    cables' unstretched length ``L = L_ref - (KP e_f + KI int e_f)`` within [min, max] at the winch rate.

    The low-pass runs from the first step (a measurement filter, started at rest on the first sample); the
    PI acts from ``on_s`` with its integral at zero. Anti-windup: the integral is held while the length sits
    on a range limit and the error pushes further into it. Off, the length returns to the reference at
    the winch rate.
    """

    command_name = "length_rear_ft"
    spec = cable_length.SPEC

    def __init__(self, settings: CableLengthSettings, dt_s: float, weight_lb: float):
        self.settings = settings
        self.weight_lb = float(weight_lb)
        self.dt_s = float(dt_s)
        self.lowpass = DiscreteLTI(control.tf([1.0], [settings.lowpass_tau_s, 1.0]), dt_s)
        self.length_ft = settings.reference_length_ft
        self.integral_ft = 0.0
        self._e_prev: float | None = None
        self._started = False
        self._last = {"e": 0.0, "ef": 0.0}

    def retune(self, settings: CableLengthSettings) -> None:
        """New gains or limits from the next step on; the integral is kept (it is a length, ft). A new
        low-pass time constant restarts the filter at rest under the last force difference."""
        if settings.lowpass_tau_s != self.settings.lowpass_tau_s:
            self.lowpass = DiscreteLTI(control.tf([1.0], [settings.lowpass_tau_s, 1.0]), self.dt_s)
            if self._started:
                self.lowpass.reset_steady(self._last["e"])
        self.settings = settings

    def _force_difference(self, m: Mapping[str, float]) -> float:
        d = float(m["tau_fwd_g"]) - float(m["tau_rear_g"])
        return d * self.weight_lb if self.settings.force_unit == "lb" else d

    def step(self, dt_s: float, measurements: Mapping[str, float]) -> float:
        s = self.settings
        if abs(dt_s - self.dt_s) > 1e-12 * max(1.0, dt_s):
            self.lowpass, self.dt_s, self._started = DiscreteLTI(self.lowpass.tf_c, dt_s), float(dt_s), False
        e = self._force_difference(measurements)
        if not self._started:
            self.lowpass.reset_steady(e)
            self._started = True
        ef = self.lowpass.output(e)
        self.lowpass.x = self.lowpass.next_state(e)
        on = self._switch(float(measurements["t_s"]))
        if on:
            if not self._on:
                self.integral_ft, self._e_prev = 0.0, ef
            shorten = s.kp * ef + self.integral_ft
            target = s.reference_length_ft - shorten
            limited = clip(target, s.min_length_ft, s.max_length_ft)
            increment = s.ki * 0.5 * (ef + self._e_prev) * dt_s     # trapezoidal integral
            if not (limited != target and increment * (limited - target) > 0.0):
                self.integral_ft += increment
            self._e_prev = ef
        else:
            limited = s.reference_length_ft
        self._on = on
        dl = s.length_rate_limit_ft_s * dt_s
        self.length_ft = self.length_ft + clip(limited - self.length_ft, -dl, dl)
        self._last = {"e": e, "ef": ef}
        return self.length_ft

    def signals(self) -> dict[str, float]:
        u = self.settings.force_unit
        return {f"clc_force_diff_{u}": self._last["e"], f"clc_force_diff_filt_{u}": self._last["ef"],
                "clc_integral_ft": self.integral_ft, cable_length.COMMAND: self.length_ft}
