"""Static equilibrium of the load in its sling at a given airspeed (rest, aerodynamics included).

Solved for the c.g. position and the attitude with all rates and velocities zero; the unsteady yaw
filter sits at its steady state (x1 = beta, x2 = 0, so it adds no moment), Bouc-Wen states at zero (on the
averaged curve). A damped Newton iteration runs inside numba; speeds far from the guess are reached by
continuation in airspeed, and scipy's Levenberg-Marquardt is the fallback.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import TrimError
from ..units import rad_to_deg
from .model import I_CN, I_HOOK, IX, N_STATES, LoadForces, LoadModel, system_derivs

POSE = np.array([IX["x_ft"], IX["y_ft"], IX["z_ft"], IX["psi_rad"], IX["theta_rad"], IX["phi_rad"]])
ACCEL = np.array([IX["u_fps"], IX["v_fps"], IX["w_fps"], IX["p_radps"], IX["q_radps"], IX["r_radps"]])
POSE_STEP = np.array([1e-6, 1e-6, 1e-6, 1e-7, 1e-7, 1e-7])


class EquilibriumError(TrimError, RuntimeError):
    """No static equilibrium was found; the message gives the airspeed and the residual (an expected
    failure: a trim of the load that does not converge)."""


@njit(cache=True)
def _residual(x, acc_scale, u, kp_static, out):
    xdot = np.empty(x.shape[0])
    system_derivs(x, 0.0, u, kp_static, xdot, LoadForces(np.empty(4), np.empty((2, 3))))
    for i in range(6):
        out[i] = xdot[ACCEL[i]] / acc_scale[i]


@njit(cache=True)
def _newton(x0, acc_scale, u, kp_static, max_iter, tol):
    """Damped Newton on the 6 pose unknowns; returns (x, scaled residual norm)."""
    x = x0.copy()
    f = np.empty(6)
    fp = np.empty(6)
    jac = np.empty((6, 6))
    _residual(x, acc_scale, u, kp_static, f)
    norm = math.sqrt(np.sum(f * f))
    for _ in range(max_iter):
        if norm < tol:
            break
        for j in range(6):
            xp = x.copy()
            xp[POSE[j]] += POSE_STEP[j]
            _residual(xp, acc_scale, u, kp_static, fp)
            for i in range(6):
                jac[i, j] = (fp[i] - f[i]) / POSE_STEP[j]
        dx = np.linalg.solve(jac, -f)
        step = 1.0
        improved = False
        for _ls in range(30):
            xt = x.copy()
            for j in range(6):
                xt[POSE[j]] += step * dx[j]
            _residual(xt, acc_scale, u, kp_static, fp)
            nt = math.sqrt(np.sum(fp * fp))
            if nt < norm:
                x = xt
                f[:] = fp
                norm = nt
                improved = True
                break
            step *= 0.5
        if not improved:
            break
    return x, norm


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


def _static_params(model: LoadModel):
    kp = model.params
    return kp._replace(aero=kp.aero._replace(unsteady=0.0))


def _solve_one(model: LoadModel, x: np.ndarray, airspeed_fps: float, y_hook_ft: float, tol: float) -> np.ndarray:
    kp_static = _static_params(model)
    weight, mass = model.weight_lb, model.params.mass_slug
    acc_scale = np.array([1, 1, 1, 0.1, 0.1, 0.1]) * weight / mass / 100.0
    args = (acc_scale, model.inputs((y_hook_ft, airspeed_fps)), kp_static)
    try:
        x, norm = _newton(x, *args, 60, tol)
    except np.linalg.LinAlgError:       # a singular Jacobian (e.g. every cable slack at the guess)
        norm = math.inf
    if not norm < tol:  # fall back on Levenberg-Marquardt
        from scipy.optimize import least_squares  # imported on use: the Newton iteration mostly suffices
        def resid(pose):
            xs = x.copy()
            xs[POSE] = pose
            out = np.empty(6)
            _residual(xs, *args, out)
            return out
        sol = least_squares(resid, x[POSE], x_scale=np.array([1, 1, 1, 0.05, 0.05, 0.05]), method="lm",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        x = x.copy()
        x[POSE] = sol.x
    return x


def static_equilibrium(model: LoadModel, airspeed_fps: float, y_hook_ft: float = 0.0,
                       guess: np.ndarray | None = None, step_fps: float = 20.0, tol: float = 1e-10) -> np.ndarray:
    """The rest state (N_STATES,) at ``airspeed_fps`` with the forward hook held at ``y_hook_ft``.

    Raises :class:`EquilibriumError` naming the airspeed and residual if none is found.
    """
    if guess is None:
        x = hanging_guess(model)
        speeds = list(np.arange(0.0, airspeed_fps, step_fps)) + [airspeed_fps]
    else:
        x = np.array(guess, dtype=float)
        speeds = [airspeed_fps]
    x[I_HOOK] = y_hook_ft
    x[I_CN + 1] = 0.0
    for v in speeds:
        x[I_HOOK] = y_hook_ft
        x = _solve_one(model, x, float(v), y_hook_ft, tol)
    x[I_CN] = rad_to_deg(model.outputs(x, (y_hook_ft, airspeed_fps))["beta_rad"])
    x[I_CN + 1] = 0.0
    res = np.abs(model.derivatives(0.0, x, (y_hook_ft, airspeed_fps))[ACCEL])
    weight, mass = model.weight_lb, model.params.mass_slug
    if not np.all(np.isfinite(res)) or res[:3].max() > 1e-6 * weight / mass or res[3:].max() > 1e-6:
        raise EquilibriumError(f"no static equilibrium at airspeed {airspeed_fps:.3f} ft/s: residual "
                               f"accelerations {res[:3]} ft/s^2, {res[3:]} rad/s^2")
    return x


def equilibrium_under_hooks(cfg, r_hook_e_ft: np.ndarray, v_hook_e_fps: np.ndarray,
                            wind_e_fps: np.ndarray, y_hook_ft: float = 0.0) -> np.ndarray:
    """The load at rest relative to hooks at ``r_hook_e_ft`` (2, 3) moving at their mean velocity
    ``v_hook_e_fps`` (2, 3) through air moving at ``wind_e_fps`` (E, ft, ft/s): steady flight. Solved as
    the tunnel equilibrium in a frame aligned with the air-relative path, then rotated and translated into
    E; the load's inertial velocity is the hooks' mean velocity. Below 1e-3 ft/s (hover) the box faces
    north. Raises :class:`EquilibriumError` when none is found."""
    from ..frames import dcm_l_to_e
    from .model import HookKinematics
    r_hook_e_ft = np.asarray(r_hook_e_ft, float)
    v_mean = np.asarray(v_hook_e_fps, float).mean(axis=0)
    v_air_e = v_mean - np.asarray(wind_e_fps, float)
    V = float(np.linalg.norm(v_air_e))
    psi = math.atan2(v_air_e[1], v_air_e[0]) if V > 1e-3 else 0.0
    c, s = math.cos(psi), math.sin(psi)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    centre = r_hook_e_ft[0]
    # C order (an F-order array is another numba specialisation of the core kernels)
    rel_h = np.ascontiguousarray((Rz.T @ (r_hook_e_ft - centre).T).T)
    xh = static_equilibrium(LoadModel(cfg, HookKinematics.fixed(rel_h)), V, y_hook_ft)
    x = xh.copy()
    x[IX["psi_rad"]] += psi
    x[IX["x_ft"]:IX["z_ft"] + 1] = centre + Rz @ xh[IX["x_ft"]:IX["z_ft"] + 1]
    R = dcm_l_to_e(x[IX["psi_rad"]], x[IX["theta_rad"]], x[IX["phi_rad"]])
    x[IX["u_fps"]:IX["w_fps"] + 1] = R.T @ v_mean
    x[IX["p_radps"]:IX["r_radps"] + 1] = 0.0
    return x
