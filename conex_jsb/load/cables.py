"""Tension-only elastic cables (docs/model.md "Cables"): ``linear``, ``table`` and ``hysteretic`` (Bouc-Wen).

Every model shares one interface, :func:`cable_tension`, so a new cable law is a new ``kind`` code here and
never an edit of the integrator. Strain ``eps = (d - L0)/L0``; tension is exactly zero while ``eps <= 0``;
damping ``c d_dot`` acts only while taut; the total is never negative.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

CABLE_KINDS = {"linear": 0, "table": 1, "hysteretic": 2}


class CableParams(NamedTuple):
    kind: np.ndarray            # (4,) int, CABLE_KINDS codes, cables 1..4
    stiffness_lb_ft: float      # linear model: T = k (d - L0)
    damping_lb_s_ft: float      # c, while taut
    table_strain: np.ndarray    # strain as a fraction (not %)
    table_tension_lb: np.ndarray
    half_width: float           # hysteresis loop half-width, fraction of the table tension
    bw_yield_strain: float      # Bouc-Wen strain scale (fraction)
    bw_n: float
    bw_beta: float
    bw_gamma: float


@njit(cache=True)
def table_tension(eps, strain, tension_lb):
    """The averaged loading/unloading curve: linear interpolation, extended beyond its end with the last slope."""
    n = strain.shape[0]
    if eps <= 0.0:
        return 0.0
    if eps >= strain[n - 1]:
        slope = (tension_lb[n - 1] - tension_lb[n - 2]) / (strain[n - 1] - strain[n - 2])
        return tension_lb[n - 1] + slope * (eps - strain[n - 1])
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if strain[mid] <= eps:
            lo = mid
        else:
            hi = mid
    f = (eps - strain[lo]) / (strain[hi] - strain[lo])
    return tension_lb[lo] + f * (tension_lb[hi] - tension_lb[lo])


@njit(cache=True)
def bouc_wen_rate(z, eps_dot, yield_strain, n, beta, gamma):
    """dz/dt of the Bouc-Wen state (A = 1): z' = (eps' - beta |eps'| |z|^(n-1) z - gamma eps' |z|^n) / eps_y."""
    az = abs(z)
    return (eps_dot - beta * abs(eps_dot) * az ** (n - 1.0) * z - gamma * eps_dot * az ** n) / yield_strain


@njit(cache=True)
def cable_tension(kind, d_ft, d_dot_fps, length_ft, z_bw, cp):
    """(tension [lb], dz_bw/dt [1/s]) of one cable of ``kind`` at hook-to-lift-point distance ``d_ft``.

    ``z_bw`` is the cable's Bouc-Wen state (used by ``hysteretic`` only; its rate is 0 for the others).
    """
    eps = (d_ft - length_ft) / length_ft
    z_dot = 0.0
    if kind == 2:
        z_dot = bouc_wen_rate(z_bw, d_dot_fps / length_ft, cp.bw_yield_strain, cp.bw_n, cp.bw_beta, cp.bw_gamma)
    if eps <= 0.0:
        return 0.0, z_dot
    if kind == 0:
        elastic = cp.stiffness_lb_ft * (d_ft - length_ft)
    elif kind == 1:
        elastic = table_tension(eps, cp.table_strain, cp.table_tension_lb)
    else:
        elastic = table_tension(eps, cp.table_strain, cp.table_tension_lb) * (1.0 + cp.half_width * z_bw)
    t = elastic + cp.damping_lb_s_ft * d_dot_fps
    return (t if t > 0.0 else 0.0), z_dot


@njit(cache=True)
def elastic_energy_linear(d_ft, length_ft, stiffness_lb_ft):
    """Stored energy [ft lb] of a linear tension-only cable (zero while slack)."""
    s = d_ft - length_ft
    return 0.5 * stiffness_lb_ft * s * s if s > 0.0 else 0.0
