"""The load's rigid body: the paper's eqs. (1)-(2) plus the kinematics of its state (eq. 3).

State order (eq. 3): p, q, r [rad/s, L]; psi, theta, phi [rad]; u, v, w [ft/s, inertial velocity in L];
x, y, z [ft, c.g. in E].
"""

from __future__ import annotations

from numba import njit

from ..frames import euler_rates_from_trig

# the state order these kernels index by position (eq. 3); load/model.py's STATE_TABLE is checked against it
RIGID_STATES = ("p_radps", "q_radps", "r_radps", "psi_rad", "theta_rad", "phi_rad", "u_fps", "v_fps", "w_fps",
                "x_ft", "y_ft", "z_ft")


@njit(cache=True, inline="always")
def rigid_body_derivs(x, force_l_lb, moment_l_ftlb, mass_slug, inertia_slug_ft2, inertia_inv, trig, rot, xdot, i):
    """Write d/dt of the 12 rigid-body states of run ``i`` of a batch into ``xdot[0:12, i]``.

    eq. (1): a = F/m - omega x v; eq. (2): alpha = J^-1 (M - omega x J omega). Batch arrays, the run on the
    last axis: ``x`` (n_states, n), ``force_l_lb`` and ``moment_l_ftlb`` (3, n) the total external force and
    the moment about the c.g. (L), ``mass_slug`` (n,), ``inertia_slug_ft2`` and ``inertia_inv`` (3, 3, n),
    ``trig`` (7, n) cos, sin of psi, theta, phi and tan theta, ``rot`` (3, 3, n) R (L -> E) of the state.
    """
    p, q, r = x[0, i], x[1, i], x[2, i]
    u, v, w = x[6, i], x[7, i], x[8, i]
    hx = inertia_slug_ft2[0, 0, i] * p + inertia_slug_ft2[0, 1, i] * q + inertia_slug_ft2[0, 2, i] * r
    hy = inertia_slug_ft2[1, 0, i] * p + inertia_slug_ft2[1, 1, i] * q + inertia_slug_ft2[1, 2, i] * r
    hz = inertia_slug_ft2[2, 0, i] * p + inertia_slug_ft2[2, 1, i] * q + inertia_slug_ft2[2, 2, i] * r
    mx = moment_l_ftlb[0, i] - (q * hz - r * hy)
    my = moment_l_ftlb[1, i] - (r * hx - p * hz)
    mz = moment_l_ftlb[2, i] - (p * hy - q * hx)
    xdot[0, i] = inertia_inv[0, 0, i] * mx + inertia_inv[0, 1, i] * my + inertia_inv[0, 2, i] * mz
    xdot[1, i] = inertia_inv[1, 0, i] * mx + inertia_inv[1, 1, i] * my + inertia_inv[1, 2, i] * mz
    xdot[2, i] = inertia_inv[2, 0, i] * mx + inertia_inv[2, 1, i] * my + inertia_inv[2, 2, i] * mz
    psi_dot, theta_dot, phi_dot = euler_rates_from_trig(p, q, r, trig[2, i], trig[6, i], trig[4, i], trig[5, i])
    xdot[3, i] = psi_dot
    xdot[4, i] = theta_dot
    xdot[5, i] = phi_dot
    m = mass_slug[i]
    xdot[6, i] = force_l_lb[0, i] / m - (q * w - r * v)
    xdot[7, i] = force_l_lb[1, i] / m - (r * u - p * w)
    xdot[8, i] = force_l_lb[2, i] / m - (p * v - q * u)
    for k in range(3):
        xdot[9 + k, i] = rot[k, 0, i] * u + rot[k, 1, i] * v + rot[k, 2, i] * w


@njit(cache=True, inline="always")
def add_force_at(force_l_lb, moment_l_ftlb, i, rx, ry, rz, fx, fy, fz):
    """Accumulate a force (L, lb) applied at (rx, ry, rz) ft from the c.g. into run ``i``'s force and moment
    r x F (batch arrays (3, n))."""
    force_l_lb[0, i] += fx
    force_l_lb[1, i] += fy
    force_l_lb[2, i] += fz
    moment_l_ftlb[0, i] += ry * fz - rz * fy
    moment_l_ftlb[1, i] += rz * fx - rx * fz
    moment_l_ftlb[2, i] += rx * fy - ry * fx
