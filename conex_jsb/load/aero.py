"""Aerodynamics of the box (docs/model.md "Aerodynamics of the box"; paper eqs. 4-5).

* cross-flow drag on each body axis at the box centre: ``F_i = -1/2 rho A_i C_i v_i |v_i|``;
* static yaw moment ``N = qbar S l Cn(beta)``, ``Cn = (a0/2) sin(2 beta)``;
* optional aerodynamic rate damping (absent by default): ``M_i += qbar S l C_i omega_i l / (2 V)``;
* optional side-force slope (absent by default): ``F_y += 1/2 rho S CY_beta |u_a| v_a`` (``qbar S CY_beta beta``
  for small beta; zero at beta = 90 deg, where the cross-flow term is the whole side force);
* unsteady yaw moment: ``Cn = Cn_static(beta) + H(s) beta_deg`` with ``H = G - a0``, G the eq. (4) fit,
  its coefficients scaled as ``a_k, b_k -> a_k, b_k (V_ref/V)^k`` (the corrected eq. 5; ``aero.unsteady_yaw.scaling
  = "printed"`` selects the printed form instead), V_ref times sqrt(N) when Table 1 is read in model-scale seconds
  (``time_base = "model-scale"``);
* at large amplitude (docs/model.md, "Large-amplitude unsteady yaw"; docs/calibration.md states the formulas): the
  filter's input ``u`` is beta (deg) or, with ``filter_input = "static-shape"``, ``Cn_static(beta) / a0`` (deg);
  the increment is ``H(s) u`` (law ``linear``) or ``dCn_max tanh(H(s) u / dCn_max)`` (law ``saturated``,
  ``dCn_max = increment_max_fraction a0/2``). Both equal eqs. (4)-(5) to first order.

The filter ``H`` is realised with two states in controllable canonical form:
``b2' x1'' + b1' x1' + x1 = u`` (x1 in deg, x2 = x1' in deg/s) and
``dCn = D u - D x1 + E x2``, with ``D = (a2 - a0 b2)/b2`` (speed invariant) and
``E = (a1' - a0 b1') - D b1'``. Its DC gain is zero, so trim needs no reference sideslip.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..units import DEG_PER_RAD, froude_factor
from .rigid_body import RIGID_STATES, add_force_at

X_RATES = RIGID_STATES.index("p_radps")   # the body rates' first row in the state (eq. 3)

AERO_MODELS = {"static": 0, "unsteady": 1}


class AeroParams(NamedTuple):
    """A run's aerodynamic parameters; in a batch (conex_jsb.load.model.BatchParams) each field gains the run axis
    last."""
    enabled: float              # 1.0 = on, 0.0 = no aerodynamic force or moment
    unsteady: float             # 1.0 = eqs. (4)-(5), 0.0 = static yaw moment only
    rho_slug_ft3: float
    area_ft2: np.ndarray        # (A_x, A_y, A_z)
    cd: np.ndarray              # (C_x, C_y, C_z)
    s_ref_ft2: float
    l_ref_ft: float
    r_cp_l_ft: np.ndarray       # box centre from the c.g., L frame
    a2_s2_per_deg: float
    a1_s_per_deg: float
    a0_per_deg: float
    b2_s2: float
    b1_s: float
    v_ref_fps: float
    v_min_fps: float            # the filter's time scaling is frozen below this airspeed
    rate_damping: np.ndarray    # (Cl_p, Cm_q, Cn_r) per rad of reduced rate omega l_ref / (2 V); 0 = absent
    side_force_slope_per_rad: float  # CY_beta on S_ref: F_y += 1/2 rho S_ref CY_beta |u_a| v_a; 0 = absent
    printed_scaling: float = 0.0     # 1.0 = eq. (5) as printed ((a2 k)^2, (b2 k)^2); 0.0 = a_k k^k (docs/model.md)
    shape_input: float = 0.0         # 1.0 = the filter driven by Cn_static(beta) / a0 (deg); 0.0 = by beta (deg)
    increment_max: float = 0.0       # dCn_max of the saturated law, dCn_max tanh(dCn / dCn_max); 0.0 = linear


def time_base_factor(uy) -> float:
    """How much longer Table 1's time constants are at full scale under ``uy.time_base`` (an
    ``aero.unsteady_yaw`` view): 1 for "full-scale"; the Froude time factor sqrt(N) for "model-scale" (docs/model.md,
    "Time base of Table 1": the same as identifying the coefficients at V_ref sqrt(N))."""
    return froude_factor("time", uy.model_scale_n) if uy.time_base == "model-scale" else 1.0


def increment_max(uy) -> float:
    """dCn_max of the saturated law: ``increment_max_fraction`` of the static curve's peak ``a0/2`` (a0 per rad),
    so the unsteady increment never exceeds the static curve's range (docs/model.md, "Large-amplitude unsteady yaw")."""
    return float(uy.increment_max_fraction * 0.5 * abs(uy.a0_per_deg) * DEG_PER_RAD)


