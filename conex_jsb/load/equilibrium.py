"""Static equilibrium of the load in its sling at a given airspeed (rest, aerodynamics included).

Solved for the c.g. position and the attitude with all rates and velocities zero; the unsteady yaw
filter sits at its steady state (x1 = beta, x2 = 0), Bouc-Wen states at zero (on the averaged curve).
Speeds far from hover are reached by continuation in airspeed from the hanging guess.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from .model import I_CN, I_HOOK, IX, N_STATES, LoadModel

_POSE = [IX["x_ft"], IX["y_ft"], IX["z_ft"], IX["psi_rad"], IX["theta_rad"], IX["phi_rad"]]
_ACCEL = [IX["u_fps"], IX["v_fps"], IX["w_fps"], IX["p_radps"], IX["q_radps"], IX["r_radps"]]


class EquilibriumError(RuntimeError):
    """No static equilibrium was found; the message gives the airspeed and the residual."""


def hanging_guess(model: LoadModel) -> np.ndarray:
    """A state near the hover equilibrium: the box level, centred between the hooks, cables just taut."""
    hooks = model.hooks.r0_e_ft
    lift = model.params.r_lift_l_ft
    x = np.zeros(N_STATES)
    x[IX["x_ft"]] = 0.5 * (hooks[0, 0] + hooks[1, 0]) - 0.5 * (lift[2, 0] + lift[0, 0])
    drops = []
    for c in range(4):
        hook = hooks[model.params.cable_hook[c]]
        horiz = math.hypot(x[IX["x_ft"]] + lift[c, 0] - hook[0], lift[c, 1] - hook[1])
        drops.append(hook[2] + math.sqrt(max(model.length_ft[c] ** 2 - horiz ** 2, 1.0)) - lift[c, 2])
    x[IX["z_ft"]] = max(drops) * 1.01
    return x


def _residual_state(model: LoadModel, pose: np.ndarray, base: np.ndarray, u) -> np.ndarray:
    x = base.copy()
    x[_POSE] = pose
    out = model.outputs(x, u)
    x[I_CN] = math.degrees(out["beta_rad"])
    x[I_CN + 1] = 0.0
    return x


def static_equilibrium(model: LoadModel, airspeed_fps: float, y_hook_ft: float = 0.0,
                       guess: np.ndarray | None = None, step_fps: float = 20.0, tol: float = 1e-9) -> np.ndarray:
    """The rest state (N_STATES,) at ``airspeed_fps`` with the forward hook held at ``y_hook_ft``.

    Raises :class:`EquilibriumError` naming the airspeed and residual if none is found.
    """
    if guess is None:
        x = hanging_guess(model)
        x[I_HOOK] = y_hook_ft
        speeds = list(np.arange(0.0, airspeed_fps, step_fps)) + [airspeed_fps]
    else:
        x = np.array(guess, dtype=float)
        speeds = [airspeed_fps]
    weight = model.weight_lb
    mass = model.params.mass_slug
    scale_acc = np.array([1, 1, 1, 0.1, 0.1, 0.1]) * weight / mass / 100.0
    for v in speeds:
        x[I_HOOK] = y_hook_ft
        u = (y_hook_ft, float(v))

        def resid(pose, x=x, u=u):
            xs = _residual_state(model, pose, x, u)
            return model.derivatives(0.0, xs, u)[_ACCEL] / scale_acc

        sol = least_squares(resid, x[_POSE], x_scale=np.array([1, 1, 1, 0.05, 0.05, 0.05]), xtol=1e-14,
                            ftol=1e-14, gtol=1e-14, method="lm")
        x = _residual_state(model, sol.x, x, u)
    res = np.abs(model.derivatives(0.0, x, (y_hook_ft, airspeed_fps))[_ACCEL])
    if not np.all(np.isfinite(res)) or res[:3].max() > 1e-6 * weight / mass or res[3:].max() > 1e-6:
        raise EquilibriumError(f"no static equilibrium at airspeed {airspeed_fps:.3f} ft/s: residual "
                               f"accelerations {res[:3]} ft/s^2, {res[3:]} rad/s^2")
    return x
