"""The slung load assembled: ``f(t, x, u, params) -> xdot`` plus typed outputs, and the one state table.

The system is the load (paper eq. 3 plus appended states) hanging from two hooks that move with the carrier
(the tunnel frame, or an aircraft) at constant velocity over one step; the forward hook adds the lateral ACH
displacement ``y_hook_fwd`` (an actuator state) along ``lat_axis_e``.

Kernel arguments (numba), by name: ``x`` the state; ``t_rel_s`` time since the step began; ``u``
(:class:`LoadInputs`) what drives the load over the step; ``kp`` (:class:`KernelParams`) its parameters;
results into ``xdot`` and ``forces`` (:class:`LoadForces`). ``ext_force_l`` (optional) an external generalised
force (6,): Fx, Fy, Fz [lb] at the c.g. and L, M, N [ft lb] about it, load axes L, added to paper eqs. (1)-(2);
left out, the branch is pruned at compile time.

The structures are NamedTuples: inside numba a value (no allocation per step, field access compiled away);
from Python a call costs what positional arguments cost (measured 34 us against 37 us; a structref built per
call 44 us plus a factory kernel to load at start-up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ..config import Config
from ..frames import dcm_l_to_e
from ..kernel_cache import ensure_fresh
from ..units import kt_to_fps
from .aero import AERO_MODELS, AeroParams, box_aero, increment_max, time_base_factor
from .cables import CABLE_KINDS, CableParams, cable_tension
from .rigid_body import RIGID_STATES, add_force_at, rigid_body_derivs
from .suspension import CABLE_HOOK, hook_force_angles


@dataclass(frozen=True)
class StateSpec:
    name: str        # with its unit suffix, e.g. "phi_rad"
    unit: str
    scale: float     # typical magnitude: perturbation size for linearization, normalisation for plots
    description: str


# The one ordered state table. The first 12 are the paper's eq. (3).
STATE_TABLE: tuple[StateSpec, ...] = (
    StateSpec("p_radps", "radps", 0.05, "roll rate, L"),
    StateSpec("q_radps", "radps", 0.05, "pitch rate, L"),
    StateSpec("r_radps", "radps", 0.05, "yaw rate, L"),
    StateSpec("psi_rad", "rad", 0.02, "yaw angle, 3-2-1"),
    StateSpec("theta_rad", "rad", 0.02, "pitch angle, 3-2-1"),
    StateSpec("phi_rad", "rad", 0.02, "roll angle, 3-2-1"),
    StateSpec("u_fps", "fps", 0.2, "inertial velocity, L x"),
    StateSpec("v_fps", "fps", 0.2, "inertial velocity, L y"),
    StateSpec("w_fps", "fps", 0.2, "inertial velocity, L z"),
    StateSpec("x_ft", "ft", 0.1, "c.g. position, E x"),
    StateSpec("y_ft", "ft", 0.1, "c.g. position, E y"),
    StateSpec("z_ft", "ft", 0.1, "c.g. position, E z"),
    StateSpec("cn_x1_deg", "deg", 1.0, "unsteady yaw filter state (lagged sideslip)"),
    StateSpec("cn_x2_dps", "dps", 5.0, "unsteady yaw filter state rate"),
    StateSpec("bw_z1", "1", 0.05, "Bouc-Wen hysteresis state, cable 1"),
    StateSpec("bw_z2", "1", 0.05, "Bouc-Wen hysteresis state, cable 2"),
    StateSpec("bw_z3", "1", 0.05, "Bouc-Wen hysteresis state, cable 3"),
    StateSpec("bw_z4", "1", 0.05, "Bouc-Wen hysteresis state, cable 4"),
    StateSpec("y_hook_fwd_ft", "ft", 0.05, "forward hook lateral position (actuator state)"),
)
STATE_NAMES = tuple(s.name for s in STATE_TABLE)
N_STATES = len(STATE_TABLE)
N_RIGID = len(RIGID_STATES)
if STATE_NAMES[:N_RIGID] != RIGID_STATES:
    raise AssertionError("STATE_TABLE must begin with rigid_body.RIGID_STATES, in that order")
IX = {s.name: i for i, s in enumerate(STATE_TABLE)}
I_CN, I_BW, I_HOOK = IX["cn_x1_deg"], IX["bw_z1"], IX["y_hook_fwd_ft"]

# Outputs the tunnel measures, in internal units (rad, rad/s, lb, ft, ft/s, g), in this order.
OUTPUT_NAMES = (
    "airspeed_fps", "y_hook_fwd_ft", "y_cmd_ft", "phi_rad", "theta_rad", "psi_rad", "p_radps", "q_radps", "r_radps",
    "tau_fwd_g", "tau_rear_g", "theta_fwd_rad", "phi_fwd_rad", "theta_rear_rad", "phi_rear_rad",
    "T1_lb", "T2_lb", "T3_lb", "T4_lb", "x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps",
    "beta_rad", "cn", "Fx_fwd_lb", "Fy_fwd_lb", "Fz_fwd_lb", "Fx_rear_lb", "Fy_rear_lb", "Fz_rear_lb",
)
N_OUTPUTS = len(OUTPUT_NAMES)
OX = {n: i for i, n in enumerate(OUTPUT_NAMES)}

# Indices the kernels use, looked up by name in the tables above (never kept by hand); a block of
# consecutive entries is checked to be consecutive.
def _block(table, names):
    first = table[names[0]]
    if [table[n] for n in names] != list(range(first, first + len(names))):
        raise AssertionError(f"{names} must be consecutive")
    return first


X_RATES = _block(IX, ("p_radps", "q_radps", "r_radps"))
X_VELOCITY = _block(IX, ("u_fps", "v_fps", "w_fps"))
X_POSITION = _block(IX, ("x_ft", "y_ft", "z_ft"))
X_PSI, X_THETA, X_PHI = IX["psi_rad"], IX["theta_rad"], IX["phi_rad"]
X_ATTITUDE = (X_PHI, X_THETA, X_PSI)
O_AIRSPEED, O_Y_HOOK, O_Y_CMD = OX["airspeed_fps"], OX["y_hook_fwd_ft"], OX["y_cmd_ft"]
O_ATTITUDE = (OX["phi_rad"], OX["theta_rad"], OX["psi_rad"])
O_RATES = _block(OX, ("p_radps", "q_radps", "r_radps"))
O_TAU_FWD, O_TAU_REAR = OX["tau_fwd_g"], OX["tau_rear_g"]
O_THETA_FWD, O_PHI_FWD, O_THETA_REAR, O_PHI_REAR = (OX["theta_fwd_rad"], OX["phi_fwd_rad"], OX["theta_rear_rad"],
                                                    OX["phi_rear_rad"])
O_TENSION = _block(OX, ("T1_lb", "T2_lb", "T3_lb", "T4_lb"))
O_POSITION = _block(OX, ("x_ft", "y_ft", "z_ft"))
O_VELOCITY = _block(OX, ("u_fps", "v_fps", "w_fps"))
O_BETA, O_CN = OX["beta_rad"], OX["cn"]
O_HOOK_FORCE = _block(OX, ("Fx_fwd_lb", "Fy_fwd_lb", "Fz_fwd_lb", "Fx_rear_lb", "Fy_rear_lb", "Fz_rear_lb"))


def active_states(cfg: Config) -> np.ndarray:
    """Boolean mask of the states with dynamics in this configuration (others are constant and dropped
    from linear models): the yaw filter only with unsteady aero, Bouc-Wen states only on hysteretic cables."""
    mask = np.ones(N_STATES, dtype=bool)
    unsteady = cfg.aero.enabled and cfg.aero.model == "unsteady"
    mask[I_CN:I_CN + 2] = unsteady
    for i, kind in enumerate(cfg.cable.model):
        mask[I_BW + i] = kind == "hysteretic"
    return mask


class ActuatorParams(NamedTuple):
    time_constant_s: float
    travel_limit_ft: float
    rate_limit_ft_s: float


class KernelParams(NamedTuple):
    mass_slug: float
    g_ft_s2: float
    inertia_slug_ft2: np.ndarray   # (3, 3) about the c.g., L
    inertia_inv: np.ndarray
    r_lift_l_ft: np.ndarray        # (4, 3) lift points from the c.g., L
    cable_hook: np.ndarray         # (4,) hook index of each cable (0 forward, 1 rear)
    cable: CableParams
    aero: AeroParams
    actuator: ActuatorParams


class LoadInputs(NamedTuple):
    """What drives the load over one step (module docstring): held over the step, the hooks moving on at
    ``hook_v_e_fps`` from ``hook_r0_e_ft``. Internal units, E frame."""
    y_cmd_ft: float
    airspeed_fps: float
    wind_e_fps: np.ndarray     # (3,)
    hook_r0_e_ft: np.ndarray   # (2, 3) forward, rear
    hook_v_e_fps: np.ndarray   # (2, 3)
    lat_axis_e: np.ndarray     # (3,)
    length_ft: np.ndarray      # (4,) cables 1..4


class LoadForces(NamedTuple):
    """What :func:`system_derivs` computes beside ``xdot``: cable tensions and the force on each hook."""
    tension_lb: np.ndarray       # (4,) cables 1..4
    hook_force_e_lb: np.ndarray  # (2, 3) forward, rear; E

    @staticmethod
    def empty() -> "LoadForces":
        """Buffers for one evaluation (from Python; in numba write ``LoadForces(np.empty(4), np.empty((2, 3)))``)."""
        return LoadForces(np.empty(4), np.empty((2, 3)))


def kernel_params(cfg: Config) -> KernelParams:
    """Flatten a configuration into the numba kernel's parameters (internal units). Every kernel run starts
    here, so it is where numba's cache is checked against the kernel sources (:func:`ensure_fresh`)."""
    ensure_fresh()
    g = cfg.environment.g_ft_s2
    mass = cfg.load.weight_lb / g
    inertia = np.diag(cfg.load.inertia_slug_ft2).astype(float)
    r_centre_l = np.array([0.0, 0.0, -cfg.load.cg_below_centre_ft])  # box centre above the c.g. (z down)
    r_lift = cfg.box.lift_points_ft + r_centre_l
    c = cfg.cable
    cable = CableParams(
        kind=np.array([CABLE_KINDS[m] for m in c.model], dtype=np.int64),
        stiffness_lb_ft=float(c.linear_stiffness_lb_ft), damping_lb_s_ft=float(c.damping_lb_s_ft),
        table_strain=c.table_strain_pct / 100.0, table_tension_lb=c.table_tension_lb.astype(float),
        half_width=float(c.hysteresis_half_width), bw_yield_strain=c.bouc_wen_yield_strain_pct / 100.0,
        bw_n=float(c.bouc_wen_n), bw_beta=float(c.bouc_wen_beta), bw_gamma=float(c.bouc_wen_gamma))
    a, uy = cfg.aero, cfg.aero.unsteady_yaw
    aero = AeroParams(
        enabled=1.0 if a.enabled else 0.0, unsteady=float(AERO_MODELS[a.model]),
        rho_slug_ft3=float(cfg.environment.rho_slug_ft3),
        area_ft2=np.array([a.area_x_ft2, a.area_y_ft2, a.area_z_ft2], dtype=float),
        cd=np.array([a.cd_x, a.cd_y, a.cd_z], dtype=float), s_ref_ft2=float(a.s_ref_ft2), l_ref_ft=float(a.l_ref_ft),
        r_cp_l_ft=r_centre_l, a2_s2_per_deg=float(uy.a2_s2_per_deg), a1_s_per_deg=float(uy.a1_s_per_deg),
        a0_per_deg=float(uy.a0_per_deg), b2_s2=float(uy.b2_s2), b1_s=float(uy.b1_s),
        v_ref_fps=float(kt_to_fps(uy.v_ref_kt) * time_base_factor(uy)),
        v_min_fps=float(kt_to_fps(uy.min_airspeed_kt)),
        rate_damping=np.array([a.rate_damping_roll_per_rad, a.rate_damping_pitch_per_rad,
                               a.rate_damping_yaw_per_rad], dtype=float),
        side_force_slope_per_rad=float(a.side_force_slope_per_rad),
        printed_scaling=1.0 if uy.scaling == "printed" else 0.0,
        shape_input=1.0 if uy.filter_input == "static-shape" else 0.0,
        increment_max=increment_max(uy) if uy.law == "saturated" else 0.0)
    act = cfg.fwd_hook_actuator
    return KernelParams(mass_slug=float(mass), g_ft_s2=float(g), inertia_slug_ft2=inertia,
                        inertia_inv=np.linalg.inv(inertia), r_lift_l_ft=r_lift, cable_hook=CABLE_HOOK.copy(),
                        cable=cable, aero=aero,
                        actuator=ActuatorParams(float(act.time_constant_s), float(act.travel_limit_ft),
                                                float(act.rate_limit_ft_s)))


