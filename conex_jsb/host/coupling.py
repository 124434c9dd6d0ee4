"""Two-way coupling of the slung load (conex_jsb.load.model.LoadModel) with any JSBSim aircraft that
declares its cargo hooks as BODY-frame ``<external_reactions>`` forces.

Usage::

    fdm = Fdm.load("ch47")                       # or Fdm(jsbsim_exec) for any aircraft
    ...trim, run_ic...
    load = SlungLoad.attach(fdm, hooks=("hook_fwd", "hook_aft"), cfg=load_config("conex-2k"))
    for _ in range(n):
        load.step()                              # advance the load over the coming JSBSim step, write hook forces
        fdm.run()

Each :meth:`SlungLoad.step`: read the airframe state, compute each hook's position and velocity in the
inertial frame E (local NED at attach time), advance the load over one JSBSim step with ``n_sub``
RK4 sub-steps (hooks moving at their velocity), then write each hook's force, averaged over the step
(trapezoidal over the sub-steps, so the impulse matches the load's) and rotated into body axes, into
JSBSim. The forward hook's lateral displacement (the load model's ACH actuator state) moves the JSBSim
force's ``location-y-in``.

The step-averaged force is the RK4-weighted mean of the hook forces at the RK4 stages, (k1 + 2 k2 + 2 k3 +
k4) / 6 per sub-step: exactly the impulse the integrator gave the load, so the momentum the hooks exchange
balances to round-off. The whole step (frames, hook kinematics, sub-steps, body-axis forces) is one numba
call; the airframe is read and the hooks written through JSBSim property nodes bound (and checked to exist)
at attach time.

``lock_airframe=True`` holds the airframe to its trimmed flight: JSBSim receives the constant hook forces
of the load's equilibrium at attach time instead of the swinging load's (one-way coupling). This is the
"locked airframe" of the regression against the isolated tunnel load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from conex_jsb.config import Config, load_config
from conex_jsb.frames import dcm_l_to_e
from conex_jsb.host.aircraft import HOOK_FORCE_NAMES
from conex_jsb.host.properties import AIRFRAME_RAW, Fdm, HookForce
from conex_jsb.load.equilibrium import static_equilibrium
from conex_jsb.load.model import IX, STATE_NAMES, HookKinematics, LoadModel, rk4_step_inplace, rk4_work

_kernel_cache_checked = False


def _drop_stale_kernel_cache() -> None:
    """numba's cache of this module's kernels holds the core kernels (conex_jsb/load, frames) compiled into
    them, but numba only checks this file's timestamp: when the core's source changes, drop our cache
    files so they are rebuilt against the new core (a stamp of the core's sources is kept beside them).

    Run once per process before the first kernel call (numba reads its cache files at that call, not at
    import), so importing this module has no side effect."""
    global _kernel_cache_checked
    if _kernel_cache_checked:
        return
    _kernel_cache_checked = True
    import hashlib
    from pathlib import Path
    here = Path(__file__).resolve()
    core = sorted((here.parents[1] / "load").glob("*.py")) + [here.parents[1] / "frames.py"]
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in core)).hexdigest()
    cache = here.parent / "__pycache__"
    stamp = cache / "coupling.core-stamp"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in cache.glob("coupling.*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:          # a read-only install: numba then caches elsewhere or not at all
        pass


N_RAW = len(AIRFRAME_RAW) + 6          # airframe state, then the two hooks' structural locations (in)
N_WRITE = 9                            # fwd: |F|, ux, uy, uz; rear: |F|, ux, uy, uz; fwd location-y-in
N_HOOK_STATE = IX["y_hook_fwd_ft"]    # the ACH actuator state
Y_CMD_LIMIT_FT = 20.0                  # choice: reject absurd ACH commands (the actuator's own limit is config)


def _rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def _ecef_to_ned(lat, lon):
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    t = np.empty((3, 3))
    t[0, 0], t[0, 1], t[0, 2] = -sl * co, -sl * so, cl
    t[1, 0], t[1, 1], t[1, 2] = -so, co, 0.0
    t[2, 0], t[2, 1], t[2, 2] = -cl * co, -cl * so, -sl
    return t


@njit(cache=True)
def hook_kinematics_kernel(raw, T_ne, r0_ecef_ft, y0_fwd_in, r_hook, v_hook, lat_axis, R_eb):
    """From the raw airframe values (AIRFRAME_RAW order, then hook locations): each hook's position and
    velocity in E (the forward hook without its ACH offset), the forward hook's lateral axis, body -> E."""
    R_nb = dcm_l_to_e(raw[10], raw[9], raw[8])
    R_eb[:, :] = T_ne @ _ecef_to_ned(raw[6], raw[7]).T @ R_nb
    r_e = T_ne @ (raw[0:3] - r0_ecef_ft)
    v_e = T_ne @ raw[3:6]
    w = raw[11:14]
    for h in range(2):
        loc = raw[17 + 3 * h:20 + 3 * h]
        rb = np.empty(3)
        rb[0] = -(loc[0] - raw[14]) / 12.0
        rb[1] = (loc[1] - raw[15]) / 12.0
        rb[2] = -(loc[2] - raw[16]) / 12.0
        if h == 0:
            rb[1] -= (loc[1] - y0_fwd_in) / 12.0
        wxr = np.empty(3)
        wxr[0] = w[1] * rb[2] - w[2] * rb[1]
        wxr[1] = w[2] * rb[0] - w[0] * rb[2]
        wxr[2] = w[0] * rb[1] - w[1] * rb[0]
        r_hook[h, :] = r_e + R_eb @ rb
        v_hook[h, :] = v_e + R_eb @ wxr
    lat_axis[:] = R_eb[:, 1]


# packed buffers of the hot path (fewer arguments to unbox per call): constants, then per-step work
C_TNE, C_R0, C_Y0, C_LOCKED, C_FLOCK, C_WIND, N_CONST = 0, 9, 12, 13, 14, 20, 23
W_RH, W_VH, W_LAT, W_FAVG, W_IMP, W_OUT = 0, 6, 12, 15, 21, 24
N_WORK = W_OUT + N_WRITE + 2


@njit(cache=True)
def coupled_step_kernel(raw, x_io, n_sub, dt_s, y_cmd_ft, length_ft, kp, const, work):
    """One coupled step: hook kinematics from ``raw``, ``n_sub`` RK4 sub-steps of the load with the hooks
    moving at their velocity, the RK4-weighted mean hook force over the step (E), the force on the airframe
    times dt added to the impulse, and what JSBSim receives (N_WRITE values), then the hooks' free-stream
    airspeed and 1.0 if the new state is finite (else 0.0). ``const``/``work`` layouts: C_*, W_*.
    The load state ``x_io`` is advanced in place (returning a new array would need numba to box it, which
    fails through the compiled entry point of a cached function); returns the finite flag."""
    x = x_io.copy()
    T_ne = const[C_TNE:C_TNE + 9].reshape((3, 3))
    wind_e_fps = const[C_WIND:C_WIND + 3]
    locked = const[C_LOCKED] != 0.0
    r_hook = work[W_RH:W_RH + 6].reshape((2, 3))
    v_hook = work[W_VH:W_VH + 6].reshape((2, 3))
    lat_axis = work[W_LAT:W_LAT + 3]
    F_avg_e_lb = work[W_FAVG:W_FAVG + 6].reshape((2, 3))
    out = work[W_OUT:W_OUT + N_WRITE + 2]
    R_eb = np.empty((3, 3))
    hook_kinematics_kernel(raw, T_ne, const[C_R0:C_R0 + 3], const[C_Y0], r_hook, v_hook, lat_axis, R_eb)
    va = 0.5 * (v_hook[0] + v_hook[1]) - wind_e_fps
    airspeed = math.sqrt(va[0] ** 2 + va[1] ** 2 + va[2] ** 2)
    n = x.shape[0]
    rk4 = rk4_work(n)
    h = dt_s / n_sub
    F_avg_e_lb[:, :] = 0.0
    for k in range(n_sub):
        r0 = r_hook + v_hook * (k * h)
        rk4_step_inplace(x, h, y_cmd_ft, airspeed, wind_e_fps, r0, v_hook, lat_axis, length_ft, kp, rk4)
        F_avg_e_lb += rk4.hook_force_sum_e_lb / (6.0 * n_sub)
    F_w = const[C_FLOCK:C_FLOCK + 6].reshape((2, 3)) if locked else F_avg_e_lb
    for hk in range(2):
        fb = R_eb.T @ F_w[hk]
        mag = math.sqrt(fb[0] ** 2 + fb[1] ** 2 + fb[2] ** 2)
        out[4 * hk] = mag
        if mag > 0.0:
            out[4 * hk + 1], out[4 * hk + 2], out[4 * hk + 3] = fb[0] / mag, fb[1] / mag, fb[2] / mag
        else:
            out[4 * hk + 1], out[4 * hk + 2], out[4 * hk + 3] = 0.0, 0.0, 1.0
    out[8] = const[C_Y0] + 12.0 * (0.0 if locked else x[N_HOOK_STATE])
    out[9] = airspeed
    for i in range(3):
        work[W_IMP + i] += (F_w[0, i] + F_w[1, i]) * dt_s
    finite = 1.0
    for i in range(n):
        if not math.isfinite(x[i]):
            finite = 0.0
    out[10] = finite
    x_io[:] = x
    return finite


def _entry_point(dispatcher, args):
    """The compiled function for these argument types, called without numba's per-call type dispatch
    (~15 us of the ~40 us a coupled step costs); the dispatcher itself if numba does not expose it."""
    try:
        from numba import typeof
        return dispatcher.overloads[tuple(typeof(a) for a in args)].entry_point
    except (AttributeError, KeyError, TypeError):
        return dispatcher


@dataclass
class HookState:
    r_e_ft: np.ndarray      # (2, 3) nominal hook positions (forward hook without its ACH offset)
    v_e_fps: np.ndarray     # (2, 3)
    lat_axis_e: np.ndarray  # (3,) body y in E: the forward hook's lateral travel


class SlungLoad:
    """The CONEX hanging from two hooks of a JSBSim aircraft."""

    def __init__(self, fdm: Fdm, hooks: tuple[str, str], cfg: Config, n_sub: int, x0: np.ndarray | None,
                 wind_e_fps: np.ndarray | None, lock_airframe: bool = False):
        if not (isinstance(n_sub, int) and 1 <= n_sub <= 1000):
            raise ValueError(f"n_sub = {n_sub!r} is out of range; allowed: integer 1 .. 1000")
        if len(hooks) != 2:
            raise ValueError(f"hooks = {hooks!r} must name two external forces: forward, then rear")
        _drop_stale_kernel_cache()     # before this module's kernels are first called (and their cache read)
        self.fdm, self.cfg, self.n_sub = fdm, cfg, n_sub
        self.lock_airframe = bool(lock_airframe)
        self.hooks = [HookForce(fdm, n) for n in hooks]
        self._const, self._work = np.zeros(N_CONST), np.zeros(N_WORK)
        c, w = self._const, self._work
        self._y0_in = float(self.hooks[0].location_struct_in()[1])
        c[C_Y0] = self._y0_in
        c[C_LOCKED] = 1.0 if self.lock_airframe else 0.0
        fdm.set_origin()
        r0, T_ne = fdm._origin
        self._T_ne, self._r0_ecef = c[C_TNE:C_TNE + 9].reshape(3, 3), c[C_R0:C_R0 + 3]
        self._T_ne[:], self._r0_ecef[:] = T_ne, r0
        self.locked_hook_force_e_lb = c[C_FLOCK:C_FLOCK + 6].reshape(2, 3)
        self._wind_e_fps = c[C_WIND:C_WIND + 3]
        self._r_hook, self._v_hook = w[W_RH:W_RH + 6].reshape(2, 3), w[W_VH:W_VH + 6].reshape(2, 3)
        self._lat, self._F_avg = w[W_LAT:W_LAT + 3], w[W_FAVG:W_FAVG + 6].reshape(2, 3)
        self.impulse_on_airframe_e_lbs = w[W_IMP:W_IMP + 3]     # lb s the hooks gave the airframe, E
        self._out = w[W_OUT:]
        self._read_nodes = fdm.logical_nodes(AIRFRAME_RAW) + self.hooks[0].location_nodes() \
            + self.hooks[1].location_nodes()
        self._write_nodes = self.hooks[0].force_nodes()[:4] + self.hooks[1].force_nodes()[:4] \
            + self.hooks[0].force_nodes()[4:]
        self._raw = np.empty(N_RAW)
        self._getters = [n.get_double_value for n in self._read_nodes]     # bound once: ~0.1 us a call saved
        self._setters = [n.set_double_value for n in self._write_nodes]
        self._kernel = coupled_step_kernel      # replaced by the compiled entry point after the first step
        if wind_e_fps is not None:
            self.wind_e_fps = wind_e_fps
        hs = self.hook_state()
        self.model = LoadModel(cfg, HookKinematics(hs.r_e_ft, hs.v_e_fps, hs.lat_axis_e))
        self._length_ft = self.model.length_ft.astype(float).copy()
        self.x = self.equilibrium_state() if x0 is None else np.asarray(x0, dtype=float).copy()
        self.y_cmd_ft = 0.0
        self.time_s = 0.0
        self.airspeed_fps = self._hook_airspeed_fps(hs)
        self.last_hook_force_e_lb = self.outputs().hook_force_e_lb
        self.locked_hook_force_e_lb[:] = self.last_hook_force_e_lb
        self._write_slow(self.last_hook_force_e_lb)

    @classmethod
    def attach(cls, fdm: Fdm, hooks: tuple[str, str] = HOOK_FORCE_NAMES, cfg: Config | None = None,
               n_sub: int = 4, x0: np.ndarray | None = None, wind_e_fps: np.ndarray | None = None,
               lock_airframe: bool = False) -> "SlungLoad":
        """Hang the load from ``hooks`` of ``fdm`` (initialised, e.g. trimmed). ``x0`` defaults to the static
        equilibrium in the sling at the aircraft's present velocity. ``lock_airframe``: see the module doc."""
        return cls(fdm, tuple(hooks), cfg or load_config("conex-2k"), n_sub, x0, wind_e_fps, lock_airframe)

    @property
    def x(self) -> np.ndarray:
        """The load state (STATE_TABLE order, internal units); assigning converts to a float64 copy."""
        return self._x

    @x.setter
    def x(self, value) -> None:
        v = np.array(value, dtype=float)
        if v.shape != (len(STATE_NAMES),):
            raise ValueError(f"x must hold {len(STATE_NAMES)} states ({', '.join(STATE_NAMES)}), got shape {v.shape}")
        self._x = v

    @property
    def wind_e_fps(self) -> np.ndarray:
        """The wind (air velocity) in E, ft/s: the load's aerodynamics see the hooks' motion relative to it."""
        return self._wind_e_fps

    @wind_e_fps.setter
    def wind_e_fps(self, value) -> None:
        v = np.asarray(value, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"wind_e_fps = {value!r} must be 3 finite numbers (ft/s, E frame)")
        self._wind_e_fps[:] = v

    @property
    def length_ft(self) -> np.ndarray:
        """Unstretched lengths of cables 1..4 (ft); a cable-length controller sets them between steps."""
        return self._length_ft

    @length_ft.setter
    def length_ft(self, value) -> None:
        v = np.asarray(value, dtype=float)
        if v.shape != (4,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
            raise ValueError(f"length_ft = {value!r} must be 4 finite positive lengths (ft), cables 1..4")
        self._length_ft[:] = v

    # --- kinematics -----------------------------------------------------------------------------------
    def _read_raw(self) -> np.ndarray:
        self._raw[:] = [g() for g in self._getters]
        return self._raw

    def hook_state(self) -> HookState:
        """Each hook's inertial position and velocity (E) from the airframe state now."""
        r, v, lat, R = np.empty((2, 3)), np.empty((2, 3)), np.empty(3), np.empty((3, 3))
        hook_kinematics_kernel(self._read_raw(), self._T_ne, self._r0_ecef, self._y0_in, r, v, lat, R)
        return HookState(r, v, lat)

    def _hook_airspeed_fps(self, hs: HookState) -> float:
        """The free-stream airspeed at the hooks (what the tunnel's airspeed is to the isolated load)."""
        return float(np.linalg.norm(hs.v_e_fps.mean(axis=0) - self.wind_e_fps))

    def equilibrium_state(self) -> np.ndarray:
        """The load at rest relative to the hooks at the aircraft's present velocity (steady flight)."""
        hs = self.hook_state()
        v_air_e = hs.v_e_fps.mean(axis=0) - self.wind_e_fps
        V = float(np.linalg.norm(v_air_e))
        psi = math.atan2(v_air_e[1], v_air_e[0]) if V > 1e-3 else 0.0  # below 1e-3 ft/s: hover, box nose north
        Rz = _rot_z(psi)
        centre = hs.r_e_ft[0]
        # hooks in a frame aligned with the air-relative path; C order (an F-order array is another numba
        # specialisation of the core kernels)
        rel_h = np.ascontiguousarray((Rz.T @ (hs.r_e_ft - centre).T).T)
        tunnel = LoadModel(self.cfg, HookKinematics.fixed(rel_h))
        xh = static_equilibrium(tunnel, V)
        x = xh.copy()
        x[IX["psi_rad"]] += psi
        x[IX["x_ft"]:IX["z_ft"] + 1] = centre + Rz @ xh[IX["x_ft"]:IX["z_ft"] + 1]
        R = dcm_l_to_e(x[IX["psi_rad"]], x[IX["theta_rad"]], x[IX["phi_rad"]])
        x[IX["u_fps"]:IX["w_fps"] + 1] = R.T @ hs.v_e_fps.mean(axis=0)
        x[IX["p_radps"]:IX["r_radps"] + 1] = 0.0
        return x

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
    def _write_slow(self, F_e: np.ndarray) -> None:
        R_eb = self.fdm.airframe_state().R_eb
        for h, F in zip(self.hooks, F_e):
            h.set_force_b_lb(R_eb.T @ F)
        self.hooks[0].set_location_y_in(self._y0_in + (0.0 if self.lock_airframe else
                                                       12.0 * self.x[IX["y_hook_fwd_ft"]]))

    def step(self, y_cmd_ft: float | None = None) -> np.ndarray:
        """Advance the load over the coming JSBSim step and write the hook forces; call before ``fdm.run()``.
        Returns the step-averaged hook forces (2, 3) in E (lb)."""
        if y_cmd_ft is not None:
            if not (math.isfinite(y_cmd_ft) and abs(y_cmd_ft) <= Y_CMD_LIMIT_FT):
                raise ValueError(f"y_cmd_ft = {y_cmd_ft!r} is out of range; allowed: -{Y_CMD_LIMIT_FT:g} .. "
                                 f"{Y_CMD_LIMIT_FT:g} ft")
            self.y_cmd_ft = float(y_cmd_ft)
        dt = self.fdm.dt_s
        out = self._out
        args = (self._read_raw(), self._x, self.n_sub, dt, float(self.y_cmd_ft), self._length_ft, self.model.params,
                self._const, self._work)
        x_prev = self._x.copy()
        finite = self._kernel(*args)
        if self._kernel is coupled_step_kernel:
            self._kernel = _entry_point(coupled_step_kernel, args)
        if finite != 1.0:
            bad = self._x.copy()
            self._x[:] = x_prev
            raise FloatingPointError(f"slung-load state diverged at t = {self.time_s:.3f} s: {bad}")
        for setter, value in zip(self._setters, out[:N_WRITE].tolist()):
            setter(value)
        self.airspeed_fps = float(out[N_WRITE])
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
        """The load model's measured quantities now (MODEL.md), internal units."""
        self._sync_model_hooks()
        return self.model.outputs(self.x, (self.y_cmd_ft, self.airspeed_fps), self.wind_e_fps, self._length_ft)

    def momentum_e_lbs(self) -> np.ndarray:
        return self.model.params.mass_slug * (dcm_l_to_e(self.x[IX["psi_rad"]], self.x[IX["theta_rad"]],
                                                          self.x[IX["phi_rad"]]) @ self.x[IX["u_fps"]:IX["w_fps"] + 1])
