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
from .rigid_body import add_force_at

AERO_MODELS = {"static": 0, "unsteady": 1}


class AeroParams(NamedTuple):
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


@njit(cache=True)
def yaw_filter_coefficients(airspeed_fps, ap):
    """(b2', b1', D, E) of the unsteady yaw filter H(s) = G(s) - a0 at ``airspeed_fps`` (eq. 5).

    G(s) = (a2' s^2 + a1' s + a0)/(b2' s^2 + b1' s + 1), k = V_ref/V, coefficients per deg of sideslip;
    H = D + (E s - D)/(b2' s^2 + b1' s + 1), D = (a2' - a0 b2')/b2'. Scaling ``consistent`` (docs/model.md's default):
    a_k' = a_k k^k, b_k' = b_k k^k (D is then speed invariant). Scaling ``printed`` (the paper's eq. 5 as
    printed): a2' = (a2 k)^2, b2' = (b2 k)^2, a1' = a1 k, b1' = b1 k (dimensionally inconsistent; a2's sign is lost).
    """
    v = airspeed_fps if airspeed_fps > ap.v_min_fps else ap.v_min_fps
    k = ap.v_ref_fps / v
    if ap.printed_scaling != 0.0:
        b2 = (ap.b2_s2 * k) ** 2
        a2 = (ap.a2_s2_per_deg * k) ** 2
    else:
        b2 = ap.b2_s2 * k * k
        a2 = ap.a2_s2_per_deg * k * k
    b1 = ap.b1_s * k
    a1 = ap.a1_s_per_deg * k
    d = (a2 - ap.a0_per_deg * b2) / b2
    e = (a1 - ap.a0_per_deg * b1) - d * b1
    return b2, b1, d, e


@njit(cache=True)
def unsteady_increment(dcn_linear, dcn_max):
    """The unsteady yaw increment at large amplitude: eqs. (4)-(5)'s ``dcn_linear`` itself when ``dcn_max`` is 0
    (law "linear"), else ``dcn_max tanh(dcn_linear / dcn_max)`` (law "saturated": equal to first order, odd, never
    larger than ``dcn_max``)."""
    if dcn_max == 0.0:
        return dcn_linear
    return dcn_max * math.tanh(dcn_linear / dcn_max)


@njit(cache=True)
def sideslip_rad(v_air_l_fps):
    """beta = asin(v_a / V) in rad; 0 when the air speed is 0."""
    vmag = math.sqrt(v_air_l_fps[0] ** 2 + v_air_l_fps[1] ** 2 + v_air_l_fps[2] ** 2)
    if vmag < 1e-9:
        return 0.0
    s = v_air_l_fps[1] / vmag
    return math.asin(s if s < 1.0 else 1.0) if s > -1.0 else -math.pi / 2


@njit(cache=True)
def box_aero(v_air_l_fps, airspeed_fps, x1_deg, x2_dps, ap, force_l_lb, moment_l_ftlb, omega_l_radps):
    """Add the box's aerodynamic force (L, lb) and moment about the c.g. (L, ft lb) into the output arrays.

    ``v_air_l_fps``: air-relative velocity of the box centre in L. Returns the filter state rates
    (x1_dot [deg/s], x2_dot [deg/s^2]) and the yaw-moment coefficient Cn.
    """
    beta = sideslip_rad(v_air_l_fps)
    # the filter's input, deg: beta, or the static curve's shape Cn_static / a0 = sin(2 beta) / 2 (equal to first order)
    u_deg = 0.5 * math.sin(2.0 * beta) * DEG_PER_RAD if ap.shape_input != 0.0 else beta * DEG_PER_RAD
    b2, b1, d, e = yaw_filter_coefficients(airspeed_fps, ap)
    x1_dot = x2_dps
    x2_dot = (u_deg - x1_deg - b1 * x2_dps) / b2
    if ap.enabled == 0.0:
        return x1_dot, x2_dot, 0.0
    fx = -0.5 * ap.rho_slug_ft3 * ap.area_ft2[0] * ap.cd[0] * v_air_l_fps[0] * abs(v_air_l_fps[0])
    fy = -0.5 * ap.rho_slug_ft3 * ap.area_ft2[1] * ap.cd[1] * v_air_l_fps[1] * abs(v_air_l_fps[1])
    fy += 0.5 * ap.rho_slug_ft3 * ap.s_ref_ft2 * ap.side_force_slope_per_rad * abs(v_air_l_fps[0]) * v_air_l_fps[1]
    fz = -0.5 * ap.rho_slug_ft3 * ap.area_ft2[2] * ap.cd[2] * v_air_l_fps[2] * abs(v_air_l_fps[2])
    add_force_at(force_l_lb, moment_l_ftlb, ap.r_cp_l_ft[0], ap.r_cp_l_ft[1], ap.r_cp_l_ft[2], fx, fy, fz)
    a0_per_rad = ap.a0_per_deg * DEG_PER_RAD
    cn = 0.5 * a0_per_rad * math.sin(2.0 * beta)
    if ap.unsteady != 0.0:
        cn += unsteady_increment(d * u_deg - d * x1_deg + e * x2_dps, ap.increment_max)
    qbar = 0.5 * ap.rho_slug_ft3 * (v_air_l_fps[0] ** 2 + v_air_l_fps[1] ** 2 + v_air_l_fps[2] ** 2)
    qsl = qbar * ap.s_ref_ft2 * ap.l_ref_ft
    moment_l_ftlb[2] += qsl * cn
    vmag = math.sqrt(2.0 * qbar / ap.rho_slug_ft3)
    if vmag > ap.v_min_fps:
        half_l_over_v = 0.5 * ap.l_ref_ft / vmag
        for i in range(3):
            moment_l_ftlb[i] += qsl * ap.rate_damping[i] * omega_l_radps[i] * half_l_over_v
    return x1_dot, x2_dot, cn


def yaw_transfer_function(airspeed_fps: float, ap: AeroParams, omega_rad_s: np.ndarray) -> np.ndarray:
    """Linear Cn/beta_deg response of the simulated yaw model (static slope a0 plus the filter H) at j omega."""
    b2, b1, d, e = yaw_filter_coefficients(airspeed_fps, ap)
    s = 1j * np.asarray(omega_rad_s, dtype=float)
    h = d + (e * s - d) / (b2 * s * s + b1 * s + 1.0)
    return ap.a0_per_deg + (h if ap.unsteady else 0.0)