def cable_lengths_ft(cfg: Config) -> np.ndarray:
    """Unstretched lengths of cables 1..4: the rig's length plus each cable's rigging offset."""
    return cfg.rig.cable_length_ft + cfg.rig.cable_length_offset_ft


@njit(cache=True)
def actuator_rate(y_hook_ft, y_cmd_ft, ap):
    """First-order lag toward the command clipped to the travel limit, then the rate limit [ft/s]."""
    lim = ap.travel_limit_ft
    target = y_cmd_ft if y_cmd_ft < lim else lim
    target = target if target > -lim else -lim
    rate = (target - y_hook_ft) / ap.time_constant_s
    rl = ap.rate_limit_ft_s
    return rate if -rl < rate < rl else (rl if rate > 0.0 else -rl)


@njit(cache=True)
def system_derivs(x, t_rel_s, u, kp, xdot, forces, ext_force_l=None):
    """d/dt of every state (into ``xdot``), cable tensions and hook forces (E, lb; into ``forces``, a
    :class:`LoadForces`) at time ``t_rel_s`` under the inputs ``u`` (:class:`LoadInputs`); ``ext_force_l`` (6,)
    an optional external force and moment on the load (L, see the module docstring)."""
    y_cmd_ft, airspeed_fps, wind_e_fps, lat_axis_e, length_ft = u.y_cmd_ft, u.airspeed_fps, u.wind_e_fps, \
        u.lat_axis_e, u.length_ft
    hook_r0_e_ft, hook_v_e_fps = u.hook_r0_e_ft, u.hook_v_e_fps
    tension_lb, hook_force_e_lb = forces.tension_lb, forces.hook_force_e_lb
    rot = dcm_l_to_e(x[X_PSI], x[X_THETA], x[X_PHI])
    p, q, r = x[X_RATES], x[X_RATES + 1], x[X_RATES + 2]
    y_hook = x[I_HOOK]
    y_hook_dot = actuator_rate(y_hook, y_cmd_ft, kp.actuator)
    xdot[I_HOOK] = y_hook_dot
    force_l = np.zeros(3)
    moment_l = np.zeros(3)
    zero3 = np.zeros(3)
    # gravity
    for i in range(3):
        force_l[i] += kp.mass_slug * kp.g_ft_s2 * rot[2, i]
    hook_force_e_lb[:, :] = 0.0
    for c in range(4):
        h = kp.cable_hook[c]
        rl0, rl1, rl2 = kp.r_lift_l_ft[c, 0], kp.r_lift_l_ft[c, 1], kp.r_lift_l_ft[c, 2]
        # lift point velocity in L: v + omega x r
        vlx = x[X_VELOCITY] + q * rl2 - r * rl1
        vly = x[X_VELOCITY + 1] + r * rl0 - p * rl2
        vlz = x[X_VELOCITY + 2] + p * rl1 - q * rl0
        lat = lat_axis_e if h == 0 else zero3
        yh, yhd = (y_hook, y_hook_dot) if h == 0 else (0.0, 0.0)
        # hook -> lift point (dx) and its rate (dv), in E
        dx0 = x[X_POSITION] + rot[0, 0] * rl0 + rot[0, 1] * rl1 + rot[0, 2] * rl2 \
            - (hook_r0_e_ft[h, 0] + hook_v_e_fps[h, 0] * t_rel_s + lat[0] * yh)
        dx1 = x[X_POSITION + 1] + rot[1, 0] * rl0 + rot[1, 1] * rl1 + rot[1, 2] * rl2 \
            - (hook_r0_e_ft[h, 1] + hook_v_e_fps[h, 1] * t_rel_s + lat[1] * yh)
        dx2 = x[X_POSITION + 2] + rot[2, 0] * rl0 + rot[2, 1] * rl1 + rot[2, 2] * rl2 \
            - (hook_r0_e_ft[h, 2] + hook_v_e_fps[h, 2] * t_rel_s + lat[2] * yh)
        dv0 = rot[0, 0] * vlx + rot[0, 1] * vly + rot[0, 2] * vlz - (hook_v_e_fps[h, 0] + lat[0] * yhd)
        dv1 = rot[1, 0] * vlx + rot[1, 1] * vly + rot[1, 2] * vlz - (hook_v_e_fps[h, 1] + lat[1] * yhd)
        dv2 = rot[2, 0] * vlx + rot[2, 1] * vly + rot[2, 2] * vlz - (hook_v_e_fps[h, 2] + lat[2] * yhd)
        d = math.sqrt(dx0 * dx0 + dx1 * dx1 + dx2 * dx2)
        d_dot = (dx0 * dv0 + dx1 * dv1 + dx2 * dv2) / d
        t, z_dot = cable_tension(kp.cable.kind[c], d, d_dot, length_ft[c], x[I_BW + c], kp.cable)
        xdot[I_BW + c] = z_dot
        tension_lb[c] = t
        # force on the hook: +T e (hook -> lift point); on the load: -T e, rotated into L
        fe0, fe1, fe2 = t * dx0 / d, t * dx1 / d, t * dx2 / d
        hook_force_e_lb[h, 0] += fe0
        hook_force_e_lb[h, 1] += fe1
        hook_force_e_lb[h, 2] += fe2
        fl0 = -(rot[0, 0] * fe0 + rot[1, 0] * fe1 + rot[2, 0] * fe2)
        fl1 = -(rot[0, 1] * fe0 + rot[1, 1] * fe1 + rot[2, 1] * fe2)
        fl2 = -(rot[0, 2] * fe0 + rot[1, 2] * fe1 + rot[2, 2] * fe2)
        add_force_at(force_l, moment_l, rl0, rl1, rl2, fl0, fl1, fl2)
    # air-relative velocity of the box centre, L: v + omega x r_cp - R^T w_E
    rc = kp.aero.r_cp_l_ft
    v_air = np.empty(3)
    v_air[0] = x[X_VELOCITY] + q * rc[2] - r * rc[1]
    v_air[1] = x[X_VELOCITY + 1] + r * rc[0] - p * rc[2]
    v_air[2] = x[X_VELOCITY + 2] + p * rc[1] - q * rc[0]
    for i in range(3):
        v_air[i] -= rot[0, i] * wind_e_fps[0] + rot[1, i] * wind_e_fps[1] + rot[2, i] * wind_e_fps[2]
    x1_dot, x2_dot, cn = box_aero(v_air, airspeed_fps, x[I_CN], x[I_CN + 1], kp.aero, force_l, moment_l,
                                  x[X_RATES:X_RATES + 3])
    xdot[I_CN] = x1_dot
    xdot[I_CN + 1] = x2_dot
    if ext_force_l is not None:
        for i in range(3):
            force_l[i] += ext_force_l[i]
            moment_l[i] += ext_force_l[3 + i]
    rigid_body_derivs(x, force_l, moment_l, kp.mass_slug, kp.inertia_slug_ft2, kp.inertia_inv, xdot)
    return cn, v_air


