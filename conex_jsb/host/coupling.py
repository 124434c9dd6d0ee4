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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from conex_jsb.config import Config, load_config
from conex_jsb.frames import dcm_l_to_e
from conex_jsb.host.properties import Fdm, HookForce
from conex_jsb.load.equilibrium import static_equilibrium
from conex_jsb.load.model import IX, HookKinematics, LoadModel

def _rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class HookState:
    r_e_ft: np.ndarray      # (2, 3) nominal hook positions (forward hook without its ACH offset)
    v_e_fps: np.ndarray     # (2, 3)
    lat_axis_e: np.ndarray  # (3,) body y in E: the forward hook's lateral travel


class SlungLoad:
    """The CONEX hanging from two hooks of a JSBSim aircraft."""

    def __init__(self, fdm: Fdm, hooks: tuple[str, str], cfg: Config, n_sub: int, x0: np.ndarray | None,
                 wind_e_fps: np.ndarray | None):
        if not (isinstance(n_sub, int) and 1 <= n_sub <= 1000):
            raise ValueError(f"n_sub = {n_sub!r} is out of range; allowed: integer 1 .. 1000")
        if len(hooks) != 2:
            raise ValueError(f"hooks = {hooks!r} must name two external forces: forward, then rear")
        self.fdm, self.cfg, self.n_sub = fdm, cfg, n_sub
        self.hooks = [HookForce(fdm, n) for n in hooks]
        self._y0_in = self.hooks[0].location_struct_in()[1]
        fdm.set_origin()
        self.wind_e_fps = np.zeros(3) if wind_e_fps is None else np.asarray(wind_e_fps, dtype=float)
        hs = self.hook_state()
        self.model = LoadModel(cfg, HookKinematics(hs.r_e_ft, hs.v_e_fps, hs.lat_axis_e))
        self.x = self.equilibrium_state() if x0 is None else np.asarray(x0, dtype=float).copy()
        self.y_cmd_ft = 0.0
        self.time_s = 0.0
        self.last_hook_force_e_lb = self.model.outputs(self.x, (0.0, self._airspeed_fps()), self.wind_e_fps
                                                       ).hook_force_e_lb
        self.impulse_on_airframe_e_lbs = np.zeros(3)
        self._write(self.last_hook_force_e_lb, self.fdm.airframe_state().R_eb)

    @classmethod
    def attach(cls, fdm: Fdm, hooks: tuple[str, str] = ("hook_fwd", "hook_aft"), cfg: Config | None = None,
               n_sub: int = 4, x0: np.ndarray | None = None, wind_e_fps: np.ndarray | None = None) -> "SlungLoad":
        """Hang the load from ``hooks`` of ``fdm`` (initialised, e.g. trimmed). ``x0`` defaults to the static
        equilibrium in the sling at the aircraft's present velocity."""
        return cls(fdm, tuple(hooks), cfg or load_config("conex-2k"), n_sub, x0, wind_e_fps)

    # --- kinematics -----------------------------------------------------------------------------------
    def hook_state(self) -> HookState:
        """Each hook's inertial position and velocity (E) from the airframe state."""
        a = self.fdm.airframe_state()
        r, v = np.empty((2, 3)), np.empty((2, 3))
        for i, h in enumerate(self.hooks):
            rb = h.position_b_ft(a.cg_struct_in)
            if i == 0:  # the nominal forward hook: remove the ACH offset the load model adds itself
                rb = rb - np.array([0.0, (h.location_struct_in()[1] - self._y0_in) / 12.0, 0.0])
            r[i] = a.r_e_ft + a.R_eb @ rb
            v[i] = a.v_e_fps + a.R_eb @ np.cross(a.omega_b_radps, rb)
        return HookState(r, v, a.R_eb[:, 1].copy())

    def _airspeed_fps(self) -> float:
        v_air = self.x[IX["u_fps"]:IX["w_fps"] + 1]
        R = dcm_l_to_e(self.x[IX["psi_rad"]], self.x[IX["theta_rad"]], self.x[IX["phi_rad"]])
        return float(np.linalg.norm(R @ v_air - self.wind_e_fps))

    def equilibrium_state(self) -> np.ndarray:
        """The load at rest relative to the hooks at the aircraft's present velocity (steady flight)."""
        hs = self.hook_state()
        v_air_e = hs.v_e_fps.mean(axis=0) - self.wind_e_fps
        V = float(np.linalg.norm(v_air_e))
        psi = math.atan2(v_air_e[1], v_air_e[0]) if V > 1e-6 else 0.0
        Rz = _rot_z(psi)
        centre = hs.r_e_ft[0]
        rel_h = (Rz.T @ (hs.r_e_ft - centre).T).T       # hooks in a frame aligned with the air-relative path
        tunnel = LoadModel(self.cfg, HookKinematics.fixed(rel_h))
        xh = static_equilibrium(tunnel, V)
        x = xh.copy()
        x[IX["psi_rad"]] += psi
        x[IX["x_ft"]:IX["z_ft"] + 1] = centre + Rz @ xh[IX["x_ft"]:IX["z_ft"] + 1]
        R = dcm_l_to_e(x[IX["psi_rad"]], x[IX["theta_rad"]], x[IX["phi_rad"]])
        x[IX["u_fps"]:IX["w_fps"] + 1] = R.T @ hs.v_e_fps.mean(axis=0)
        x[IX["p_radps"]:IX["r_radps"] + 1] = 0.0
        return x

    # --- stepping -------------------------------------------------------------------------------------
    def _write(self, F_e: np.ndarray, R_eb: np.ndarray) -> None:
        for h, F in zip(self.hooks, F_e):
            h.set_force_b_lb(R_eb.T @ F)
        self.hooks[0].set_location_y_in(self._y0_in + 12.0 * self.x[IX["y_hook_fwd_ft"]])

    def step(self, y_cmd_ft: float | None = None) -> np.ndarray:
        """Advance the load over the coming JSBSim step and write the hook forces; call before ``fdm.run()``.
        Returns the step-averaged hook forces (2, 3) in E (lb)."""
        if y_cmd_ft is not None:
            if not (math.isfinite(y_cmd_ft) and abs(y_cmd_ft) <= 20.0):
                raise ValueError(f"y_cmd_ft = {y_cmd_ft!r} is out of range; allowed: -20 .. 20 ft")
            self.y_cmd_ft = float(y_cmd_ft)
        dt = self.fdm.dt_s
        hs = self.hook_state()
        a = self.fdm.airframe_state()
        self.model.hooks = HookKinematics(hs.r_e_ft, hs.v_e_fps, hs.lat_axis_e)
        h = dt / self.n_sub
        u = (self.y_cmd_ft, self._airspeed_fps())
        F_sum = 0.5 * self.model.outputs(self.x, u, self.wind_e_fps).hook_force_e_lb
        r0 = hs.r_e_ft
        for k in range(self.n_sub):
            self.model.hooks = HookKinematics(r0 + hs.v_e_fps * (k * h), hs.v_e_fps, hs.lat_axis_e)
            self.x = self.model.step(self.x, h, u, self.wind_e_fps)
            self.model.hooks = HookKinematics(r0 + hs.v_e_fps * ((k + 1) * h), hs.v_e_fps, hs.lat_axis_e)
            F = self.model.outputs(self.x, u, self.wind_e_fps).hook_force_e_lb
            F_sum = F_sum + (F if k < self.n_sub - 1 else 0.5 * F)
        F_avg = F_sum / self.n_sub
        if not np.all(np.isfinite(self.x)):
            raise FloatingPointError(f"slung-load state diverged at t = {self.time_s:.3f} s: {self.x}")
        self._write(F_avg, a.R_eb)
        self.last_hook_force_e_lb = F_avg
        self.impulse_on_airframe_e_lbs += F_avg.sum(axis=0) * dt
        self.time_s += dt
        return F_avg

    def outputs(self):
        """The load model's measured quantities now (MODEL.md), internal units."""
        return self.model.outputs(self.x, (self.y_cmd_ft, self._airspeed_fps()), self.wind_e_fps)

    def momentum_e_lbs(self) -> np.ndarray:
        return self.model.params.mass_slug * (dcm_l_to_e(self.x[IX["psi_rad"]], self.x[IX["theta_rad"]],
                                                          self.x[IX["phi_rad"]]) @ self.x[IX["u_fps"]:IX["w_fps"] + 1])
