"""A plain-numpy reference of the slung-load right-hand side (vectorised over the four cables).

Written independently of the numba kernel in ``conex_jsb.load`` from docs/model.md, for two uses: the
benchmark's side-by-side speed ratio, and a cross-check test (the two must agree to rounding).
"""

from __future__ import annotations

import numpy as np

from conex_jsb.load.model import I_BW, I_CN, I_HOOK, KernelParams


def _dcm(psi, theta, phi):
    cs, ss, ct, st, cf, sf = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    rz = np.array([[cs, -ss, 0], [ss, cs, 0], [0, 0, 1]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    return rz @ ry @ rx


def _table(eps, strain, tension):
    slope = (tension[-1] - tension[-2]) / (strain[-1] - strain[-2])
    inside = np.interp(eps, strain, tension)
    return np.where(eps > strain[-1], tension[-1] + slope * (eps - strain[-1]), inside)


def rhs_numpy(x, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp: KernelParams):
    """xdot for fixed hooks and the tunnel wind (-V, 0, 0)."""
    xdot = np.zeros_like(x)
    omega, vel, pos = x[0:3], x[6:9], x[9:12]
    psi, theta, phi = x[3], x[4], x[5]
    rot = _dcm(psi, theta, phi)
    act = kp.actuator
    target = np.clip(y_cmd_ft, -act.travel_limit_ft, act.travel_limit_ft)
    y_dot = np.clip((target - x[I_HOOK]) / act.time_constant_s, -act.rate_limit_ft_s, act.rate_limit_ft_s)
    xdot[I_HOOK] = y_dot
    hooks = hook_r_e_ft.copy()
    hooks[0, 1] += x[I_HOOK]
    hook_v = np.zeros((2, 3))
    hook_v[0, 1] = y_dot
    rl = kp.r_lift_l_ft
    lift_e = pos + rl @ rot.T
    lift_v_e = (vel + np.cross(omega, rl)) @ rot.T
    dvec = lift_e - hooks[kp.cable_hook]
    d = np.linalg.norm(dvec, axis=1)
    e = dvec / d[:, None]
    d_dot = np.sum(e * (lift_v_e - hook_v[kp.cable_hook]), axis=1)
    cp = kp.cable
    eps = (d - length_ft) / length_ft
    z = x[I_BW:I_BW + 4]
    table = _table(eps, cp.table_strain, cp.table_tension_lb)
    elastic = np.select([cp.kind == 0, cp.kind == 1], [cp.stiffness_lb_ft * (d - length_ft), table],
                        table * (1 + cp.half_width * z))
    tension = np.where(eps > 0, np.maximum(elastic + cp.damping_lb_s_ft * d_dot, 0.0), 0.0)
    eps_dot = d_dot / length_ft
    az = np.abs(z)
    z_dot = (eps_dot - cp.bw_beta * np.abs(eps_dot) * az ** (cp.bw_n - 1) * z - cp.bw_gamma * eps_dot * az ** cp.bw_n
             ) / cp.bw_yield_strain
    xdot[I_BW:I_BW + 4] = np.where(cp.kind == 2, z_dot, 0.0)
    f_load_l = -(tension[:, None] * e) @ rot
    force = f_load_l.sum(axis=0) + kp.mass_slug * kp.g_ft_s2 * rot[2, :]
    moment = np.cross(rl, f_load_l).sum(axis=0)
    ap = kp.aero
    v_air = vel + np.cross(omega, ap.r_cp_l_ft) - rot.T @ np.array([-airspeed_fps, 0.0, 0.0])
    vmag = np.linalg.norm(v_air)
    beta = np.arcsin(v_air[1] / vmag) if vmag > 1e-9 else 0.0
    beta_deg = np.degrees(beta)
    k = ap.v_ref_fps / max(airspeed_fps, ap.v_min_fps)
    b1 = ap.b1_s * k
    if ap.printed_scaling:   # eq. (5) as printed: the second-order coefficients times V_ref/V, squared
        b2, a2 = (ap.b2_s2 * k) ** 2, (ap.a2_s2_per_deg * k) ** 2
    else:                    # docs/model.md: a_k, b_k times (V_ref/V)^k
        b2, a2 = ap.b2_s2 * k * k, ap.a2_s2_per_deg * k * k
    dd = (a2 - ap.a0_per_deg * b2) / b2
    ee = (ap.a1_s_per_deg * k - ap.a0_per_deg * b1) - dd * b1
    x1, x2 = x[I_CN], x[I_CN + 1]
    xdot[I_CN], xdot[I_CN + 1] = x2, (beta_deg - x1 - b1 * x2) / b2
    if ap.enabled:
        f_aero = -0.5 * ap.rho_slug_ft3 * ap.area_ft2 * ap.cd * v_air * np.abs(v_air)
        f_aero[1] += 0.5 * ap.rho_slug_ft3 * ap.s_ref_ft2 * ap.side_force_slope_per_rad * abs(v_air[0]) * v_air[1]
        force = force + f_aero
        moment = moment + np.cross(ap.r_cp_l_ft, f_aero)
        cn = 0.5 * np.degrees(ap.a0_per_deg) * np.sin(2 * beta)
        if ap.unsteady:
            inc = dd * beta_deg - dd * x1 + ee * x2
            # docs/calibration.md, law "saturated": dCn_max tanh(dCn / dCn_max); increment_max 0 is the linear law
            cn += ap.increment_max * np.tanh(inc / ap.increment_max) if ap.increment_max > 0.0 else inc
        qsl = 0.5 * ap.rho_slug_ft3 * vmag ** 2 * ap.s_ref_ft2 * ap.l_ref_ft
        moment[2] += qsl * cn
        if vmag > ap.v_min_fps:
            moment = moment + qsl * ap.rate_damping * omega * ap.l_ref_ft / (2 * vmag)
    j = kp.inertia_slug_ft2
    xdot[0:3] = kp.inertia_inv @ (moment - np.cross(omega, j @ omega))
    p, q, r = omega
    xdot[3] = (q * np.sin(phi) + r * np.cos(phi)) / np.cos(theta)
    xdot[4] = q * np.cos(phi) - r * np.sin(phi)
    xdot[5] = p + (q * np.sin(phi) + r * np.cos(phi)) * np.tan(theta)
    xdot[6:9] = force / kp.mass_slug - np.cross(omega, vel)
    xdot[9:12] = rot @ vel
    return xdot


def rk4_numpy(x, dt, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp):
    f = rhs_numpy
    k1 = f(x, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp)
    k2 = f(x + 0.5 * dt * k1, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp)
    k3 = f(x + 0.5 * dt * k2, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp)
    k4 = f(x + dt * k3, y_cmd_ft, airspeed_fps, hook_r_e_ft, length_ft, kp)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