@njit(cache=True)
def system_outputs(x, u, kp, out):
    """Fill ``out`` (OUTPUT_NAMES order, internal units) with what a tunnel or flight test measures in the
    state ``x`` under the inputs ``u`` (:class:`LoadInputs`)."""
    xdot = np.zeros(x.shape[0])
    tension = np.zeros(4)
    fh = np.zeros((2, 3))
    cn, v_air = system_derivs(x, 0.0, u, kp, xdot, LoadForces(tension, fh))
    y_cmd_ft, airspeed_fps = u.y_cmd_ft, u.airspeed_fps
    weight = kp.mass_slug * kp.g_ft_s2
    out[O_AIRSPEED] = airspeed_fps
    out[O_Y_HOOK] = x[I_HOOK]
    out[O_Y_CMD] = y_cmd_ft
    for i in range(3):
        out[O_ATTITUDE[i]] = x[X_ATTITUDE[i]]
        out[O_RATES + i] = x[X_RATES + i]
    out[O_TAU_FWD] = math.sqrt(fh[0, 0] ** 2 + fh[0, 1] ** 2 + fh[0, 2] ** 2) / weight
    out[O_TAU_REAR] = math.sqrt(fh[1, 0] ** 2 + fh[1, 1] ** 2 + fh[1, 2] ** 2) / weight
    out[O_THETA_FWD], out[O_PHI_FWD] = hook_force_angles(fh[0, 0], fh[0, 1], fh[0, 2])
    out[O_THETA_REAR], out[O_PHI_REAR] = hook_force_angles(fh[1, 0], fh[1, 1], fh[1, 2])
    for c in range(4):
        out[O_TENSION + c] = tension[c]
    for i in range(3):
        out[O_POSITION + i] = x[X_POSITION + i]
        out[O_VELOCITY + i] = x[X_VELOCITY + i]
    vmag = math.sqrt(v_air[0] ** 2 + v_air[1] ** 2 + v_air[2] ** 2)
    out[O_BETA] = math.asin(max(-1.0, min(1.0, v_air[1] / vmag))) if vmag > 1e-9 else 0.0
    out[O_CN] = cn
    for h in range(2):
        for i in range(3):
            out[O_HOOK_FORCE + 3 * h + i] = fh[h, i]


