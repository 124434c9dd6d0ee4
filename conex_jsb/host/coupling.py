"""Two-way coupling of the slung load (conex_jsb.load.model.LoadModel) with any JSBSim aircraft that
declares its cargo hooks as BODY-frame ``<external_reactions>`` forces.

Usage::

    fdm = Fdm.load("ch47")                       # or Fdm(jsbsim_exec) for any aircraft
    ...trim, run_ic...
    load = SlungLoad.attach(fdm, hooks=("hook_fwd", "hook_aft"), cfg=load_config("conex-2k"))
    for _ in range(n):
        load.step()                              # advance the load over the coming JSBSim step, write hook forces
        fdm.run()

Each :meth:`SlungLoad.step` is one numba call on named buffers (:class:`CoupledBuffers`): the airframe state
(read through JSBSim property nodes bound and checked at attach), each hook's position and velocity in the
inertial frame E (local NED at attach time), ``n_sub`` RK4 sub-steps of the load over the JSBSim step (hooks
moving at their velocity), then each hook's force in body axes written into JSBSim: the RK4-weighted mean of
the stage forces, (k1 + 2 k2 + 2 k3 + k4) / 6 per sub-step, exactly the impulse the integrator gave the load,
so the momentum the hooks exchange balances to round-off. The forward hook's lateral displacement (the load
model's ACH actuator state) moves the force's ``location-y-in``.

``lock_airframe=True`` holds the airframe to its trimmed flight: JSBSim receives the constant hook forces of
the load's equilibrium at attach time instead of the swinging load's (one-way coupling), the "locked
airframe" of the regression against the isolated tunnel load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, types
from numba.experimental import structref

from conex_jsb.config import Config, load_config
from conex_jsb.frames import dcm_l_to_e, euler_from_dcm, structural_to_body
from conex_jsb.host.aircraft import HOOK_FORCE_NAMES
from conex_jsb.host.properties import AIRFRAME_RAW, Fdm, HookForce, ecef_to_ned
from conex_jsb.load.equilibrium import equilibrium_under_hooks
from conex_jsb.load.model import IX, STATE_NAMES, HookKinematics, LoadModel
from conex_jsb.sim.integrate import OK, advance
from conex_jsb.units import IN_PER_FT, ft_to_in, in_to_ft

HOOK_LOCATION_RAW = ("fwd_x_in", "fwd_y_in", "fwd_z_in", "rear_x_in", "rear_y_in", "rear_z_in")
RAW_NAMES = AIRFRAME_RAW + HOOK_LOCATION_RAW   # what a step reads: the airframe, then the hooks' locations
RX = {n: i for i, n in enumerate(RAW_NAMES)}
N_RAW = len(RAW_NAMES)
WRITE_NAMES = ("fwd_magnitude_lb", "fwd_dir_x", "fwd_dir_y", "fwd_dir_z",
               "rear_magnitude_lb", "rear_dir_x", "rear_dir_y", "rear_dir_z", "fwd_y_in")   # what a step writes
N_WRITE = len(WRITE_NAMES)
W_FWD_Y_IN = WRITE_NAMES.index("fwd_y_in")
W_MAGNITUDE_LB = tuple(WRITE_NAMES.index(f"{h}_magnitude_lb") for h in ("fwd", "rear"))   # per hook
W_DIR = tuple(WRITE_NAMES.index(f"{h}_dir_x") for h in ("fwd", "rear"))                   # then dir_y, dir_z
N_HOOK_STATE = IX["y_hook_fwd_ft"]    # the ACH actuator state
Y_CMD_LIMIT_FT = 20.0                  # choice: reject absurd ACH commands (the actuator's own limit is config)
R_ECEF, R_V_ECEF, R_OMEGA_B = RX["ecef_x_ft"], RX["v_ecef_x_fps"], RX["p_b_radps"]
R_LAT, R_LON, R_PHI, R_THETA, R_PSI = RX["lat_geod_rad"], RX["lon_rad"], RX["phi_rad"], RX["theta_rad"], RX["psi_rad"]
R_CG, R_HOOK = RX["cg_x_in"], RX["fwd_x_in"]
if [RX[n] for n in ("ecef_z_ft", "v_ecef_z_fps", "r_b_radps", "cg_z_in", "rear_z_in")] != \
        [R_ECEF + 2, R_V_ECEF + 2, R_OMEGA_B + 2, R_CG + 2, R_HOOK + 5]:
    raise AssertionError("the raw vectors of RAW_NAMES must be consecutive")
if [WRITE_NAMES.index(f"{h}_dir_z") for h in ("fwd", "rear")] != [i + 2 for i in W_DIR]:
    raise AssertionError("each hook's force direction in WRITE_NAMES must be consecutive (x, y, z)")


@njit(cache=True)
def hook_kinematics_kernel(raw, T_ne, r0_ecef_ft, y0_fwd_in, r_hook, v_hook, lat_axis, R_eb):
    """From the raw airframe values (AIRFRAME_RAW order, then hook locations): each hook's position and
    velocity in E (the forward hook without its ACH offset), the forward hook's lateral axis, body -> E."""
    R_nb = dcm_l_to_e(raw[R_PSI], raw[R_THETA], raw[R_PHI])
    R_eb[:, :] = T_ne @ ecef_to_ned(raw[R_LAT], raw[R_LON]).T @ R_nb
    r_e = T_ne @ (raw[R_ECEF:R_ECEF + 3] - r0_ecef_ft)
    v_e = T_ne @ raw[R_V_ECEF:R_V_ECEF + 3]
    w = raw[R_OMEGA_B:R_OMEGA_B + 3]
    cg = raw[R_CG:R_CG + 3]
    for h in range(2):
        loc = raw[R_HOOK + 3 * h:R_HOOK + 3 * h + 3]
        rb = structural_to_body(loc, cg, np.empty(3))
        rb /= IN_PER_FT
        if h == 0:
            rb[1] -= (loc[1] - y0_fwd_in) / IN_PER_FT
        wxr = np.empty(3)
        wxr[0] = w[1] * rb[2] - w[2] * rb[1]
        wxr[1] = w[2] * rb[0] - w[0] * rb[2]
        wxr[2] = w[0] * rb[1] - w[1] * rb[0]
        r_hook[h, :] = r_e + R_eb @ rb
        v_hook[h, :] = v_e + R_eb @ wxr
    lat_axis[:] = R_eb[:, 1]


