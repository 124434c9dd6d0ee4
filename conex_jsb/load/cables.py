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
    """A run's cable parameters; in a batch (conex_jsb.load.model.BatchParams) each field gains the run axis last."""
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


@njit(cache=True, inline="always")
def table_tension(eps, strain, tension_lb, i):
    """The averaged loading/unloading curve of run ``i`` (tables (n_points, n_runs), strain increasing): linear
    interpolation, extended beyond its end with the last slope. The segment is found by a scan of fixed length
    (the tables have a handful of points), the same segment a bisection finds."""
    n = strain.shape[0]
    if eps <= 0.0:
        return 0.0
    if eps >= strain[n - 1, i]:
        slope = (tension_lb[n - 1, i] - tension_lb[n - 2, i]) / (strain[n - 1, i] - strain[n - 2, i])
        return tension_lb[n - 1, i] + slope * (eps - strain[n - 1, i])
    lo = 0
    for j in range(1, n - 1):
        if strain[j, i] <= eps:
            lo = j
    hi = lo + 1
    f = (eps - strain[lo, i]) / (strain[hi, i] - strain[lo, i])
    return tension_lb[lo, i] + f * (tension_lb[hi, i] - tension_lb[lo, i])


@njit(cache=True, inline="always")
def bouc_wen_rate(z, eps_dot, yield_strain, n, beta, gamma):
    """dz/dt of the Bouc-Wen state (A = 1): z' = (eps' - beta |eps'| |z|^(n-1) z - gamma eps' |z|^n) / eps_y."""
    az = abs(z)
    return (eps_dot - beta * abs(eps_dot) * az ** (n - 1.0) * z - gamma * eps_dot * az ** n) / yield_strain


@njit(cache=True, inline="always")
def cable_tension(kind, d_ft, d_dot_fps, length_ft, z_bw, cp, i):
    """(tension [lb], dz_bw/dt [1/s]) of one cable of ``kind`` of run ``i`` at hook-to-lift-point distance ``d_ft``;
    ``cp`` the batch's :class:`CableParams` (each field with the run on its last axis).

    ``z_bw`` is the cable's Bouc-Wen state (used by ``hysteretic`` only; its rate is 0 for the others).
    """
    eps = (d_ft - length_ft) / length_ft
    z_dot = 0.0
    if kind == 2:
        z_dot = bouc_wen_rate(z_bw, d_dot_fps / length_ft, cp.bw_yield_strain[i], cp.bw_n[i], cp.bw_beta[i],
                              cp.bw_gamma[i])
    if eps <= 0.0:
        return 0.0, z_dot
    if kind == 0:
        elastic = cp.stiffness_lb_ft[i] * (d_ft - length_ft)
    elif kind == 1:
        elastic = table_tension(eps, cp.table_strain, cp.table_tension_lb, i)
    else:
        elastic = table_tension(eps, cp.table_strain, cp.table_tension_lb, i) * (1.0 + cp.half_width[i] * z_bw)
    t = elastic + cp.damping_lb_s_ft[i] * d_dot_fps
    return (t if t > 0.0 else 0.0), z_dot


@njit(cache=True)
def cable_lanes(cp, n):
    """Room for ``n`` runs' :class:`CableParams` (each field with the run axis last), every lane ``cp``."""
    e = np.empty(n)
    bc = CableParams(np.empty(cp.kind.shape + (n,), np.int64), e.copy(), e.copy(), np.empty(cp.table_strain.shape + (n,)),
                     np.empty(cp.table_tension_lb.shape + (n,)), e.copy(), e.copy(), e.copy(), e.copy(), e.copy())
    for i in range(n):
        set_cable_lane(bc, i, cp)
    return bc


@njit(cache=True)
def set_cable_lane(bc, i, c):
    """One run's :class:`CableParams` ``c`` into lane ``i`` of the batch's ``bc``; its table must have the batch's
    number of points (ValueError otherwise)."""
    if c.table_strain.shape[0] != bc.table_strain.shape[0]:
        raise ValueError("the runs of a batch must have cable tables of one length")
    bc.kind[..., i] = c.kind
    bc.stiffness_lb_ft[i], bc.damping_lb_s_ft[i] = c.stiffness_lb_ft, c.damping_lb_s_ft
    bc.table_strain[..., i] = c.table_strain
    bc.table_tension_lb[..., i] = c.table_tension_lb
    bc.half_width[i], bc.bw_yield_strain[i], bc.bw_n[i] = c.half_width, c.bw_yield_strain, c.bw_n
    bc.bw_beta[i], bc.bw_gamma[i] = c.bw_beta, c.bw_gamma


@njit(cache=True)
def cable_tension_one(kind, d_ft, d_dot_fps, length_ft, z_bw, cp):
    """:func:`cable_tension` for one run (``cp`` its :class:`CableParams`): a batch of one."""
    return cable_tension(kind, d_ft, d_dot_fps, length_ft, z_bw, cable_lanes(cp, 1), 0)


@njit(cache=True)
def table_tension_one(eps, strain, tension_lb):
    """:func:`table_tension` of one run's table (1-D arrays)."""
    return table_tension(eps, np.ascontiguousarray(strain).reshape((-1, 1)),
                         np.ascontiguousarray(tension_lb).reshape((-1, 1)), 0)


@njit(cache=True)
def elastic_energy_linear(d_ft, length_ft, stiffness_lb_ft):
    """Stored energy [ft lb] of a linear tension-only cable (zero while slack)."""
    s = d_ft - length_ft
    return 0.5 * stiffness_lb_ft * s * s if s > 0.0 else 0.0