@njit(cache=True)
def rk4_step_inplace(x, dt_s, u, kp, hook_force_sum_e_lb, ext_force_l=None):
    """The one classical Runge-Kutta step of the load: ``x`` advanced by ``dt_s`` in place, the inputs ``u``
    (:class:`LoadInputs`; and the optional external force ``ext_force_l``, (6,) L, see :func:`system_derivs`)
    held over the step, hooks moving at their constant velocity from ``u.hook_r0_e_ft``. ``hook_force_sum_e_lb``
    (2, 3) receives f1 + 2 f2 + 2 f3 + f4 of the stages' hook forces (E, lb; times dt/6 it is the impulse the
    hooks gave the load). Stage temporaries are array expressions: measured ~20 % faster than loops into
    preallocated scratch (numba allocates small arrays cheaply; the loops through a scratch structure
    defeated its optimisation)."""
    n = x.shape[0]
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tension = np.empty(4)
    f1, f2, f3, f4 = np.empty((2, 3)), np.empty((2, 3)), np.empty((2, 3)), np.empty((2, 3))
    system_derivs(x, 0.0, u, kp, k1, LoadForces(tension, f1), ext_force_l)
    system_derivs(x + 0.5 * dt_s * k1, 0.5 * dt_s, u, kp, k2, LoadForces(tension, f2), ext_force_l)
    system_derivs(x + 0.5 * dt_s * k2, 0.5 * dt_s, u, kp, k3, LoadForces(tension, f3), ext_force_l)
    system_derivs(x + dt_s * k3, dt_s, u, kp, k4, LoadForces(tension, f4), ext_force_l)
    hook_force_sum_e_lb[:, :] = f1 + 2.0 * f2 + 2.0 * f3 + f4
    x[:] = x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class HookKinematics:
    """Where the hooks are: positions at the start of a step and their velocity over it, in E."""

    r0_e_ft: np.ndarray     # (2, 3) forward, rear
    v_e_fps: np.ndarray     # (2, 3)
    lat_axis_e: np.ndarray  # (3,) direction of the forward hook's lateral travel

    @staticmethod
    def fixed(r_e_ft: np.ndarray) -> "HookKinematics":
        return HookKinematics(np.asarray(r_e_ft, dtype=float), np.zeros((2, 3)), np.array([0.0, 1.0, 0.0]))