@structref.register
class CoupledBuffersType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class CoupledBuffers(structref.StructRefProxy):
    """What one coupled step reads and writes, by name (numba structref: the step's kernel call unboxes one
    object, about 6 us, where the load parameters as a NamedTuple cost about 38 us a call). Its arrays are
    the caller's: the kernel writes into them, the caller reads them.

    kp (KernelParams); x (N_STATES,) load state; length_ft (4,); raw (N_RAW,) RAW_NAMES; T_ne (3, 3) ECEF ->
    E; r0_ecef_ft (3,) origin of E; y0_fwd_in forward hook's structural y at attach; locked (bool);
    F_lock_e_lb (2, 3) forces written when locked; wind_e_fps (3,); out: r_hook_e_ft, v_hook_e_fps
    (2, 3) hooks at the step's start, lat_axis_e (3,), F_avg_e_lb (2, 3) step-mean hook forces, impulse_e_lbs
    (3,) accumulated impulse on the airframe, write (N_WRITE,) WRITE_NAMES."""


structref.define_proxy(CoupledBuffers, CoupledBuffersType,
                       ["kp", "x", "length_ft", "raw", "T_ne", "r0_ecef_ft", "y0_fwd_in", "locked", "F_lock_e_lb",
                        "wind_e_fps", "r_hook_e_ft", "v_hook_e_fps", "lat_axis_e", "F_avg_e_lb",
                        "impulse_e_lbs", "write"])


