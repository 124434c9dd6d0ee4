"""The linear model of the coupled system: JSBSim aircraft + autopilot + slung load, about the trim with the load.

``X_dot = A dX + B du``, ``dY = C dX + D du`` with ``u = (y_cmd_ft,)`` (the ACH command) and

- the aircraft's 12 states ``ac_*`` (c.g. position in E = local NED at the trim point, body velocity,
  body rates, 3-2-1 Euler angles) differentiated through JSBSim's property interface: the state is written
  to JSBSim's initial conditions, ``run_ic`` (which evaluates every model, the autopilot included, without
  advancing time) and the accelerations, NED velocities and Euler rates are read back. JSBSim's own
  linearization needs an engine model, which this aircraft does not have.
- the autopilot's three PID integrators ``ap_*_deg`` (their contribution to the PID output, deg): their rate is
  ``ki * error`` (the error read from the autopilot's own property, ``ki`` from the host preset that generated
  the autopilot); their effect is measured by moving each set-point and dividing the change of the
  accelerations by the change of the PID output it caused. Proportional and rate paths are in the aircraft
  columns (``run_ic`` evaluates them).
- the load's active states (conex_jsb.load.model.STATE_TABLE) from the core's ``system_derivs``, with the
  hooks where the perturbed airframe puts them (SlungLoad.hook_state) and the load's hook forces written to
  the airframe: coupling both ways. ``lock_airframe=True`` holds the hook forces on the airframe at their
  trim value (the airframe then moves only by its own dynamics, the load rides on it: the load block is then
  the isolated load's, in a moving frame).

Outputs: the isolated model's (conex_jsb.load.linearize.OUTPUTS) followed by the aircraft's states.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from functools import cached_property

import control
import numpy as np

from conex_jsb.host.aircraft import host_section
from conex_jsb.load.linearize import INPUTS, OUTPUTS as LOAD_OUTPUTS, OUTPUT_INDEX, REL_STEP, linearize
from conex_jsb.load.model import (IX, N_OUTPUTS, N_STATES, STATE_TABLE, HookKinematics, LoadForces, LoadInputs,
                                  LoadModel, active_states, system_derivs, system_outputs)
from conex_jsb.units import rad_to_deg

AC_STATES = ("ac_x_ft", "ac_y_ft", "ac_z_ft", "ac_u_fps", "ac_v_fps", "ac_w_fps", "ac_p_radps", "ac_q_radps",
             "ac_r_radps", "ac_phi_rad", "ac_theta_rad", "ac_psi_rad")
AC_IX = {n: i for i, n in enumerate(AC_STATES)}
# the aircraft state as JSBSim's initial conditions, in the order they are written (attitude first)
AC_IC_NAMES = {"ac_phi_rad": "ic_phi_rad", "ac_theta_rad": "ic_theta_rad", "ac_psi_rad": "ic_psi_rad",
               "ac_u_fps": "ic_u_b_fps", "ac_v_fps": "ic_v_b_fps", "ac_w_fps": "ic_w_b_fps",
               "ac_p_radps": "ic_p_b_radps", "ac_q_radps": "ic_q_b_radps", "ac_r_radps": "ic_r_b_radps"}
AC_SCALES = (0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.05, 0.05, 0.05, 0.02, 0.02, 0.02)   # as the load's state table
# the autopilot's PIDs: (state name, PID output property, error property, set-point logical name,
#                        set-point step, integral-gain key of [host.ch47.autopilot])
AUTOPILOT_PIDS = (
    ("ap_pitch_offset_deg", "ap/ch47/pitch-offset-deg", "ap/ch47/speed-error-kt", "ap_airspeed_kt", 0.05,
     "speed_integral_deg_per_kt_s"),
    ("ap_collective_deg", "ap/ch47/coll-h-deg", "ap/ch47/altitude-error-ft", "ap_altitude_ft", 0.2,
     "alt_integral_deg_per_ft_s"),
    ("ap_diff_lat_cyclic_deg", "ap/ch47/dlat-psi-deg", "ap/ch47/heading-error-deg", "ap_heading_rad", 1e-3,
     "heading_integral_per_s"),
)
AP_STATES = tuple(p[0] for p in AUTOPILOT_PIDS)
OUTPUTS = tuple(LOAD_OUTPUTS) + AC_STATES       # the aircraft's outputs are its states
_EULER_RATES = ("velocities/phidot-rad_sec", "velocities/thetadot-rad_sec", "velocities/psidot-rad_sec")
AC_REL_STEP = 1e-2     # aircraft perturbation as a fraction of AC_SCALES (JSBSim's IC round trip is ~1e-12)


@dataclass
class CoupledLinearModel:
    """The coupled linearization with its operating point; ``sys`` is the named python-control StateSpace."""

    abcd: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    state_names: list[str]
    n_aircraft: int                  # the first n_aircraft states are the aircraft's and the autopilot's
    x_trim: np.ndarray               # (ac 12 + ap 3 + load active) at trim
    y_trim: np.ndarray
    airspeed_kt: float
    lock_airframe: bool
    isolated: object = None          # the isolated-load LinearModel at the same hook geometry
    seconds: float = 0.0
    name: str = "coupled"
    notes: list[str] = field(default_factory=list)

    @cached_property
    def sys(self) -> control.StateSpace:
        a, b, c, d = self.abcd
        return control.ss(a, b, c, d, states=list(self.state_names), inputs=list(INPUTS), outputs=list(OUTPUTS),
                          name=self.name)

    def modes(self) -> list["CoupledMode"]:
        return coupled_modes(self)

    @cached_property
    def design_sys(self) -> control.StateSpace:
        """``sys`` without the common along- and cross-track translation of aircraft and load: the load's
        ``x_ft``, ``y_ft`` become relative to the aircraft's (``x_rel_ft``, ``y_rel_ft``), then ``ac_x_ft``,
        ``ac_y_ft`` drive nothing (the dynamics do not depend on where the pair flies: checked) and are
        dropped with the outputs that need them. Two zero eigenvalues fewer: what the ACH design works on."""
        a, b, c, d = self.abcd
        names = list(self.state_names)
        n = len(names)
        t = np.eye(n)
        for ac, ld in (("ac_x_ft", "x_ft"), ("ac_y_ft", "y_ft")):
            t[names.index(ld), names.index(ac)] = -1.0
        ti = np.linalg.inv(t)
        a2, b2, c2 = t @ a @ ti, t @ b, c @ ti
        drop = [names.index("ac_x_ft"), names.index("ac_y_ft")]
        scale = np.max(np.abs(a2))
        if np.max(np.abs(a2[:, drop])) > 1e-6 * scale:
            raise RuntimeError(f"{self.name}: the dynamics depend on the absolute position "
                               f"(largest term {np.max(np.abs(a2[:, drop])):.3g}); cannot drop it")
        keep = [i for i in range(n) if i not in drop]
        out_drop = {"x_ft", "y_ft", "ac_x_ft", "ac_y_ft"}
        rows = [i for i, o in enumerate(OUTPUTS) if o not in out_drop]
        states = [{"x_ft": "x_rel_ft", "y_ft": "y_rel_ft"}.get(names[i], names[i]) for i in keep]
        return control.ss(a2[np.ix_(keep, keep)], b2[keep], c2[np.ix_(rows, keep)], d[rows], states=states,
                          inputs=list(INPUTS), outputs=[OUTPUTS[i] for i in rows], name=self.name + "_design")


@dataclass
class CoupledMode:
    name: str
    owner: str                       # "aircraft" or "load"
    eigenvalue: complex
    load_share: float                # participation of the load's states (0..1)
    top_states: list[str]

    @property
    def frequency_rad_s(self) -> float:
        return abs(self.eigenvalue)

    @property
    def damping(self) -> float:
        w = abs(self.eigenvalue)
        return -self.eigenvalue.real / w if w > 0 else 1.0

    def as_dict(self) -> dict:
        return {"name": self.name, "owner": self.owner, "real_rad_s": self.eigenvalue.real,
                "imag_rad_s": abs(self.eigenvalue.imag), "frequency_rad_s": self.frequency_rad_s,
                "damping": self.damping, "load_share": self.load_share, "top_states": self.top_states}


class _Evaluator:
    """F(X, u) -> (X_dot, Y) of the coupled system at one perturbed state, through JSBSim and the core."""

    def __init__(self, fdm, load, lock_airframe: bool):
        self.fdm, self.load, self.lock = fdm, load, lock_airframe
        self.keep = np.nonzero(active_states(load.model.cfg))[0]
        f = fdm
        a0 = f.airframe_state()
        self.r0_e = a0.r_e_ft.copy()
        self.lat0_deg = rad_to_deg(f.get("lat_geod_rad"))
        self.lon0_deg = rad_to_deg(f.get("lon_rad"))
        self.h0_ft = f.get("h_sl_ft")
        self.ac0 = self.read_aircraft()
        self.x_load0 = load.x.copy()
        self.F_trim_e = load.last_hook_force_e_lb.copy()
        self.setpoints0 = {p[3]: f.get(p[3]) for p in AUTOPILOT_PIDS}
        ap = host_section()["autopilot"]
        self.ki = np.array([float(ap[p[5]]) for p in AUTOPILOT_PIDS])
        # E's north and east per degree of latitude and longitude here (measured: JSBSim's own geodesy)
        self.ft_per_deg = self._position_scale()

    def read_aircraft(self) -> np.ndarray:
        a = self.fdm.airframe_state()
        f = self.fdm
        return np.concatenate([a.r_e_ft, f.vector("u_b_fps", "v_b_fps", "w_b_fps"), a.omega_b_radps,
                               [f.get("phi_rad"), f.get("theta_rad"),
                                math.remainder(f.get("psi_rad"), 2.0 * math.pi)]])

    def _set_ic(self, ac: np.ndarray, lat_deg: float, lon_deg: float) -> None:
        f = self.fdm
        f.set("ic_lat_geod_deg", lat_deg)
        f.set("ic_lon_deg", lon_deg)
        z = AC_IX["ac_z_ft"]
        f.set("ic_h_sl_ft", self.h0_ft - (ac[z] - self.ac0[z]))
        for name, ic in AC_IC_NAMES.items():
            f.set(ic, ac[AC_IX[name]])

    def _position_scale(self) -> np.ndarray:
        d = 1e-5
        out = np.empty(2)
        for k, (la, lo) in enumerate(((d, 0.0), (0.0, d))):
            self._set_ic(self.ac0, self.lat0_deg + la, self.lon0_deg + lo)
            self.fdm.run_ic()
            dr = self.fdm.airframe_state().r_e_ft - self.r0_e
            out[k] = dr[k] / d
        self._set_ic(self.ac0, self.lat0_deg, self.lon0_deg)
        self.fdm.run_ic()
        return out

    def set_aircraft(self, ac: np.ndarray) -> np.ndarray:
        """Write the aircraft state; returns the state JSBSim actually holds (read back)."""
        n, e = AC_IX["ac_x_ft"], AC_IX["ac_y_ft"]
        dn, de = ac[n] - self.ac0[n], ac[e] - self.ac0[e]
        self._set_ic(ac, self.lat0_deg + dn / self.ft_per_deg[0], self.lon0_deg + de / self.ft_per_deg[1])
        self.fdm.run_ic()
        return self.read_aircraft()

    def __call__(self, ac: np.ndarray, x_load: np.ndarray, y_cmd_ft: float):
        """(ac actually set, X_dot over ac + load, outputs (N_OUTPUTS of the load), autopilot errors)."""
        f, load = self.fdm, self.load
        ac_set = self.set_aircraft(ac)
        hs = load.hook_state()
        u = LoadInputs(float(y_cmd_ft), load.hook_airspeed_fps(hs), load.wind_e_fps, hs.r_e_ft, hs.v_e_fps,
                       hs.lat_axis_e, load.length_ft)
        xd, f23, out = np.zeros(N_STATES), np.zeros((2, 3)), np.zeros(N_OUTPUTS)
        system_derivs(x_load, 0.0, u, load.model.params, xd, LoadForces(np.zeros(4), f23))
        system_outputs(x_load, u, load.model.params, out)
        load.write_hook_forces(self.F_trim_e if self.lock else f23, 0.0 if self.lock else x_load[IX["y_hook_fwd_ft"]])
        f.run_ic()
        f.run_ic()      # run_ic evaluates the systems before the auxiliary values of the new state: twice
        a = f.airframe_state()
        acc = f.accelerations()
        euler = [f.get_raw(p) for p in _EULER_RATES]
        ac_dot = np.concatenate([a.v_e_fps, acc, euler])
        errors = np.array([f.get_raw(p[2]) for p in AUTOPILOT_PIDS])
        return ac_set, ac_dot, xd, out, errors

    def restore(self) -> None:
        for k, v in self.setpoints0.items():
            self.fdm.set(k, v)
        self(self.ac0, self.x_load0, self.load.y_cmd_ft)


def _rows(ev: _Evaluator, ac_dot, xd, out, errors) -> tuple[np.ndarray, np.ndarray]:
    xdot = np.concatenate([ac_dot, ev.ki * errors, xd[ev.keep]])
    return xdot, out[OUTPUT_INDEX]


def linearize_coupled(fdm, load, airspeed_kt: float, lock_airframe: bool = False) -> CoupledLinearModel:
    """The coupled linear model about the present (trimmed) state of ``fdm`` with ``load`` attached
    (conex_jsb.host.flight.fly_with_load). JSBSim is left initialised at that state again afterwards."""
    t0 = time.perf_counter()
    ev = _Evaluator(fdm, load, lock_airframe)
    keep = ev.keep
    ac0, xl0, u0 = ev.ac0.copy(), ev.x_load0.copy(), float(load.y_cmd_ft)
    n_ac, n_ap, n_l = len(AC_STATES), len(AP_STATES), len(keep)
    n = n_ac + n_ap + n_l
    n_y = len(OUTPUTS)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((n_y, n)), np.zeros((n_y, 1))
    ac_ref, acd0, xd0, out0, err0 = ev(ac0, xl0, u0)
    x_trim = np.concatenate([ac_ref, np.zeros(n_ap), xl0[keep]])
    y_trim = np.concatenate([_rows(ev, acd0, xd0, out0, err0)[1], ac_ref])
    n_yl = len(LOAD_OUTPUTS)          # the load's outputs; the aircraft's (its states) are set at the end

    def central(plus, minus):
        """Half the difference of the evaluations ``plus()`` and ``minus()`` in the order + - - +: JSBSim's
        run_ic advances the autopilot's PID integrators by ki dt e each call (e ~ 3e-5 kt at trim), a drift
        linear in the call count that this order cancels. Returns (X_dot, Y, state held) differences / 2."""
        res = [plus(), minus(), minus(), plus()]
        rows = [(*_rows(ev, r[1], r[2], r[3], r[4]), r[0]) for r in res]
        return [0.25 * ((p0 - m0) + (p1 - m1)) for p0, m0, m1, p1 in zip(*rows)]

    # aircraft columns (divided by the step JSBSim actually took: read back)
    notes: list[str] = []
    for j in range(n_ac):
        h = AC_REL_STEP * AC_SCALES[j]
        ap_, am_ = ac0.copy(), ac0.copy()
        ap_[j] += h
        am_[j] -= h
        df, dy, ds = central(lambda: ev(ap_, xl0, u0), lambda: ev(am_, xl0, u0))
        hh = ds[j]
        held = ds / hh
        held[j] = 0.0
        if not (0.99 < hh / h < 1.01) or np.max(np.abs(held)) > 1e-3:
            notes.append(f"{AC_STATES[j]}: JSBSim held a step of {hh:.4g} for {h:.4g}, cross terms up to "
                         f"{np.max(np.abs(held)):.2g}")
        A[:, j], C[:n_yl, j] = df / hh, dy / hh
    # autopilot integrators: move each set-point; d(X_dot)/d(PID output) from the change it causes
    for k, (name, pid_prop, _err, sp_name, step, _ki) in enumerate(AUTOPILOT_PIDS):
        def at(sgn):
            def run():
                fdm.set(sp_name, ev.setpoints0[sp_name] + sgn * step)
                r = ev(ac0, xl0, u0)
                pid = fdm.get_raw(pid_prop)
                fdm.set(sp_name, ev.setpoints0[sp_name])
                return (np.array([pid]),) + r[1:]
            return run
        df, _dy, dpid = central(at(1.0), at(-1.0))
        if dpid[0] == 0.0:
            raise RuntimeError(f"autopilot PID '{pid_prop}' did not respond to its set-point '{sp_name}'")
        A[:n_ac, n_ac + k] = df[:n_ac] / dpid[0]
    # load columns
    steps = REL_STEP * np.array([STATE_TABLE[i].scale for i in keep])
    for c, i in enumerate(keep):
        xp, xm = xl0.copy(), xl0.copy()
        xp[i] += steps[c]
        xm[i] -= steps[c]
        df, dy, ds = central(lambda: ev(ac0, xp, u0), lambda: ev(ac0, xm, u0))
        A[:, n_ac + n_ap + c], C[:n_yl, n_ac + n_ap + c] = df / steps[c], dy / steps[c]
    df, dy, ds = central(lambda: ev(ac0, xl0, u0 + REL_STEP), lambda: ev(ac0, xl0, u0 - REL_STEP))
    B[:, 0], D[:n_yl, 0] = df / REL_STEP, dy / REL_STEP
    C[n_yl:, :n_ac] = np.eye(n_ac)      # the aircraft outputs are its states
    ev.restore()
    names = list(AC_STATES) + list(AP_STATES) + [STATE_TABLE[i].name for i in keep]
    name = f"coupled_{load.model.cfg.load_name}_at_{airspeed_kt:g}kt{'_locked' if lock_airframe else ''}"
    lm = CoupledLinearModel((A, B, C, D), names, n_ac + n_ap, x_trim, y_trim, float(airspeed_kt), lock_airframe,
                            isolated=isolated_at_flight_geometry(load, airspeed_kt),
                            name=name.replace(".", "p"), notes=notes)
    lm.seconds = time.perf_counter() - t0
    return lm


def isolated_at_flight_geometry(load, airspeed_kt: float):
    """The isolated-load linearization (conex_jsb.load.linearize) with the hooks where the trimmed aircraft
    holds them (relative positions in a frame along the air-relative flight path, at rest, the tunnel's wind):
    what the coupled model's load block must reduce to when the airframe is locked."""
    hs = load.hook_state()
    v_air = hs.v_e_fps.mean(axis=0) - np.asarray(load.wind_e_fps, float)
    psi = math.atan2(v_air[1], v_air[0])
    c, s = math.cos(psi), math.sin(psi)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rel = np.ascontiguousarray((Rz.T @ (hs.r_e_ft - hs.r_e_ft[0]).T).T)
    lat = Rz.T @ hs.lat_axis_e
    model = LoadModel(load.model.cfg, HookKinematics(rel, np.zeros((2, 3)), np.ascontiguousarray(lat)))
    model.length_ft = np.asarray(load.length_ft, float).copy()
    return linearize(load.model.cfg, airspeed_kt, model=model)


# ------------------------------------------------------------------------------------------------------
# Modes
# ------------------------------------------------------------------------------------------------------
_AC_WORDS = {"ac_x_ft": "along-track position", "ac_y_ft": "cross-track position", "ac_z_ft": "height",
             "ac_u_fps": "speed", "ac_v_fps": "sideslip", "ac_w_fps": "heave", "ac_p_radps": "roll",
             "ac_q_radps": "pitch", "ac_r_radps": "yaw", "ac_phi_rad": "roll", "ac_theta_rad": "pitch",
             "ac_psi_rad": "heading", "ap_pitch_offset_deg": "speed hold", "ap_collective_deg": "height hold",
             "ap_diff_lat_cyclic_deg": "heading hold"}


def coupled_modes(lm: CoupledLinearModel) -> list[CoupledMode]:
    """Each mode (one per complex pair) owned by the aircraft or by the load by the participation of their
    states; load modes take the name of the nearest isolated-load mode (conex_jsb.analysis.modes), aircraft
    modes are named by their two most participating aircraft states. Sorted by frequency, highest first."""
    from conex_jsb.analysis.modes import modes as iso_modes, participation
    a = lm.abcd[0]
    vals, _vecs, pf = participation(a)
    iso = iso_modes(lm.isolated) if lm.isolated is not None else []
    out = []
    for k in np.nonzero(vals.imag >= -1e-9)[0]:
        lam = complex(vals[k])
        share = float(pf[k, lm.n_aircraft:].sum())
        order = np.argsort(-pf[k])
        top = [lm.state_names[i] for i in order[:3]]
        if share >= 0.5:
            owner = "load"
            name = min(iso, key=lambda m: abs(m.eigenvalue - lam)).name if iso else "load"
            name = f"load {name}"
        else:
            owner = "aircraft"
            words = []
            for i in order:
                if i < lm.n_aircraft:
                    w = _AC_WORDS[lm.state_names[i]]
                    if w not in words:
                        words.append(w)
                if len(words) == 2:
                    break
            name = "aircraft " + "-".join(words)
        out.append(CoupledMode(name, owner, lam, share, top))
    out.sort(key=lambda m: -m.frequency_rad_s)
    seen, count = Counter(m.name for m in out), Counter()
    for m in out:                                    # repeated names numbered (1), (2), ...
        if seen[m.name] > 1:
            count[m.name] += 1
            m.name = f"{m.name} ({count[m.name]})"
    return out


def linearize_flight(airspeed_kt: float, cfg=None, lock_airframe: bool = False) -> CoupledLinearModel:
    """Trim the host with the load at ``airspeed_kt`` (conex_jsb.host.flight.fly_with_load), then linearize."""
    from conex_jsb.config import load_config
    from conex_jsb.host.flight import fly_with_load
    cfg = cfg or load_config()
    fdm, _res, load = fly_with_load(airspeed_kt, cfg)
    return linearize_coupled(fdm, load, airspeed_kt, lock_airframe)