@dataclass(frozen=True)
class Outputs:
    """Typed outputs of one evaluation, internal units."""

    values: np.ndarray

    def __getitem__(self, name: str) -> float:
        return float(self.values[OX[name]])

    @property
    def tension_lb(self) -> np.ndarray:
        return self.values[OX["T1_lb"]:OX["T4_lb"] + 1].copy()

    @property
    def hook_force_e_lb(self) -> np.ndarray:
        """(2, 3) force the cables exert on each hook (forward, rear), in E."""
        return self.values[OX["Fx_fwd_lb"]:OX["Fz_rear_lb"] + 1].reshape(2, 3).copy()

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(OUTPUT_NAMES, self.values)}


class LoadModel:
    """The slung CONEX as ``f(t, x, u, params)``: a thin typed wrapper over the numba kernel. No I/O.

    ``u`` is ``(y_cmd_ft, airspeed_fps)``; the air moves at ``wind_e_fps`` (default: the tunnel's
    ``(-airspeed, 0, 0)``); hooks default to the tunnel rig of ``cfg``.
    """

    state_table = STATE_TABLE

    def __init__(self, cfg: Config, hooks: HookKinematics | None = None):
        from .suspension import tunnel_hook_positions_e_ft
        self.cfg = cfg
        self.params = kernel_params(cfg)
        self.length_ft = cable_lengths_ft(cfg)
        self.hooks = hooks or HookKinematics.fixed(
            tunnel_hook_positions_e_ft(cfg.rig.hook_separation_in, cfg.rig.rear_hook_raise_in))
        self.weight_lb = cfg.load.weight_lb

    @staticmethod
    def tunnel_wind_e_fps(airspeed_fps: float) -> np.ndarray:
        return np.array([-airspeed_fps, 0.0, 0.0])

    def _wind(self, u, wind_e_fps):
        return self.tunnel_wind_e_fps(u[1]) if wind_e_fps is None else np.asarray(wind_e_fps, dtype=float)

    def inputs(self, u, wind_e_fps=None, length_ft=None, hooks: "HookKinematics | None" = None) -> LoadInputs:
        """The kernel's :class:`LoadInputs` for ``u = (y_cmd_ft, airspeed_fps)`` on this model's hooks (or
        ``hooks``), cables and wind (defaults as in the class docstring)."""
        h = self.hooks if hooks is None else hooks
        return LoadInputs(float(u[0]), float(u[1]), self._wind(u, wind_e_fps), h.r0_e_ft, h.v_e_fps, h.lat_axis_e,
                          self.length_ft if length_ft is None else np.asarray(length_ft, float))

    def derivatives(self, t: float, x: np.ndarray, u, wind_e_fps=None, length_ft=None) -> np.ndarray:
        """xdot = f(t, x, u); ``t`` is time since the hooks' reference instant (they move at constant velocity)."""
        xdot = np.zeros(N_STATES)
        system_derivs(np.asarray(x, dtype=float), float(t), self.inputs(u, wind_e_fps, length_ft), self.params,
                      xdot, LoadForces.empty())
        return xdot

    def outputs(self, x: np.ndarray, u, wind_e_fps=None, length_ft=None) -> Outputs:
        out = np.zeros(N_OUTPUTS)
        system_outputs(np.asarray(x, dtype=float), self.inputs(u, wind_e_fps, length_ft), self.params, out)
        return Outputs(out)

    def energy_ftlb(self, x: np.ndarray) -> float:
        """Kinetic + gravitational + linear-cable elastic energy (for closed-form checks; fixed hooks)."""
        from .cables import elastic_energy_linear
        kp = self.params
        omega = x[0:3]
        ke = 0.5 * kp.mass_slug * float(x[6:9] @ x[6:9]) + 0.5 * float(omega @ kp.inertia_slug_ft2 @ omega)
        pe = -kp.mass_slug * kp.g_ft_s2 * x[11]
        rot = dcm_l_to_e(x[3], x[4], x[5])
        for c in range(4):
            hook = self.hooks.r0_e_ft[kp.cable_hook[c]].copy()
            if kp.cable_hook[c] == 0:
                hook += self.hooks.lat_axis_e * x[I_HOOK]
            d = np.linalg.norm(x[9:12] + rot @ kp.r_lift_l_ft[c] - hook)
            pe += elastic_energy_linear(d, self.length_ft[c], kp.cable.stiffness_lb_ft)
        return ke + pe