@njit(cache=True)
def _new_buffers(kp, x, length_ft, raw, T_ne, r0_ecef_ft, y0_fwd_in, locked, F_lock_e_lb, wind_e_fps,
                 r_hook_e_ft, v_hook_e_fps, lat_axis_e, F_avg_e_lb, impulse_e_lbs, write):
    """A :class:`CoupledBuffers` built in compiled code (cached; the proxy's own constructor compiles anew in
    every process, about 3 s)."""
    return CoupledBuffers(kp, x, length_ft, raw, T_ne, r0_ecef_ft, y0_fwd_in, locked, F_lock_e_lb, wind_e_fps,
                          r_hook_e_ft, v_hook_e_fps, lat_axis_e, F_avg_e_lb, impulse_e_lbs, write)


@njit(cache=True)
def coupled_step_kernel(b, dt_s, y_cmd_ft, n_sub):
    """One coupled step on the buffers ``b`` (:class:`CoupledBuffers`): hook kinematics from ``b.raw``,
    ``n_sub`` RK4 sub-steps of the load (the hooks moving at their velocity), the RK4-weighted mean hook
    force over the step (E), the force on the airframe times dt added to the impulse, and what JSBSim
    receives: the sub-steps are the load's one stepping loop (conex_jsb.sim.integrate.advance) with the hooks
    moving. ``b.x`` is advanced in place. Returns (the state stayed finite, the hooks' free-stream airspeed)."""
    R_eb = np.empty((3, 3))
    hook_kinematics_kernel(b.raw, b.T_ne, b.r0_ecef_ft, b.y0_fwd_in, b.r_hook_e_ft, b.v_hook_e_fps, b.lat_axis_e,
                           R_eb)
    v_hook = b.v_hook_e_fps
    va = 0.5 * (v_hook[0] + v_hook[1]) - b.wind_e_fps
    airspeed = math.sqrt(va[0] ** 2 + va[1] ** 2 + va[2] ** 2)
    x, wind = b.x, b.wind_e_fps
    steps_y, steps_v = np.full(n_sub + 1, y_cmd_ft), np.full(n_sub + 1, airspeed)
    _, status, _ = advance(x, 0, n_sub, dt_s / n_sub, 1, steps_y, steps_v, wind, b.r_hook_e_ft, b.lat_axis_e,
                           b.length_ft, b.kp, np.full(3, np.inf), np.empty(0, dtype=np.int64), np.empty((0, 0)),
                           np.empty((0, 0)), 0, hook_v_e_fps=v_hook, wind_e_fps=wind, hook_force_mean_out=b.F_avg_e_lb)
    F_w = b.F_lock_e_lb if b.locked else b.F_avg_e_lb
    out = b.write
    for hk in range(2):
        fb = R_eb.T @ F_w[hk]
        mag = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
        out[W_MAGNITUDE_LB[hk]] = mag
        for i in range(3):
            out[W_DIR[hk] + i] = fb[i] / mag if mag > 0.0 else (1.0 if i == 2 else 0.0)
    out[W_FWD_Y_IN] = b.y0_fwd_in + IN_PER_FT * (0.0 if b.locked else x[N_HOOK_STATE])
    for i in range(3):
        b.impulse_e_lbs[i] += (F_w[0, i] + F_w[1, i]) * dt_s
    return status == OK, airspeed


def _buffer_property(attr: str, shape: tuple[int, ...], valid, message: str, doc: str) -> property:
    """A property over the array ``attr`` that the coupled step's buffers hold: assigning checks the shape and
    ``valid(values)`` (else a ValueError, ``message`` formatted with the value and its shape) and copies the
    values in place. ``doc``: what it is, with units and frame."""
    def fset(self, value) -> None:
        v = np.array(value, dtype=float)
        if v.shape != shape or not valid(v):
            raise ValueError(message.format(value=value, shape=v.shape))
        getattr(self, attr)[:] = v
    return property(lambda self: getattr(self, attr), fset, doc=doc + " Assigning copies the values in.")


@dataclass
class HookState:
    r_e_ft: np.ndarray      # (2, 3) nominal hook positions (forward hook without its ACH offset)
    v_e_fps: np.ndarray     # (2, 3)
    lat_axis_e: np.ndarray  # (3,) body y in E: the forward hook's lateral travel


