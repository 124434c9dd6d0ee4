"""The load's rigid body: the paper's eqs. (1)-(2) plus the kinematics of its state (eq. 3).

State order (eq. 3): p, q, r [rad/s, L]; psi, theta, phi [rad]; u, v, w [ft/s, inertial velocity in L];
x, y, z [ft, c.g. in E].
"""

from __future__ import annotations

from numba import njit

from ..frames import dcm_l_to_e, euler_rates_321

# the state order these kernels index by position (eq. 3); load/model.py's STATE_TABLE is checked against it
RIGID_STATES = ("p_radps", "q_radps", "r_radps", "psi_rad", "theta_rad", "phi_rad", "u_fps", "v_fps", "w_fps",
                "x_ft", "y_ft", "z_ft")


@njit(cache=True)
def rigid_body_derivs(x, force_l_lb, moment_l_ftlb, mass_slug, inertia_slug_ft2, inertia_inv, xdot):
    """Write d/dt of the 12 rigid-body states into ``xdot[0:12]``.

    eq. (1): a = F/m - omega x v; eq. (2): alpha = J^-1 (M - omega x J omega). ``force_l_lb`` and
    ``moment_l_ftlb`` are the total external force and the moment about the c.g., both in L.
    """
    p, q, r = x[0], x[1], x[2]
    psi, theta, phi = x[3], x[4], x[5]
    u, v, w = x[6], x[7], x[8]
    hx = inertia_slug_ft2[0, 0] * p + inertia_slug_ft2[0, 1] * q + inertia_slug_ft2[0, 2] * r
    hy = inertia_slug_ft2[1, 0] * p + inertia_slug_ft2[1, 1] * q + inertia_slug_ft2[1, 2] * r
    hz = inertia_slug_ft2[2, 0] * p + inertia_slug_ft2[2, 1] * q + inertia_slug_ft2[2, 2] * r
    mx = moment_l_ftlb[0] - (q * hz - r * hy)
    my = moment_l_ftlb[1] - (r * hx - p * hz)
    mz = moment_l_ftlb[2] - (p * hy - q * hx)
    xdot[0] = inertia_inv[0, 0] * mx + inertia_inv[0, 1] * my + inertia_inv[0, 2] * mz
    xdot[1] = inertia_inv[1, 0] * mx + inertia_inv[1, 1] * my + inertia_inv[1, 2] * mz
    xdot[2] = inertia_inv[2, 0] * mx + inertia_inv[2, 1] * my + inertia_inv[2, 2] * mz
    psi_dot, theta_dot, phi_dot = euler_rates_321(p, q, r, theta, phi)
    xdot[3] = psi_dot
    xdot[4] = theta_dot
    xdot[5] = phi_dot
    xdot[6] = force_l_lb[0] / mass_slug - (q * w - r * v)
    xdot[7] = force_l_lb[1] / mass_slug - (r * u - p * w)
    xdot[8] = force_l_lb[2] / mass_slug - (p * v - q * u)
    rot = dcm_l_to_e(psi, theta, phi)
    for i in range(3):
        xdot[9 + i] = rot[i, 0] * u + rot[i, 1] * v + rot[i, 2] * w


@njit(cache=True, inline="always")
def add_force_at(force_l_lb, moment_l_ftlb, rx, ry, rz, fx, fy, fz):
    """Accumulate a force (L, lb) applied at (rx, ry, rz) ft from the c.g. into the force and the moment r x F."""
    force_l_lb[0] += fx
    force_l_lb[1] += fy
    force_l_lb[2] += fz
    moment_l_ftlb[0] += ry * fz - rz * fy
    moment_l_ftlb[1] += rz * fx - rx * fz
    moment_l_ftlb[2] += rx * fy - ry * fx

