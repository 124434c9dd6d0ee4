"""Linear filters the controller blocks run at the loop step: eq. (6)'s lagged feedback as a transfer function,
and a SISO transfer function discretized by Tustin and realised in state space. python-control is imported on
use: a run without a controller never loads it (tests/test_cli_imports.py)."""

from __future__ import annotations

import math

import numpy as np


def lagged_feedback_tf(k_ft_per_rad: float, zeta: float, omega_rad_s: float, washout_rad_s: float
                       ):
    """Eq. (6): ``K w^2 s / ((s + w_wo)(s^2 + 2 zeta w s + w^2))``, ft per rad of the measured angle; the
    wash-out ``w_wo`` (rad/s) comes from the controller's settings (``controllers.*.washout_rad_s``)."""
    import control                      # on use: python-control, heavy
    w = omega_rad_s
    den = np.polymul([1.0, washout_rad_s], [1.0, 2.0 * zeta * w, w * w])
    return control.tf([k_ft_per_rad * w * w, 0.0], den)


class DiscreteLTI:
    """A SISO transfer function discretized by Tustin at ``dt_s`` and realised as ``x+ = A x + B u``,
    ``y = C x + D u`` (python-control's ``sample_system`` then ``tf2ss``)."""

    def __init__(self, tf_c, dt_s: float):
        import control                      # on use: python-control, heavy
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
