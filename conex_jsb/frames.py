"""Rotations and frame changes (pure, numba-compiled).

``dcm_l_to_e(psi, theta, phi)`` is R, mapping L (load body) vectors into E
(inertial) for standard 3-2-1 Euler angles (docs/model.md "Frames"); ``structural_to_body`` places a point of
JSBSim's structural frame in the aircraft's body axes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def dcm_entries(cps, sps, cth, sth, cph, sph):
    """The nine entries of R (row by row) from the cosines and sines of psi, theta, phi (3-2-1): the one
    formula of :func:`dcm_l_to_e` and of the batch derivative (conex_jsb.load.model), which keeps R per run."""
    return (cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps,
            cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps,
            -sth, sph * cth, cph * cth)


@njit(cache=True)
def dcm_l_to_e(psi_rad, theta_rad, phi_rad):
    """R (3x3): v_E = R @ v_L for Euler angles psi (yaw), theta (pitch), phi (roll), sequence 3-2-1."""
    e = dcm_entries(math.cos(psi_rad), math.sin(psi_rad), math.cos(theta_rad), math.sin(theta_rad),
                    math.cos(phi_rad), math.sin(phi_rad))
    r = np.empty((3, 3))
    r[0, 0], r[0, 1], r[0, 2] = e[0], e[1], e[2]
    r[1, 0], r[1, 1], r[1, 2] = e[3], e[4], e[5]
    r[2, 0], r[2, 1], r[2, 2] = e[6], e[7], e[8]
    return r


@njit(cache=True)
def structural_to_body(p_struct, cg_struct, out):
    """A point ``p_struct`` of JSBSim's structural frame (x aft, y right, z up) relative to the c.g.
    ``cg_struct`` (same frame) in JSBSim's body axes B (x fwd, y right, z down), in the structural frame's
    unit (in: :func:`conex_jsb.units.in_to_ft` turns it into ft); written into ``out`` (3,) and returned."""
    out[0] = cg_struct[0] - p_struct[0]
    out[1] = p_struct[1] - cg_struct[1]
    out[2] = cg_struct[2] - p_struct[2]
    return out


@njit(cache=True, inline="always")
def euler_rates_from_trig(p, q, r, cth, tth, cph, sph):
    """(psi_dot, theta_dot, phi_dot) in rad/s from body rates (p, q, r) in rad/s and cos, tan of theta and cos,
    sin of phi (3-2-1): the one formula of :func:`euler_rates_321` and of the batch derivative."""
    phi_dot = p + (q * sph + r * cph) * tth
    theta_dot = q * cph - r * sph
    psi_dot = (q * sph + r * cph) / cth
    return psi_dot, theta_dot, phi_dot


@njit(cache=True)
def euler_rates_321(p, q, r, theta_rad, phi_rad):
    """(psi_dot, theta_dot, phi_dot) in rad/s from body rates (p, q, r) in rad/s, 3-2-1 Euler angles."""
    return euler_rates_from_trig(p, q, r, math.cos(theta_rad), math.tan(theta_rad), math.cos(phi_rad),
                                 math.sin(phi_rad))


def euler_from_dcm(r_l_to_e: np.ndarray) -> tuple[float, float, float]:
    """(psi, theta, phi) in rad from R (L -> E), 3-2-1."""
    theta = -math.asin(max(-1.0, min(1.0, r_l_to_e[2, 0])))
    psi = math.atan2(r_l_to_e[1, 0], r_l_to_e[0, 0])
    phi = math.atan2(r_l_to_e[2, 1], r_l_to_e[2, 2])
    return psi, theta, phi


def air_velocity_ned(speed: float, from_azimuth_rad: float, from_above_rad: float = 0.0) -> np.ndarray:
    """The velocity (NED, ``speed``'s unit) of air coming from azimuth ``from_azimuth_rad`` (true, a pilot's
    wind direction: pi/2 = from the east) and ``from_above_rad`` above the horizon (pi/2: straight down)."""
    ce = math.cos(from_above_rad)
    return -speed * np.array([ce * math.cos(from_azimuth_rad), ce * math.sin(from_azimuth_rad),
                              -math.sin(from_above_rad)])