@njit(cache=True, inline="always")
def filter_coefficients(airspeed_fps, v_min_fps, v_ref_fps, printed_scaling, a2_s2_per_deg, a1_s_per_deg, a0_per_deg,
                        b2_s2, b1_s):
    """(b2', b1', D, E) of the unsteady yaw filter H(s) = G(s) - a0 at ``airspeed_fps`` (eq. 5), from the
    :class:`AeroParams` fields of one run (see :func:`yaw_filter_coefficients`)."""
    v = airspeed_fps if airspeed_fps > v_min_fps else v_min_fps
    k = v_ref_fps / v
    if printed_scaling != 0.0:
        b2 = (b2_s2 * k) ** 2
        a2 = (a2_s2_per_deg * k) ** 2
    else:
        b2 = b2_s2 * k * k
        a2 = a2_s2_per_deg * k * k
    b1 = b1_s * k
    a1 = a1_s_per_deg * k
    d = (a2 - a0_per_deg * b2) / b2
    e = (a1 - a0_per_deg * b1) - d * b1
    return b2, b1, d, e


@njit(cache=True)
def yaw_filter_coefficients(airspeed_fps, ap):
    """(b2', b1', D, E) of the unsteady yaw filter H(s) = G(s) - a0 at ``airspeed_fps`` (eq. 5); ``ap`` one run's
    :class:`AeroParams`.

    G(s) = (a2' s^2 + a1' s + a0)/(b2' s^2 + b1' s + 1), k = V_ref/V, coefficients per deg of sideslip;
    H = D + (E s - D)/(b2' s^2 + b1' s + 1), D = (a2' - a0 b2')/b2'. Scaling ``consistent`` (docs/model.md's default):
    a_k' = a_k k^k, b_k' = b_k k^k (D is then speed invariant). Scaling ``printed`` (the paper's eq. 5 as
    printed): a2' = (a2 k)^2, b2' = (b2 k)^2, a1' = a1 k, b1' = b1 k (dimensionally inconsistent; a2's sign is lost).
    """
    return filter_coefficients(airspeed_fps, ap.v_min_fps, ap.v_ref_fps, ap.printed_scaling, ap.a2_s2_per_deg,
                               ap.a1_s_per_deg, ap.a0_per_deg, ap.b2_s2, ap.b1_s)


@njit(cache=True)
def unsteady_increment(dcn_linear, dcn_max):
    """The unsteady yaw increment at large amplitude: eqs. (4)-(5)'s ``dcn_linear`` itself when ``dcn_max`` is 0
    (law "linear"), else ``dcn_max tanh(dcn_linear / dcn_max)`` (law "saturated": equal to first order, odd, never
    larger than ``dcn_max``)."""
    if dcn_max == 0.0:
        return dcn_linear
    return dcn_max * math.tanh(dcn_linear / dcn_max)


@njit(cache=True, inline="always")
def sideslip_rad(vx, vy, vz):
    """beta = asin(v_a / V) in rad of the air-relative velocity (vx, vy, vz) (L); 0 when the air speed is 0."""
    vmag = math.sqrt(vx ** 2 + vy ** 2 + vz ** 2)
    if vmag < 1e-9:
        return 0.0
    s = vy / vmag
    return math.asin(s if s < 1.0 else 1.0) if s > -1.0 else -math.pi / 2


@njit(cache=True, inline="always")
def box_aero(v_air_l_fps, airspeed_fps, x1_deg, x2_dps, ap, force_l_lb, moment_l_ftlb, x, i):
    """Add the box's aerodynamic force (L, lb) and moment about the c.g. (L, ft lb) of run ``i`` of a batch into
    ``force_l_lb`` and ``moment_l_ftlb`` (3, n); ``ap`` the batch's :class:`AeroParams` (each field with the run on
    its last axis), ``x`` the batch state (its body rates feed the rate damping).

    ``v_air_l_fps`` (3, n): air-relative velocity of the box centre in L. Returns the filter state rates
    (x1_dot [deg/s], x2_dot [deg/s^2]) and the yaw-moment coefficient Cn.
    """
    vx, vy, vz = v_air_l_fps[0, i], v_air_l_fps[1, i], v_air_l_fps[2, i]
    beta = sideslip_rad(vx, vy, vz)
    # the filter's input, deg: beta, or the static curve's shape Cn_static / a0 = sin(2 beta) / 2 (equal to first order)
    u_deg = 0.5 * math.sin(2.0 * beta) * DEG_PER_RAD if ap.shape_input[i] != 0.0 else beta * DEG_PER_RAD
    b2, b1, d, e = filter_coefficients(airspeed_fps, ap.v_min_fps[i], ap.v_ref_fps[i], ap.printed_scaling[i],
                                       ap.a2_s2_per_deg[i], ap.a1_s_per_deg[i], ap.a0_per_deg[i], ap.b2_s2[i],
                                       ap.b1_s[i])
    x1_dot = x2_dps
    x2_dot = (u_deg - x1_deg - b1 * x2_dps) / b2
    if ap.enabled[i] == 0.0:
        return x1_dot, x2_dot, 0.0
    rho = ap.rho_slug_ft3[i]
    fx = -0.5 * rho * ap.area_ft2[0, i] * ap.cd[0, i] * vx * abs(vx)
    fy = -0.5 * rho * ap.area_ft2[1, i] * ap.cd[1, i] * vy * abs(vy)
    fy += 0.5 * rho * ap.s_ref_ft2[i] * ap.side_force_slope_per_rad[i] * abs(vx) * vy
    fz = -0.5 * rho * ap.area_ft2[2, i] * ap.cd[2, i] * vz * abs(vz)
    add_force_at(force_l_lb, moment_l_ftlb, i, ap.r_cp_l_ft[0, i], ap.r_cp_l_ft[1, i], ap.r_cp_l_ft[2, i], fx, fy, fz)
    a0_per_rad = ap.a0_per_deg[i] * DEG_PER_RAD
    cn = 0.5 * a0_per_rad * math.sin(2.0 * beta)
    if ap.unsteady[i] != 0.0:
        cn += unsteady_increment(d * u_deg - d * x1_deg + e * x2_dps, ap.increment_max[i])
    qbar = 0.5 * rho * (vx ** 2 + vy ** 2 + vz ** 2)
    qsl = qbar * ap.s_ref_ft2[i] * ap.l_ref_ft[i]
    moment_l_ftlb[2, i] += qsl * cn
    vmag = math.sqrt(2.0 * qbar / rho)
    if vmag > ap.v_min_fps[i]:
        half_l_over_v = 0.5 * ap.l_ref_ft[i] / vmag
        for k in range(3):
            moment_l_ftlb[k, i] += qsl * ap.rate_damping[k, i] * x[X_RATES + k, i] * half_l_over_v
    return x1_dot, x2_dot, cn