class SlungLoad:
    """The CONEX hanging from two hooks of a JSBSim aircraft."""

    def __init__(self, fdm: Fdm, hooks: tuple[str, str], cfg: Config, n_sub: int, lock_airframe: bool = False,
                 wind_e_fps=None):
        if not (isinstance(n_sub, int) and 1 <= n_sub <= 1000):
            raise ValueError(f"n_sub = {n_sub!r} is out of range; allowed: integer 1 .. 1000")
        if len(hooks) != 2:
            raise ValueError(f"hooks = {hooks!r} must name two external forces: forward, then rear")
        self.fdm, self.cfg, self.n_sub = fdm, cfg, n_sub
        self.lock_airframe = bool(lock_airframe)
        self.hooks = [HookForce(fdm, n) for n in hooks]
        self._y0_in = float(self.hooks[0].location_struct_in()[1])
        r0_ecef, T_ne = fdm.set_origin()
        self._T_ne, self._r0_ecef = np.array(T_ne, dtype=float), np.array(r0_ecef, dtype=float)
        self.locked_hook_force_e_lb = np.zeros((2, 3))
        self._wind_e_fps = np.zeros(3) if wind_e_fps is None else np.array(wind_e_fps, dtype=float)
        self._r_hook, self._v_hook, self._lat, self._F_avg = np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3), \
            np.zeros((2, 3))
        self.impulse_on_airframe_e_lbs = np.zeros(3)     # lb s the hooks gave the airframe, E
        self._write = np.zeros(N_WRITE)
        loc, force = ("x_in", "y_in", "z_in"), ("magnitude_lb", "dir_x", "dir_y", "dir_z")
        h0, h1 = self.hooks
        self._read_nodes = fdm.logical_nodes(AIRFRAME_RAW) + h0.nodes(*loc) + h1.nodes(*loc)    # RAW_NAMES
        self._write_nodes = h0.nodes(*force) + h1.nodes(*force) + h0.nodes("y_in")            # WRITE_NAMES
        self._raw = np.empty(N_RAW)
        self._getters = [n.get_double_value for n in self._read_nodes]     # bound once: ~0.1 us a call saved
        self._setters = [n.set_double_value for n in self._write_nodes]
        hs = self.hook_state()
        self.model = LoadModel(cfg, HookKinematics(hs.r_e_ft, hs.v_e_fps, hs.lat_axis_e))
        self._length_ft = self.model.length_ft.astype(float).copy()
        self._x = np.zeros(len(STATE_NAMES))
        self.x = self.equilibrium_state()
        self.y_cmd_ft = 0.0
        self.time_s = 0.0
        self.airspeed_fps = self.hook_airspeed_fps(hs)
        self.last_hook_force_e_lb = self.outputs().hook_force_e_lb
        self.locked_hook_force_e_lb[:] = self.last_hook_force_e_lb
        self.write_hook_forces(self.last_hook_force_e_lb, 0.0 if lock_airframe else self.x[IX["y_hook_fwd_ft"]])
        self._buffers = _new_buffers(
            self.model.params, self._x, self._length_ft, self._raw, self._T_ne, self._r0_ecef, self._y0_in,
            self.lock_airframe, self.locked_hook_force_e_lb, self._wind_e_fps, self._r_hook,
            self._v_hook, self._lat, self._F_avg, self.impulse_on_airframe_e_lbs, self._write)

    @classmethod
    def attach(cls, fdm: Fdm, hooks: tuple[str, str] = HOOK_FORCE_NAMES, cfg: Config | None = None,
               n_sub: int = 4, lock_airframe: bool = False, wind_e_fps=None) -> "SlungLoad":
        """Hang the load from ``hooks`` of ``fdm`` (initialised, e.g. trimmed) in its static equilibrium in the
        sling at the aircraft's present velocity, in the steady wind ``wind_e_fps`` (E, ft/s; default none).
        ``lock_airframe``: see the module doc."""
        return cls(fdm, tuple(hooks), cfg or load_config(), n_sub, lock_airframe, wind_e_fps)

    x = _buffer_property("_x", (len(STATE_NAMES),), lambda v: True,
                         f"x must hold {len(STATE_NAMES)} states ({', '.join(STATE_NAMES)}), got shape {{shape}}",
                         "The load state (STATE_TABLE order, internal units).")
    wind_e_fps = _buffer_property("_wind_e_fps", (3,), lambda v: np.all(np.isfinite(v)),
                                  "wind_e_fps = {value!r} must be 3 finite numbers (ft/s, E frame)",
                                  "The wind (air velocity) in E, ft/s: the load's aerodynamics see the hooks' "
                                  "motion relative to it.")
    length_ft = _buffer_property("_length_ft", (4,), lambda v: np.all(np.isfinite(v)) and not np.any(v <= 0.0),
                                 "length_ft = {value!r} must be 4 finite positive lengths (ft), cables 1..4",
                                 "Unstretched lengths of cables 1..4 (ft); a cable-length controller sets them "
                                 "between steps.")

    # --- kinematics -----------------------------------------------------------------------------------
    def _read_raw(self) -> np.ndarray:
        self._raw[:] = [g() for g in self._getters]
        return self._raw

    def _kinematics(self):
        """(raw values, hook positions, hook velocities, lateral axis, body -> E) now (hook_kinematics_kernel)."""
        raw, r, v, lat, R = self._read_raw(), np.empty((2, 3)), np.empty((2, 3)), np.empty(3), np.empty((3, 3))
        hook_kinematics_kernel(raw, self._T_ne, self._r0_ecef, self._y0_in, r, v, lat, R)
        return raw, r, v, lat, R

    def hook_state(self) -> HookState:
        """Each hook's inertial position and velocity (E) from the airframe state now."""
        return HookState(*self._kinematics()[1:4])

    def aircraft_state_e(self) -> dict[str, float]:
        """The airframe now in the measured-run format's aircraft quantities (internal units): c.g. position
        ``ac_x..ac_z`` and velocity ``ac_vx..ac_vz`` in E, attitude of B relative to E ``ac_phi, ac_theta,
        ac_psi`` (3-2-1), body rates ``ac_p, ac_q, ac_r``."""
        raw, *_, R = self._kinematics()
        r_e = self._T_ne @ (raw[R_ECEF:R_ECEF + 3] - self._r0_ecef)
        v_e = self._T_ne @ raw[R_V_ECEF:R_V_ECEF + 3]
        psi, theta, phi = euler_from_dcm(R)
        out = {f"ac_{a}": float(r_e[i]) for i, a in enumerate("xyz")}
        out.update({f"ac_v{a}": float(v_e[i]) for i, a in enumerate("xyz")})
        out.update(ac_phi=phi, ac_theta=theta, ac_psi=psi)
        out.update({f"ac_{a}": float(raw[R_OMEGA_B + i]) for i, a in enumerate("pqr")})
        return out

    def hook_stations_b_ft(self) -> np.ndarray:
        """(2, 3) forward and rear hook stations from the aircraft c.g. now, body axes B (ft; the forward hook
        at its zero-command lateral position)."""
        raw = self._read_raw()
        cg = raw[R_CG:R_CG + 3]
        st = np.empty((2, 3))
        for h in range(2):
            loc = raw[R_HOOK + 3 * h:R_HOOK + 3 * h + 3]
            at = loc.copy()
            if h == 0:
                at[1] = self._y0_in   # the forward hook at its zero-command lateral position
            st[h] = in_to_ft(structural_to_body(at, cg, np.empty(3)))
        return st

    def hook_airspeed_fps(self, hs: HookState) -> float:
        """The free-stream airspeed at the hooks (what the tunnel's airspeed is to the isolated load)."""
        return float(np.linalg.norm(hs.v_e_fps.mean(axis=0) - self.wind_e_fps))

    def equilibrium_state(self) -> np.ndarray:
        """The load at rest relative to the hooks at the aircraft's present velocity (steady flight)."""
        hs = self.hook_state()
        return equilibrium_under_hooks(self.cfg, hs.r_e_ft, hs.v_e_fps, self.wind_e_fps)

    def perturb(self, deltas: dict[str, float]) -> None:
        """Add ``deltas`` (state name -> value, internal units) to the load state, keeping the load's
        inertial velocity: (u, v, w) are body components, so an attitude change alone would otherwise turn
        the flight velocity with the box (in the tunnel, where the box is at rest, it makes no difference)."""
        for name in deltas:
            if name not in IX:
                raise ValueError(f"perturbation of unknown state '{name}'; allowed: {', '.join(STATE_NAMES)}")
        att = slice(IX["psi_rad"], IX["phi_rad"] + 1)
        vel = slice(IX["u_fps"], IX["w_fps"] + 1)
        v_e = dcm_l_to_e(*self.x[att]) @ self.x[vel]
        for name, value in deltas.items():
            self.x[IX[name]] += value
        if not any(n in deltas for n in ("u_fps", "v_fps", "w_fps")):
            self.x[vel] = dcm_l_to_e(*self.x[att]).T @ v_e

    # --- stepping -------------------------------------------------------------------------------------
    def write_hook_forces(self, F_e_lb: np.ndarray, y_hook_fwd_ft: float) -> None:
        """Write the hook forces (2, 3) given in E (lb) and the forward hook's lateral offset (ft) into JSBSim
        by property name (outside the coupled step's bound nodes)."""
        R_eb = self.fdm.airframe_state().R_eb
        for h, F in zip(self.hooks, F_e_lb):
            h.set_force_b_lb(R_eb.T @ F)
        self.hooks[0].set_location_y_in(self._y0_in + ft_to_in(y_hook_fwd_ft))

    def step(self, y_cmd_ft: float | None = None) -> np.ndarray:
        """Advance the load over the coming JSBSim step and write the hook forces; call before ``fdm.run()``.
        Returns the step-averaged hook forces (2, 3) in E (lb)."""
        if y_cmd_ft is not None:
            if not (math.isfinite(y_cmd_ft) and abs(y_cmd_ft) <= Y_CMD_LIMIT_FT):
                raise ValueError(f"y_cmd_ft = {y_cmd_ft!r} is out of range; allowed: -{Y_CMD_LIMIT_FT:g} .. "
                                 f"{Y_CMD_LIMIT_FT:g} ft")
            self.y_cmd_ft = float(y_cmd_ft)
        dt = self.fdm.dt_s
        self._read_raw()
        x_prev = self._x.copy()
        finite, airspeed = coupled_step_kernel(self._buffers, dt, float(self.y_cmd_ft), self.n_sub)
        if not finite:
            bad = self._x.copy()
            self._x[:] = x_prev
            raise FloatingPointError(f"slung-load state diverged at t = {self.time_s:.3f} s: {bad}")
        for setter, value in zip(self._setters, self._write.tolist()):
            setter(value)
        self.airspeed_fps = float(airspeed)
        self.time_s += dt
        self.last_hook_force_e_lb = F = self._F_avg.copy()
        self._hooks_dirty = True
        return F

    _hooks_dirty = False

    def _sync_model_hooks(self) -> None:
        """The model's hook kinematics at the end of the last step (for outputs())."""
        if self._hooks_dirty:
            dt = self.fdm.dt_s
            self.model.hooks = HookKinematics(self._r_hook + self._v_hook * dt, self._v_hook.copy(),
                                              self._lat.copy())
            self._hooks_dirty = False

    def outputs(self):
        """The load model's measured quantities now (docs/model.md), internal units."""
        self._sync_model_hooks()
        return self.model.outputs(self.x, (self.y_cmd_ft, self.airspeed_fps), self.wind_e_fps, self._length_ft)

    def momentum_e_lbs(self) -> np.ndarray:
        return self.model.params.mass_slug * (dcm_l_to_e(self.x[IX["psi_rad"]], self.x[IX["theta_rad"]],
                                                          self.x[IX["phi_rad"]]) @ self.x[IX["u_fps"]:IX["w_fps"] + 1])
