"""Trim of the JSBSim host in steady straight flight (JSBSim's own trim cannot trim a helicopter in
flight, JSBSim issue 1139).

Unknowns: the four rotor trim controls (collective, differential collective, lateral cyclic,
differential lateral cyclic; the longitudinal cyclic follows its airspeed schedule) and the pitch and
roll attitude. Equations: the six body accelerations JSBSim computes (``run_ic``, which evaluates all
models without advancing time) are zero. Sideslip is zero, the flight path through the air is set by the
commanded true airspeed, flight-path angle and heading; the velocity over the ground adds the steady wind
of JSBSim's initial conditions (``ic/vw-*``, conex_jsb.host.air; none by default). An optional constant hook force, given in the
inertial frame E (e.g. a load hanging in trim), is applied through the hooks' external forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from conex_jsb.errors import TrimError
from conex_jsb.frames import dcm_l_to_e
from conex_jsb.host.aircraft import HOOK_FORCE_NAMES
from conex_jsb.host.properties import TRIM_CONTROLS, Fdm, HookForce
from conex_jsb.schema import HOST_AIRSPEED, Field, Range, check
from conex_jsb.units import deg_to_rad, kt_to_fps

G_FPS2 = 32.174  # only to express residuals in g (JSBSim's own gravity model acts in the dynamics)

# what the trim accepts: the bare host's airspeed envelope, a flight path within 20 deg, a heading within a turn
TRIM_INPUTS = {"airspeed_kt": HOST_AIRSPEED,
               "gamma_deg": Field("number", range=Range(-20.0, 20.0), note="deg"),
               "heading_deg": Field("number", range=Range(-360.0, 360.0), note="deg")}


@dataclass
class TrimResult:
    airspeed_kt: float
    gamma_deg: float
    heading_deg: float
    controls_deg: dict[str, float]
    theta_deg: float
    phi_deg: float
    residual_g: np.ndarray         # (udot, vdot, wdot) / g
    residual_radps2: np.ndarray    # (pdot, qdot, rdot)
    success: bool
    n_eval: int
    hook_force_e_lb: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    long_cyclic_deg: float = 0.0

    @property
    def max_residual_g(self) -> float:
        return float(np.max(np.abs(self.residual_g)))

    @property
    def max_residual_radps2(self) -> float:
        return float(np.max(np.abs(self.residual_radps2)))


def set_flight_condition(fdm: Fdm, airspeed_kt: float, gamma_deg: float, heading_deg: float,
                         theta_rad: float, phi_rad: float, altitude_ft: float) -> None:
    """Initial conditions for a straight flight path through the air at zero sideslip with the given attitude
    (the ground velocity: the air-relative one plus the initial conditions' steady wind)."""
    V = kt_to_fps(airspeed_kt)
    g, psi = deg_to_rad(gamma_deg), deg_to_rad(heading_deg)
    v_ned = V * np.array([math.cos(g) * math.cos(psi), math.cos(g) * math.sin(psi), -math.sin(g)]) \
        + fdm.vector("ic_wind_north_fps", "ic_wind_east_fps", "ic_wind_down_fps")
    R_nb = dcm_l_to_e(psi, theta_rad, phi_rad)
    u, v, w = R_nb.T @ v_ned
    for name, val in (("ic_h_sl_ft", altitude_ft), ("ic_u_b_fps", u), ("ic_v_b_fps", v), ("ic_w_b_fps", w),
                      ("ic_p_b_radps", 0.0), ("ic_q_b_radps", 0.0), ("ic_r_b_radps", 0.0),
                      ("ic_phi_rad", phi_rad), ("ic_theta_rad", theta_rad), ("ic_psi_rad", psi)):
        fdm.set(name, val)


def trim(fdm: Fdm, airspeed_kt: float, gamma_deg: float = 0.0, heading_deg: float = 0.0,
         altitude_ft: float = 1000.0, hook_force_e_lb: np.ndarray | None = None,
         hooks: tuple[str, str] = HOOK_FORCE_NAMES) -> TrimResult:
    """Trim ``fdm`` (the CH-47 host) and leave it initialised at the trimmed state."""
    for name, value in (("airspeed_kt", airspeed_kt), ("gamma_deg", gamma_deg), ("heading_deg", heading_deg)):
        check(name, value, TRIM_INPUTS[name])
    F_e = np.zeros((2, 3)) if hook_force_e_lb is None else np.asarray(hook_force_e_lb, dtype=float)
    if F_e.shape != (2, 3) or not np.all(np.isfinite(F_e)):
        raise ValueError(f"hook_force_e_lb = {F_e!r} must be a finite 2x3 array (lb, forward then rear hook, E)")
    hook_objs = [HookForce(fdm, n) for n in hooks]
    psi = deg_to_rad(heading_deg)
    n_eval = 0

    def apply(x: np.ndarray) -> np.ndarray:
        nonlocal n_eval
        n_eval += 1
        for name, val in zip(TRIM_CONTROLS, x[:4]):
            fdm.set(name, val)
        theta, phi = deg_to_rad(x[4]), deg_to_rad(x[5])
        set_flight_condition(fdm, airspeed_kt, gamma_deg, heading_deg, theta, phi, altitude_ft)
        R_eb = dcm_l_to_e(psi, theta, phi)  # E is the local NED frame here
        for h, F in zip(hook_objs, F_e):
            h.set_force_b_lb(R_eb.T @ F)
        fdm.run_ic()
        # run_ic evaluates the systems before the auxiliary values (airspeed) of the new state: evaluate twice
        fdm.run_ic()
        a = fdm.accelerations()
        return np.concatenate([a[:3] / G_FPS2, a[3:]])

    x0 = np.array([10.0, 0.0, 0.0, 0.0, 4.0, 0.0])
    lo = np.array([0.0, -6.0, -8.0, -8.0, -25.0, -25.0])
    hi = np.array([25.0, 6.0, 8.0, 8.0, 25.0, 25.0])
    sol = least_squares(apply, x0, bounds=(lo, hi), xtol=1e-12, ftol=1e-14, gtol=1e-14, x_scale=1.0,
                        diff_step=1e-6, max_nfev=200)
    res = apply(sol.x)
    ok = bool(np.max(np.abs(res[:3])) < 1e-3 and np.max(np.abs(res[3:])) < 1e-3)    # g, rad/s^2
    if not ok:
        names = (*TRIM_CONTROLS, "theta_deg", "phi_deg")
        limits = [f"{n} = {x:g} (limit {b:g})" for n, x, lo_b, hi_b in zip(names, sol.x, lo, hi)
                  for b in (lo_b, hi_b) if abs(x - b) < 1e-2]      # within 0.01 deg of a bound
        raise TrimError(f"trim at {airspeed_kt:g} kt, flight path {gamma_deg:g} deg did not converge: largest "
                        f"residual {np.max(np.abs(res[:3])):.3g} g / {np.max(np.abs(res[3:])):.3g} rad/s^2"
                        + (f"; on its limit: {', '.join(limits)}" if limits else ""))
    return TrimResult(airspeed_kt, gamma_deg, heading_deg,
                      {n: float(v) for n, v in zip(TRIM_CONTROLS, sol.x[:4])},
                      float(sol.x[4]), float(sol.x[5]), res[:3], res[3:], ok, n_eval, F_e,
                      fdm.get("long_cyclic_deg"))