@njit(cache=True)
def aero_lanes(ap, n):
    """Room for ``n`` runs' :class:`AeroParams` (each field with the run axis last), every lane ``ap``."""
    e = np.empty(n)
    ba = AeroParams(e.copy(), e.copy(), e.copy(), np.empty(ap.area_ft2.shape + (n,)), np.empty(ap.cd.shape + (n,)),
                    e.copy(), e.copy(), np.empty(ap.r_cp_l_ft.shape + (n,)), e.copy(), e.copy(), e.copy(), e.copy(),
                    e.copy(), e.copy(), e.copy(), np.empty(ap.rate_damping.shape + (n,)), e.copy(), e.copy(),
                    e.copy(), e.copy())
    for i in range(n):
        set_aero_lane(ba, i, ap)
    return ba


@njit(cache=True)
def set_aero_lane(ba, i, a):
    """One run's :class:`AeroParams` ``a`` into lane ``i`` of the batch's ``ba``."""
    ba.enabled[i], ba.unsteady[i], ba.rho_slug_ft3[i] = a.enabled, a.unsteady, a.rho_slug_ft3
    ba.area_ft2[..., i] = a.area_ft2
    ba.cd[..., i] = a.cd
    ba.s_ref_ft2[i], ba.l_ref_ft[i] = a.s_ref_ft2, a.l_ref_ft
    ba.r_cp_l_ft[..., i] = a.r_cp_l_ft
    ba.a2_s2_per_deg[i], ba.a1_s_per_deg[i], ba.a0_per_deg[i] = a.a2_s2_per_deg, a.a1_s_per_deg, a.a0_per_deg
    ba.b2_s2[i], ba.b1_s[i], ba.v_ref_fps[i], ba.v_min_fps[i] = a.b2_s2, a.b1_s, a.v_ref_fps, a.v_min_fps
    ba.rate_damping[..., i] = a.rate_damping
    ba.side_force_slope_per_rad[i], ba.printed_scaling[i] = a.side_force_slope_per_rad, a.printed_scaling
    ba.shape_input[i], ba.increment_max[i] = a.shape_input, a.increment_max


@njit(cache=True)
def box_aero_one(v_air_l_fps, airspeed_fps, x1_deg, x2_dps, ap, force_l_lb, moment_l_ftlb, omega_l_radps):
    """:func:`box_aero` for one run (``ap`` its :class:`AeroParams`; arrays (3,), ``force_l_lb`` and
    ``moment_l_ftlb`` contiguous, added into): a batch of one."""
    x = np.zeros((X_RATES + 3, 1))
    for k in range(3):
        x[X_RATES + k, 0] = omega_l_radps[k]
    return box_aero(np.ascontiguousarray(v_air_l_fps).reshape((3, 1)), airspeed_fps, x1_deg, x2_dps,
                    aero_lanes(ap, 1), force_l_lb.reshape((3, 1)), moment_l_ftlb.reshape((3, 1)), x, 0)


def yaw_transfer_function(airspeed_fps: float, ap: AeroParams, omega_rad_s: np.ndarray) -> np.ndarray:
    """Linear Cn/beta_deg response of the simulated yaw model (static slope a0 plus the filter H) at j omega."""
    b2, b1, d, e = yaw_filter_coefficients(airspeed_fps, ap)
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    h = d + (e * s - d) / (b2 * s * s + b1 * s + 1.0)
    return ap.a0_per_deg + (h if ap.unsteady else 0.0)
