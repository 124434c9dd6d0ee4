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
from Python a call costs about what positional arguments cost, less than a structref built per call
(bench/bench_core.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from ..config import Config
from ..frames import dcm_entries, dcm_l_to_e
from ..kernel_cache import ensure_fresh
from ..units import kt_to_fps
from .aero import AERO_MODELS, AeroParams, aero_lanes, box_aero, increment_max, set_aero_lane, time_base_factor
from .cables import CABLE_KINDS, CableParams, cable_lanes, cable_tension, set_cable_lane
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


# ----------------------------------------------------------------------------------------------------------
# The kernels work on a batch of runs: every array carries the run on its LAST axis (state (N_STATES, n),
# forces (3, n), hooks (2, 3, n), ...), and the parameters are a KernelParams whose fields each gain that axis
# (:func:`lanes_of`). One run is a batch of one. Each stage of the derivative is a loop over the runs with the
# laws written once per run (``..., i``): the compiler may put neighbouring runs in one SIMD register where a
# stage is plain arithmetic; the stages with library calls (sin, cos, asin, atan2: no vector versions in
# numba without Intel's SVML) and the cable table run one run after the other.

@njit(cache=True)
def lanes_of(kp, n):
    """A batch of ``n`` runs' parameters, every run ``kp`` (a one-run KernelParams): each field gains the run
    axis last (a float becomes (n,), a (3, 3) array (3, 3, n)); :func:`set_lane` puts another run into lane i.
    The hook of each cable (``cable_hook``) is the sling's and stays shared."""
    c, a, act = kp.cable, kp.aero, kp.actuator
    bp = KernelParams(
        np.empty(n), np.empty(n), np.empty(kp.inertia_slug_ft2.shape + (n,)), np.empty(kp.inertia_inv.shape + (n,)),
        np.empty(kp.r_lift_l_ft.shape + (n,)), kp.cable_hook.copy(),
        cable_lanes(c, n),
        aero_lanes(a, n),
        ActuatorParams(np.empty(n), np.empty(n), np.empty(n)))
    for i in range(n):
        set_lane(bp, i, kp)
    return bp


@njit(cache=True)
def set_lane(bp, i, kp):
    """Put one run's parameters ``kp`` into lane ``i`` of the batch ``bp`` (:func:`lanes_of`); its cable table
    must have the batch's number of points (ValueError otherwise)."""
    c, a, act = kp.cable, kp.aero, kp.actuator
    bc, ba, bact = bp.cable, bp.aero, bp.actuator
    bp.mass_slug[i], bp.g_ft_s2[i] = kp.mass_slug, kp.g_ft_s2
    bp.inertia_slug_ft2[..., i] = kp.inertia_slug_ft2
    bp.inertia_inv[..., i] = kp.inertia_inv
    bp.r_lift_l_ft[..., i] = kp.r_lift_l_ft
    set_cable_lane(bc, i, c)
    set_aero_lane(ba, i, a)
    bact.time_constant_s[i], bact.travel_limit_ft[i] = act.time_constant_s, act.travel_limit_ft
    bact.rate_limit_ft_s[i] = act.rate_limit_ft_s


def batch_params(params: list) -> KernelParams:
    """The runs' KernelParams (``LoadModel.params``) as one batch (:func:`lanes_of`), in order."""
    bp = lanes_of(params[0], len(params))
    for i, kp in enumerate(params[1:], start=1):
        set_lane(bp, i, kp)
    return bp


class Scratch(NamedTuple):
    """Work arrays of the batch kernels, allocated once per call of the stepping loop (run axis last)."""
    trig: np.ndarray       # (7, n) cos psi, sin psi, cos theta, sin theta, cos phi, sin phi, tan theta
    rot: np.ndarray        # (3, 3, n) R, L -> E
    force: np.ndarray      # (3, n) total force on the load, L
    moment: np.ndarray     # (3, n) total moment about the c.g., L
    v_air: np.ndarray      # (3, n) air-relative velocity of the box centre, L
    cn: np.ndarray         # (n,) yaw-moment coefficient
    y_hook_dot: np.ndarray  # (n,) forward hook rate
    cable: np.ndarray      # (5, n) one cable's d, d_dot, hook -> lift point (E)
    stage: np.ndarray      # (N_STATES, n) an RK4 stage's state
    k: np.ndarray          # (4, N_STATES, n) the RK4 stages' derivatives
    fh: np.ndarray         # (4, 2, 3, n) the RK4 stages' hook forces
    tension: np.ndarray    # (4, n)
    xdot: np.ndarray       # (N_STATES, n) the outputs' derivative
    fh_out: np.ndarray     # (2, 3, n) the outputs' hook forces


@njit(cache=True)
def scratch(n):
    """:class:`Scratch` for a batch of ``n`` runs."""
    return Scratch(np.empty((7, n)), np.empty((3, 3, n)), np.empty((3, n)), np.empty((3, n)), np.empty((3, n)),
                   np.empty(n), np.empty(n), np.empty((5, n)), np.empty((N_STATES, n)), np.empty((4, N_STATES, n)),
                   np.empty((4, 2, 3, n)), np.empty((4, n)), np.empty((N_STATES, n)), np.empty((2, 3, n)))


@njit(cache=True, inline="always")
def actuator_rate(y_hook_ft, y_cmd_ft, time_constant_s, travel_limit_ft, rate_limit_ft_s):
    """First-order lag toward the command clipped to the travel limit, then the rate limit [ft/s]."""
    lim = travel_limit_ft
    target = y_cmd_ft if y_cmd_ft < lim else lim
    target = target if target > -lim else -lim
    rate = (target - y_hook_ft) / time_constant_s
    rl = rate_limit_ft_s
    return rate if -rl < rate < rl else (rl if rate > 0.0 else -rl)


@njit(cache=True)
def derivs_batch(x, t_rel_s, u, kp, xdot, tension_lb, hook_force_e_lb, w, ext_force_l=None):
    """d/dt of every state of every run of a batch (into ``xdot``, (N_STATES, n)), cable tensions (4, n) and hook
    forces (E, lb; (2, 3, n)) at time ``t_rel_s`` under the inputs ``u`` (:class:`LoadInputs`, each field with the
    run axis last), parameters ``kp`` (:func:`lanes_of`), work arrays ``w`` (:func:`scratch`); ``ext_force_l``
    (6, n) an optional external force and moment (L, see the module docstring). Leaves Cn and the air-relative
    velocity in ``w.cn`` and ``w.v_air``."""
    n = x.shape[1]
    trig, rot, force, moment, cab = w.trig, w.rot, w.force, w.moment, w.cable
    act = kp.actuator
    for i in range(n):               # library calls: one run after the other
        trig[0, i], trig[1, i] = math.cos(x[X_PSI, i]), math.sin(x[X_PSI, i])
        trig[2, i], trig[3, i] = math.cos(x[X_THETA, i]), math.sin(x[X_THETA, i])
        trig[4, i], trig[5, i] = math.cos(x[X_PHI, i]), math.sin(x[X_PHI, i])
        trig[6, i] = math.tan(x[X_THETA, i])
    for i in range(n):
        e = dcm_entries(trig[0, i], trig[1, i], trig[2, i], trig[3, i], trig[4, i], trig[5, i])
        rot[0, 0, i], rot[0, 1, i], rot[0, 2, i] = e[0], e[1], e[2]
        rot[1, 0, i], rot[1, 1, i], rot[1, 2, i] = e[3], e[4], e[5]
        rot[2, 0, i], rot[2, 1, i], rot[2, 2, i] = e[6], e[7], e[8]
        y_hook_dot = actuator_rate(x[I_HOOK, i], u.y_cmd_ft[i], act.time_constant_s[i], act.travel_limit_ft[i],
                                   act.rate_limit_ft_s[i])
        w.y_hook_dot[i] = y_hook_dot
        xdot[I_HOOK, i] = y_hook_dot
        mg = kp.mass_slug[i] * kp.g_ft_s2[i]
        for k in range(3):           # gravity
            force[k, i] = 0.0 + mg * rot[2, k, i]
            moment[k, i] = 0.0
        for h in range(2):
            for k in range(3):
                hook_force_e_lb[h, k, i] = 0.0
    r0, hv, lat = u.hook_r0_e_ft, u.hook_v_e_fps, u.lat_axis_e
    for c in range(4):
        h = kp.cable_hook[c]
        for i in range(n):
            p, q, r = x[X_RATES, i], x[X_RATES + 1, i], x[X_RATES + 2, i]
            rl0, rl1, rl2 = kp.r_lift_l_ft[c, 0, i], kp.r_lift_l_ft[c, 1, i], kp.r_lift_l_ft[c, 2, i]
            # lift point velocity in L: v + omega x r
            vlx = x[X_VELOCITY, i] + q * rl2 - r * rl1
            vly = x[X_VELOCITY + 1, i] + r * rl0 - p * rl2
            vlz = x[X_VELOCITY + 2, i] + p * rl1 - q * rl0
            if h == 0:
                lat0, lat1, lat2, yh, yhd = lat[0, i], lat[1, i], lat[2, i], x[I_HOOK, i], w.y_hook_dot[i]
            else:
                lat0, lat1, lat2, yh, yhd = 0.0, 0.0, 0.0, 0.0, 0.0
            # hook -> lift point (dx) and its rate (dv), in E
            dx0 = x[X_POSITION, i] + rot[0, 0, i] * rl0 + rot[0, 1, i] * rl1 + rot[0, 2, i] * rl2 \
                - (r0[h, 0, i] + hv[h, 0, i] * t_rel_s + lat0 * yh)
            dx1 = x[X_POSITION + 1, i] + rot[1, 0, i] * rl0 + rot[1, 1, i] * rl1 + rot[1, 2, i] * rl2 \
                - (r0[h, 1, i] + hv[h, 1, i] * t_rel_s + lat1 * yh)
            dx2 = x[X_POSITION + 2, i] + rot[2, 0, i] * rl0 + rot[2, 1, i] * rl1 + rot[2, 2, i] * rl2 \
                - (r0[h, 2, i] + hv[h, 2, i] * t_rel_s + lat2 * yh)
            dv0 = rot[0, 0, i] * vlx + rot[0, 1, i] * vly + rot[0, 2, i] * vlz - (hv[h, 0, i] + lat0 * yhd)
            dv1 = rot[1, 0, i] * vlx + rot[1, 1, i] * vly + rot[1, 2, i] * vlz - (hv[h, 1, i] + lat1 * yhd)
            dv2 = rot[2, 0, i] * vlx + rot[2, 1, i] * vly + rot[2, 2, i] * vlz - (hv[h, 2, i] + lat2 * yhd)
            d = math.sqrt(dx0 * dx0 + dx1 * dx1 + dx2 * dx2)
            cab[0, i], cab[1, i] = d, (dx0 * dv0 + dx1 * dv1 + dx2 * dv2) / d
            cab[2, i], cab[3, i], cab[4, i] = dx0, dx1, dx2
        for i in range(n):           # the cable law (its table scan): one run after the other
            t, z_dot = cable_tension(kp.cable.kind[c, i], cab[0, i], cab[1, i], u.length_ft[c, i], x[I_BW + c, i],
                                     kp.cable, i)
            xdot[I_BW + c, i] = z_dot
            tension_lb[c, i] = t
        for i in range(n):
            t, d = tension_lb[c, i], cab[0, i]
            # force on the hook: +T e (hook -> lift point); on the load: -T e, rotated into L
            fe0, fe1, fe2 = t * cab[2, i] / d, t * cab[3, i] / d, t * cab[4, i] / d
            hook_force_e_lb[h, 0, i] += fe0
            hook_force_e_lb[h, 1, i] += fe1
            hook_force_e_lb[h, 2, i] += fe2
            fl0 = -(rot[0, 0, i] * fe0 + rot[1, 0, i] * fe1 + rot[2, 0, i] * fe2)
            fl1 = -(rot[0, 1, i] * fe0 + rot[1, 1, i] * fe1 + rot[2, 1, i] * fe2)
            fl2 = -(rot[0, 2, i] * fe0 + rot[1, 2, i] * fe1 + rot[2, 2, i] * fe2)
            add_force_at(force, moment, i, kp.r_lift_l_ft[c, 0, i], kp.r_lift_l_ft[c, 1, i], kp.r_lift_l_ft[c, 2, i],
                         fl0, fl1, fl2)
    # air-relative velocity of the box centre, L: v + omega x r_cp - R^T w_E
    rc, wind, v_air = kp.aero.r_cp_l_ft, u.wind_e_fps, w.v_air
    for i in range(n):
        p, q, r = x[X_RATES, i], x[X_RATES + 1, i], x[X_RATES + 2, i]
        v_air[0, i] = x[X_VELOCITY, i] + q * rc[2, i] - r * rc[1, i]
        v_air[1, i] = x[X_VELOCITY + 1, i] + r * rc[0, i] - p * rc[2, i]
        v_air[2, i] = x[X_VELOCITY + 2, i] + p * rc[1, i] - q * rc[0, i]
        for k in range(3):
            v_air[k, i] -= rot[0, k, i] * wind[0, i] + rot[1, k, i] * wind[1, i] + rot[2, k, i] * wind[2, i]
    for i in range(n):               # asin, sin: one run after the other
        x1_dot, x2_dot, cn = box_aero(v_air, u.airspeed_fps[i], x[I_CN, i], x[I_CN + 1, i], kp.aero, force, moment,
                                      x, i)
        xdot[I_CN, i] = x1_dot
        xdot[I_CN + 1, i] = x2_dot
        w.cn[i] = cn
    if ext_force_l is not None:
        for i in range(n):
            for k in range(3):
                force[k, i] += ext_force_l[k, i]
                moment[k, i] += ext_force_l[3 + k, i]
    for i in range(n):
        rigid_body_derivs(x, force, moment, kp.mass_slug, kp.inertia_slug_ft2, kp.inertia_inv, trig, rot, xdot, i)


@njit(cache=True)
def outputs_batch(x, u, kp, out, w):
    """Fill ``out`` (N_OUTPUTS, n; OUTPUT_NAMES order, internal units) with what a tunnel or flight test measures
    in each run's state (batch arrays, run axis last; see :func:`derivs_batch`)."""
    tension, fh = w.tension, w.fh_out
    derivs_batch(x, 0.0, u, kp, w.xdot, tension, fh, w)
    v_air = w.v_air
    for i in range(x.shape[1]):
        weight = kp.mass_slug[i] * kp.g_ft_s2[i]
        out[O_AIRSPEED, i] = u.airspeed_fps[i]
        out[O_Y_HOOK, i] = x[I_HOOK, i]
        out[O_Y_CMD, i] = u.y_cmd_ft[i]
        for k in range(3):
            out[O_ATTITUDE[k], i] = x[X_ATTITUDE[k], i]
            out[O_RATES + k, i] = x[X_RATES + k, i]
        out[O_TAU_FWD, i] = math.sqrt(fh[0, 0, i] ** 2 + fh[0, 1, i] ** 2 + fh[0, 2, i] ** 2) / weight
        out[O_TAU_REAR, i] = math.sqrt(fh[1, 0, i] ** 2 + fh[1, 1, i] ** 2 + fh[1, 2, i] ** 2) / weight
        out[O_THETA_FWD, i], out[O_PHI_FWD, i] = hook_force_angles(fh[0, 0, i], fh[0, 1, i], fh[0, 2, i])
        out[O_THETA_REAR, i], out[O_PHI_REAR, i] = hook_force_angles(fh[1, 0, i], fh[1, 1, i], fh[1, 2, i])
        for c in range(4):
            out[O_TENSION + c, i] = tension[c, i]
        for k in range(3):
            out[O_POSITION + k, i] = x[X_POSITION + k, i]
            out[O_VELOCITY + k, i] = x[X_VELOCITY + k, i]
        vmag = math.sqrt(v_air[0, i] ** 2 + v_air[1, i] ** 2 + v_air[2, i] ** 2)
        out[O_BETA, i] = math.asin(max(-1.0, min(1.0, v_air[1, i] / vmag))) if vmag > 1e-9 else 0.0
        out[O_CN, i] = w.cn[i]
        for h in range(2):
            for k in range(3):
                out[O_HOOK_FORCE + 3 * h + k, i] = fh[h, k, i]


@njit(cache=True)
def rk4_step_batch(x, dt_s, u, kp, hook_force_sum_e_lb, w, active, ext_force_l=None):
    """The one classical Runge-Kutta step of the load, for every run of a batch whose ``active`` flag is set:
    ``x`` (N_STATES, n) advanced by ``dt_s`` in place, the inputs ``u`` (and the optional external force
    ``ext_force_l``, (6, n) L) held over the step, hooks moving at their constant velocity from
    ``u.hook_r0_e_ft``; an inactive run's state is left as it is. ``hook_force_sum_e_lb`` (2, 3, n) receives
    f1 + 2 f2 + 2 f3 + f4 of the stages' hook forces (E, lb; times dt/6 it is the impulse the hooks gave the
    load). Work arrays ``w`` (:func:`scratch`)."""
    nx, n = x.shape
    k1, k2, k3, k4 = w.k[0], w.k[1], w.k[2], w.k[3]
    f1, f2, f3, f4 = w.fh[0], w.fh[1], w.fh[2], w.fh[3]
    xs, tension = w.stage, w.tension
    half = 0.5 * dt_s
    derivs_batch(x, 0.0, u, kp, k1, tension, f1, w, ext_force_l)
    for s in range(nx):
        for i in range(n):
            xs[s, i] = x[s, i] + half * k1[s, i]
    derivs_batch(xs, half, u, kp, k2, tension, f2, w, ext_force_l)
    for s in range(nx):
        for i in range(n):
            xs[s, i] = x[s, i] + half * k2[s, i]
    derivs_batch(xs, half, u, kp, k3, tension, f3, w, ext_force_l)
    for s in range(nx):
        for i in range(n):
            xs[s, i] = x[s, i] + dt_s * k3[s, i]
    derivs_batch(xs, dt_s, u, kp, k4, tension, f4, w, ext_force_l)
    for h in range(2):
        for k in range(3):
            for i in range(n):
                hook_force_sum_e_lb[h, k, i] = f1[h, k, i] + 2.0 * f2[h, k, i] + 2.0 * f3[h, k, i] + f4[h, k, i]
    c = dt_s / 6.0
    for s in range(nx):
        for i in range(n):
            step = x[s, i] + c * (k1[s, i] + 2.0 * k2[s, i] + 2.0 * k3[s, i] + k4[s, i])
            x[s, i] = step if active[i] else x[s, i]


def as_lanes(a):
    """``a`` with a run axis of one appended (a view of a C-contiguous array, a copy of another; a number becomes
    (1,)); None stays None."""


@overload(as_lanes)
def _ol_as_lanes(a):
    if isinstance(a, types.NoneType):
        return lambda a: None
    if isinstance(a, types.Array) and a.layout == "C":
        return lambda a: a.reshape(a.shape + (1,))
    if isinstance(a, types.Array):
        return lambda a: np.ascontiguousarray(a).reshape(a.shape + (1,))   # a copy: for inputs only
    return lambda a: np.full(1, a)


@njit(cache=True)
def inputs_lanes(u):
    """One run's :class:`LoadInputs` as a batch of one."""
    return LoadInputs(as_lanes(u.y_cmd_ft), as_lanes(u.airspeed_fps), as_lanes(u.wind_e_fps), as_lanes(u.hook_r0_e_ft),
                      as_lanes(u.hook_v_e_fps), as_lanes(u.lat_axis_e), as_lanes(u.length_ft))


@njit(cache=True)
def system_derivs(x, t_rel_s, u, kp, xdot, forces, ext_force_l=None):
    """d/dt of every state of one run (into ``xdot``), cable tensions and hook forces (E, lb; into ``forces``, a
    :class:`LoadForces`) at time ``t_rel_s`` under the inputs ``u`` (:class:`LoadInputs`); ``ext_force_l`` (6,)
    an optional external force and moment on the load (L, see the module docstring). The batch derivative
    (:func:`derivs_batch`) on a batch of one; ``xdot`` and the force buffers must be contiguous.
    Returns (Cn, the air-relative velocity of the box centre (3,), L)."""
    w = scratch(1)
    derivs_batch(as_lanes(x), t_rel_s, inputs_lanes(u), lanes_of(kp, 1), xdot.reshape((-1, 1)),
                 forces.tension_lb.reshape((4, 1)), forces.hook_force_e_lb.reshape((2, 3, 1)), w,
                 as_lanes(ext_force_l))
    return w.cn[0], w.v_air[:, 0].copy()


@njit(cache=True)
def system_outputs(x, u, kp, out):
    """Fill ``out`` (OUTPUT_NAMES order, internal units) with what a tunnel or flight test measures in the
    state ``x`` of one run under the inputs ``u`` (:class:`LoadInputs`): :func:`outputs_batch` on a batch of one
    (``out`` contiguous)."""
    outputs_batch(as_lanes(x), inputs_lanes(u), lanes_of(kp, 1), out.reshape((-1, 1)), scratch(1))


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

