"""Beyond the library: propose a force or moment term on the load for a structured residual the library leaves.

After the stepwise search, the residual of the augmented model may still hold structure no library effect
explains (a quadratic damping, a periodic gust). This module proposes a term ``k g(t)`` acting on the load
along one body axis (``Fx``, ``Fy``, ``Fz`` lb; ``L``, ``M``, ``N`` ft lb about the c.g., load body axes L)
from a dictionary of physically meaningful regressors ``g`` evaluated on the model's own trajectory:

* sideslip ``beta`` and its rate ``d(beta)/dt``; body rates ``p, q, r`` and ``p*|p|, q*|q|, r*|r|``;
* air-relative velocities of the box centre ``u_air, v_air, w_air`` (L, ft/s);
* cable strains ``strain(i) = d_i / l_i - 1`` and slack indicators ``slack(i) = [strain(i) <= 0]``;
* a sinusoid ``sin(w t + phase)`` at each periodic line detected in the residual (sine and cosine fitted
  together; ``w`` refined on a zero-padded periodogram).

The output response to a term is linear in ``k`` for a small term: along the replayed trajectory the
variational equations ``dx' = A(t) dx + B_a g(t)``, ``dy = C(t) dx`` (A, C by central differences of the
kernel's ``system_derivs`` / ``system_outputs``, B from the rigid-body equations 1-2: ``u' += F / m``,
``omega' += J^-1 M``; the inputs per sample: the tunnel's fixed hooks and wind, or on a flight the measured hooks'
positions, velocities and lateral axis in still air, so the air-relative velocity and the cable strains hold the
aircraft's motion) are discretised exactly per sample (zero-order hold, matrix exponential). The sensitivity of
every (regressor, axis) column is then weighted and projected like the attribution's residuals (the frame's
channel weights; the initial-state subspace removed), and a sparse regression (orthogonal matching pursuit)
picks at most ``MAX_TERMS`` columns, each passing the attribution's tests: the colour-robust score test at
``false_alarm_probability`` / (number of columns) and a cut of the weighted cost by ``min_cost_reduction_fraction``.

A proposal is never added to the model: it is reported (``proposed_terms``), best first, with its coefficient's
interval (sandwich with the residuals' long-run covariance) and the error before and after per channel
(``improvement``: the forced replay's residual, the initial state eliminated, as NRMS; ``trajectory``: that replay
and the model before the term, for the HTML report's figures).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from numba import njit

from ..effects.base import apply_sensors
from ..effects.hook_station import STATIONS
from ..load.model import (I_HOOK, N_OUTPUTS, N_STATES, OUTPUT_NAMES, STATE_TABLE, LoadForces, LoadInputs, LoadModel,
                          system_derivs, system_outputs)
from ..sim.integrate import ALL_OUTPUTS, NO_STATES, OK, advance
from ..sim.run import TUNNEL_WIND_DIR_E as _TUNNEL_WIND_DIR_E
from .intervals import sandwich
from .replay import OUTPUT_OF, hook_command
from .residuals import dominant_line, periodogram, profile_cost, robust_statistic

AXES = ("Fx", "Fy", "Fz", "L", "M", "N")
AXIS_UNIT = {"Fx": "lb", "Fy": "lb", "Fz": "lb", "L": "ftlb", "M": "ftlb", "N": "ftlb"}
MAX_TERMS = 3              # choice: at most this many proposed terms
NONLINEAR_CANDIDATES = 4   # choice: the best of the linear screening refitted on the forced replay
NONLINEAR_ITERATIONS = 4   # choice: chord iterations of that refit (each one forced replay)
_FD = 1e-3                 # central-difference step, fraction of each state's typical scale
_BETA = OUTPUT_NAMES.index("beta_rad")
TRAJECTORY = "forced_replay"   # a term's key (in memory, not in the JSON report) for Term.trajectory


@dataclass
class Term:
    regressor: str
    axis: str
    coefficient: float
    std: float
    columns: int
    cost_reduction: float
    p_value: float
    statistic: float
    frequency_rad_s: float | None = None
    phase_rad: float | None = None
    improvement: dict = field(default_factory=dict)
    # the forced refit's trajectory with this term (and the ones before it), and the model before it: N x C
    # channels (internal units, through the frame's sensors), the frame's initial state eliminated as in
    # ``improvement``; in memory only (the HTML report's figures), not in the JSON
    trajectory: dict | None = None

    def as_dict(self) -> dict:
        unit = AXIS_UNIT[self.axis]
        d = {"regressor": self.regressor, "axis": self.axis,
             "expression": f"{self.axis} = {self.coefficient:.4g} {self.regressor}",
             "coefficient": {"value": self.coefficient, "std": self.std,
                             "ci95": [self.coefficient - 1.96 * self.std, self.coefficient + 1.96 * self.std],
                             "unit": f"{unit} per unit of the regressor (internal units: rad, rad/s, ft/s)"},
             "robust_statistic": self.statistic, "dof": self.columns, "p_value": self.p_value,
             "weighted_cost_reduction": self.cost_reduction, "improvement": self.improvement,
             "status": "proposal: not added to the model"}
        if self.frequency_rad_s is not None:
            d["frequency_rad_s"] = self.frequency_rad_s
            d["phase_rad"] = self.phase_rad
        if self.trajectory is not None:
            d[TRAJECTORY] = self.trajectory
        return d


def _rotation_l_to_e(psi, theta, phi):
    """(N, 3, 3) 3-2-1 direction cosines, L -> E."""
    cps, sps, cth, sth, cph, sph = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    r = np.empty(psi.shape + (3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 0, 2] = cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps
    r[:, 1, 0], r[:, 1, 1], r[:, 1, 2] = cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps
    r[:, 2, 0], r[:, 2, 1], r[:, 2, 2] = -sth, sph * cth, cph * cth
    return r


def cable_strains(model: LoadModel, states: np.ndarray, hook_r_e_ft: np.ndarray | None = None,
                  lat_axis_e: np.ndarray | None = None) -> np.ndarray:
    """(N, 4) strain of cables 1..4 along a trajectory: lift point - hook distance over the unstretched length.
    ``hook_r_e_ft`` (N, 2, 3) and ``lat_axis_e`` (N, 3): a flight's hooks per sample (E); None: the tunnel's."""
    kp, hooks = model.params, model.hooks
    n = states.shape[0]
    hook_r = np.broadcast_to(hooks.r0_e_ft, (n, 2, 3)) if hook_r_e_ft is None else hook_r_e_ft
    lat = np.broadcast_to(hooks.lat_axis_e, (n, 3)) if lat_axis_e is None else lat_axis_e
    rot = _rotation_l_to_e(states[:, 3], states[:, 4], states[:, 5])
    out = np.empty((n, 4))
    for c in range(4):
        h = int(kp.cable_hook[c])
        lift = states[:, 9:12] + rot @ kp.r_lift_l_ft[c]
        hook = hook_r[:, h] + (states[:, I_HOOK, None] * lat if h == 0 else 0.0)
        out[:, c] = np.linalg.norm(lift - hook, axis=1) / model.length_ft[c] - 1.0
    return out


@njit(cache=True)
def _trajectory_jacobians(x_all, y_cmd, v, wind, hook_r, hook_v, lat, lengths, kp, hstep, rows, a_out, c_out, v_air,
                          beta):
    """Central-difference state and output Jacobians of the kernel along a trajectory, the inputs per sample:
    airspeed ``v`` (N,), wind ``wind`` (N, 3), hooks at ``hook_r`` (N, 2, 3) moving at ``hook_v`` (N, 2, 3),
    lateral axis ``lat`` (N, 3) (E; the tunnel's fixed hooks or a flight's measured ones)."""
    n, ns = x_all.shape
    xd, xd2 = np.empty(ns), np.empty(ns)
    forces = LoadForces(np.empty(4), np.empty((2, 3)))
    o1, o2 = np.empty(N_OUTPUTS), np.empty(N_OUTPUTS)
    for k in range(n):
        x = x_all[k].copy()
        u = LoadInputs(y_cmd[k], v[k], wind[k], hook_r[k], hook_v[k], lat[k], lengths)
        _, va = system_derivs(x, 0.0, u, kp, xd, forces)
        v_air[k, :] = va
        system_outputs(x, u, kp, o1)
        beta[k] = o1[_BETA]
        for i in range(ns):
            x0 = x[i]
            x[i] = x0 + hstep[i]
            system_derivs(x, 0.0, u, kp, xd, forces)
            system_outputs(x, u, kp, o1)
            x[i] = x0 - hstep[i]
            system_derivs(x, 0.0, u, kp, xd2, forces)
            system_outputs(x, u, kp, o2)
            x[i] = x0
            for j in range(ns):
                a_out[k, j, i] = (xd[j] - xd2[j]) / (2.0 * hstep[i])
            for j in range(rows.shape[0]):
                c_out[k, j, i] = (o1[rows[j]] - o2[rows[j]]) / (2.0 * hstep[i])


_NO_GUARD = np.full(3, np.inf)   # the forced replay stops only on non-finite states


def forced_run(x0, dt, y_cmd_steps, v_steps, force_steps, hook_r0, lat, lengths, kp, outputs_out,
               flight=None, k0: int = 0, k_end: int | None = None) -> bool:
    """The run with an extra force and moment on the load, ``force_steps`` (n, 6): Fx, Fy, Fz [lb], L, M,
    N [ft lb], load body axes, held over each step like the inputs: the core's one stepping loop
    (:func:`conex_jsb.sim.integrate.advance`) with its external-force input (paper eqs. 1-2). The tunnel's fixed
    hooks ``hook_r0``, ``lat`` in its wind, or ``flight`` (``replay.FlightHooks`` on the step times): the
    measured hooks per step in still air, as the flight replay. Fills ``outputs_out`` (n, N_OUTPUTS) (a flight's
    window: rows ``k0`` to ``k_end``, from ``x0`` at step ``k0``); returns False when the state leaves the finite
    numbers."""
    x = np.array(x0, dtype=float)
    n = y_cmd_steps.shape[0]
    f = np.ascontiguousarray(force_steps, float)
    if flight is None:
        _, status, _ = advance(x, 0, n - 1, dt, 1, y_cmd_steps, v_steps, _TUNNEL_WIND_DIR_E, hook_r0, lat, lengths,
                               kp, _NO_GUARD, ALL_OUTPUTS, NO_STATES, outputs_out, 0, None, None, None, f)
    else:
        k_end = n - 1 if k_end is None else k_end
        _, status, _ = advance(x, k0, k_end - k0, dt, 1, y_cmd_steps, v_steps, np.zeros(3), flight.r_e_ft[k0],
                               flight.lat_axis_e[k0], lengths, kp, _NO_GUARD, ALL_OUTPUTS, NO_STATES, outputs_out,
                               k0, flight.r_e_ft, flight.v_e_fps, flight.lat_axis_e, f)
    return status == OK


def expm_batch(m: np.ndarray, order: int = 12) -> np.ndarray:
    """Matrix exponentials of a stack (k, n, n): scaling and squaring with a Taylor series, all at once (scipy's
    expm matrix by matrix made a 25 s run's proposal take seconds)."""
    norm = float(np.max(np.sum(np.abs(m), axis=2))) if m.size else 0.0
    sq = max(0, int(math.ceil(math.log2(norm / 0.25)))) if norm > 0.25 else 0
    a = m / (2.0 ** sq)
    term = np.broadcast_to(np.eye(m.shape[1]), m.shape).copy()
    out = term.copy()
    for k in range(1, order + 1):
        term = term @ a / k
        out += term
    for _ in range(sq):
        out = out @ out
    return out


class Linearisation:
    """The replayed trajectory's variational model: per-sample transition and input matrices and output rows."""

    def __init__(self, base, channels, output_index, flight=None):
        model = LoadModel(base.cfg)
        self.model = model
        kp, hooks, lengths = model.params, model.hooks, model.length_ft
        x_all, drive = base.states, base.drive
        t = base.t_s - base.t_s[0]
        n = t.size
        dt = float(t[1] - t[0])
        rows = np.array([output_index[q] for q in channels], dtype=np.int64)
        hstep = _FD * np.array([s.scale for s in STATE_TABLE])
        b = np.zeros((N_STATES, 6))
        b[6:9, 0:3] = np.eye(3) / kp.mass_slug
        b[0:3, 3:6] = kp.inertia_inv
        a_all = np.empty((n, N_STATES, N_STATES))
        self.c = np.empty((n, rows.size, N_STATES))
        self.v_air = np.empty((n, 3))
        self.beta = np.empty(n)
        if flight is None:   # the tunnel: fixed hooks, the air along -x at the driving airspeed
            v = np.asarray(drive["airspeed"], float)
            wind = np.outer(-v, [1.0, 0.0, 0.0])
            self.hook_r = np.ascontiguousarray(np.broadcast_to(hooks.r0_e_ft, (n, 2, 3)))
            hook_v = np.zeros((n, 2, 3))
            self.lat = np.ascontiguousarray(np.broadcast_to(hooks.lat_axis_e, (n, 3)))
        else:                # a flight: the measured hooks (on the step times) at the run's samples, still air
            ts = np.arange(flight.r_e_ft.shape[0]) * float(base.cfg.sim.dt_s)
            on_run = lambda a: np.stack([np.interp(t, ts, c) for c in a.reshape(a.shape[0], -1).T],
                                        axis=1).reshape((n,) + a.shape[1:])
            v = np.interp(t, ts, flight.airspeed_fps)
            wind = np.zeros((n, 3))
            self.hook_r, hook_v, self.lat = on_run(flight.r_e_ft), on_run(flight.v_e_fps), on_run(flight.lat_axis_e)
        _trajectory_jacobians(np.ascontiguousarray(x_all, float), np.asarray(drive["y_cmd"], float),
                              np.ascontiguousarray(v), wind, self.hook_r, hook_v, self.lat, lengths, kp,
                              hstep, rows, a_all, self.c, self.v_air, self.beta)
        big = np.zeros((n, N_STATES + 6, N_STATES + 6))
        big[:, :N_STATES, :N_STATES] = a_all * dt
        big[:, :N_STATES, N_STATES:] = b * dt
        e = expm_batch(big)   # exact zero-order-hold discretisation per sample
        self.phi, self.gam = e[:, :N_STATES, :N_STATES], e[:, :N_STATES, N_STATES:]
        self.t, self.dt, self.states = t, dt, x_all

    def response(self, g: np.ndarray) -> np.ndarray:
        """(6, m, N, C) output response to ``g`` (N x m regressor columns) applied on each of the six axes."""
        g = np.ascontiguousarray(g, float)
        out = np.empty((6, g.shape[1], g.shape[0], self.c.shape[1]))
        _propagate(self.phi, self.gam, self.c, g, out)
        return out


@njit(cache=True)
def _propagate(phi, gam, c, g, out):
    """dx_{k+1} = phi_k dx_k + gam_k[:, a] g_k, y_k = c_k dx_k, from dx_0 = 0, for every axis a and column."""
    n, ns = phi.shape[0], phi.shape[1]
    m, nc = g.shape[1], c.shape[1]
    for a in range(6):
        for j in range(m):
            dx = np.zeros(ns)
            nxt = np.empty(ns)
            for k in range(n):
                for i in range(nc):
                    acc = 0.0
                    for s_ in range(ns):
                        acc += c[k, i, s_] * dx[s_]
                    out[a, j, k, i] = acc
                gk = g[k, j]
                for i in range(ns):
                    acc = gam[k, i, a] * gk
                    for s_ in range(ns):
                        acc += phi[k, i, s_] * dx[s_]
                    nxt[i] = acc
                dx[:] = nxt


def regressors(lin: Linearisation, measured=None) -> dict[str, np.ndarray]:
    """The dictionary (name -> N samples, internal units) on the model's trajectory; constant columns dropped.
    The body rates are the measured ones where the run has them (the true motion, not the model's, which
    differs by the very effect sought; their sensor noise is small against the motion)."""
    x = lin.states
    measured = measured or {}
    out = {"beta": lin.beta, "d(beta)/dt": np.gradient(lin.beta, lin.dt)}
    rates = {n: np.asarray(measured[n], float) if n in measured else x[:, i] for i, n in enumerate(("p", "q", "r"))}
    for n in ("p", "q", "r"):
        out[n] = rates[n]
    for n in ("p", "q", "r"):
        out[f"{n}*|{n}|"] = rates[n] * np.abs(rates[n])
    for i, n in enumerate(("u_air", "v_air", "w_air")):
        out[n] = lin.v_air[:, i]
    strain = cable_strains(lin.model, x, lin.hook_r, lin.lat)
    for c in range(4):
        out[f"strain({c + 1})"] = strain[:, c]
        out[f"slack({c + 1})"] = (strain[:, c] <= 0.0).astype(float)
    return {k: v for k, v in out.items() if np.ptp(v) > 1e-12 * (1.0 + np.max(np.abs(v)))}


def residual_lines(t_s, resid: np.ndarray, band: float, alpha: float) -> list[float]:
    """Frequencies [rad/s] of the periodic lines of the N x C residual (whole-record Hann periodogram, the
    report's line test per channel), each refined on an 8x zero-padded periodogram of
    the channels' normalised sum of power."""
    lines = []
    for j in range(resid.shape[1]):
        om, psd, lobe = periodogram(t_s, resid[:, j], band)
        lines.append((dominant_line(om, psd, lobe), lobe))
    # a candidate generator, not the verdict's test: Bonferroni over one channel's bins (the report's test over
    # every channel's bins saturates: a 167-fold line on a 25 s record has p = 2e-5 against its 1e-5); the
    # sinusoid then passes the proposal's own tests or is not proposed
    hits = [(ln["omega_rad_s"], lobe) for ln, lobe in lines if ln["p_value"] < alpha / max(ln["tests"], 1)
            and math.isfinite(ln["omega_rad_s"])]
    if not hits:
        return []
    n = resid.shape[0]
    dt = float(t_s[1] - t_s[0])
    win = np.hanning(n)[:, None]
    nfft = 8 * n
    spec = np.abs(np.fft.rfft((resid - resid.mean(axis=0)) * win, nfft, axis=0)) ** 2
    spec = np.sum(spec / np.maximum(spec.sum(axis=0), 1e-300), axis=1)
    om = 2 * np.pi * np.fft.rfftfreq(nfft, dt)
    out: list[float] = []
    for w0, lobe in sorted(hits):
        sel = np.abs(om - w0) <= lobe
        w = float(om[sel][np.argmax(spec[sel])]) if np.any(sel) else float(w0)
        if all(abs(w - o) > lobe for o in out):
            out.append(w)
    return out


class ForcedReplay:
    """The frame's model replayed with an extra force/moment series on the load (``forced_run``), from the
    frame's start, through its sensor effects: N x C predicted channels."""

    def __init__(self, problem, frame):
        rp, base = problem.replayer, frame.base
        self.problem, self.frame = problem, frame
        self.cfg = base.cfg
        self.model = LoadModel(base.cfg)
        inputs = rp.inputs(frame.applied)
        self.t_steps, self.y_cmd, _ = hook_command(rp.t_rel, inputs, base.cfg)
        self.flight = None if rp.flight is None else rp.flight_for(inputs[STATIONS], inputs)   # a station or aircraft-INS effect's too
        self.v_steps = np.interp(self.t_steps, rp.t_rel, rp.driving_airspeed(inputs["airspeed"])) \
            if rp.flight is None else self.flight.airspeed_fps
        self.t_rel = rp.t_rel
        self.idx = [OUTPUT_OF[q] for q in problem.channels]
        self.sensors = [a for a in frame.applied if a.effect.place == "sensor"]

    def predict(self, force: np.ndarray) -> np.ndarray | None:
        """``force`` (N, 6) on the run's grid -> N x C channels, or None when the run diverges."""
        f = np.column_stack([np.interp(self.t_steps, self.t_rel, force[:, i]) for i in range(6)])
        out = np.full((self.t_steps.size, N_OUTPUTS), np.nan)
        m = self.model
        rp, dt = self.problem.replayer, float(self.cfg.sim.dt_s)
        windows, last = rp.windows, self.t_steps.size - 1
        for w, ((i0, i1), x0) in enumerate(zip(windows, self.frame.base.starts)):   # a long flight: per window
            k0 = int(round(self.t_rel[i0] / dt))
            k_end = last if w == len(windows) - 1 else int(round(self.t_rel[i1 - 1] / dt)) + 1
            if not forced_run(np.asarray(x0, float), dt, self.y_cmd, self.v_steps, f, m.hooks.r0_e_ft,
                              m.hooks.lat_axis_e, m.length_ft, m.params, out, self.flight, k0, k_end):
                return None
        on_grid = rp.on_grid_of(SimpleNamespace(t_s=self.t_steps), out[:, self.idx])
        pred = {q: on_grid[:, j] for j, q in enumerate(self.problem.channels)}
        if self.sensors:
            pred = apply_sensors(self.t_rel, pred, self.sensors)
        p = np.column_stack([pred[q] for q in self.problem.channels])
        return p if np.all(np.isfinite(p)) else None


def _robust(r0, r1, rescale):
    return robust_statistic(r0 * rescale, r1 * rescale)


@dataclass
class _Group:
    regressor: str
    axis: int
    g: np.ndarray           # (N, m) regressor columns
    z: np.ndarray           # (m, N, C) weighted, projected linear sensitivity
    omega: float | None


def propose(problem, frame, settings, band_rad_s: float = 30.0, max_terms: int = MAX_TERMS) -> dict:
    """Proposed terms for the frame's residual (best first), the columns' single-term ranking (linear
    screening), and ``aic``: the first term's AIC relative to the frame's null, on the attribution's scale."""
    empty = {"terms": [], "ranking": [], "aic": math.inf}
    base = frame.base
    if base.states is None or base.drive is None:
        return empty
    fr = ForcedReplay(problem, frame)
    # on a flight both take the hook motion of the model's own stations (a station effect's too)
    lin = Linearisation(base, problem.channels, OUTPUT_OF, fr.flight)
    r0 = frame.r0
    n, nc = r0.shape
    sw = np.sqrt(frame.w)
    sensors = [a for a in frame.applied if a.effect.place == "sensor"]

    def weighted(resp):   # (6, m, N, C) raw -> sensed, weighted, projected
        out = np.empty_like(resp)
        for a in range(resp.shape[0]):
            for j in range(resp.shape[1]):
                s_ = resp[a, j]
                if sensors:
                    d = {q: s_[:, i] for i, q in enumerate(problem.channels)}
                    z = {q: np.zeros(n) for q in problem.channels}
                    sd, sz = apply_sensors(lin.t, d, sensors), apply_sensors(lin.t, z, sensors)
                    s_ = np.column_stack([sd[q] - sz[q] for q in problem.channels])
                out[a, j] = frame.project(s_ * sw)
        return out

    groups: list[_Group] = []
    regs = regressors(lin, problem.measured)
    names = list(regs)
    if names:
        gm = np.column_stack([regs[k] for k in names])
        z = weighted(lin.response(gm))
        for a in range(6):
            for j, name in enumerate(names):
                groups.append(_Group(name, a, gm[:, j:j + 1], z[a, j][None], None))
    alpha = settings.false_alarm_probability
    for w in residual_lines(lin.t, r0 / sw, band_rad_s, alpha):
        gm = np.column_stack([np.sin(w * lin.t), np.cos(w * lin.t)])
        z = weighted(lin.response(gm))
        for a in range(6):
            groups.append(_Group(f"sin({w:.3g} t)", a, gm, z[a], w))
    if not groups:
        return empty
    alpha_g = alpha / len(groups)
    c0 = float(np.sum(r0 * r0))

    def design(zs):   # the groups' (m, N, C) sensitivities as (N C) x (sum m) columns
        return np.column_stack([zz.reshape(zz.shape[0], -1).T for zz in zs])

    def lin_fit(cols, r):
        a = design(cols)
        coef, *_ = np.linalg.lstsq(a, r.ravel(), rcond=None)
        return coef, (r.ravel() - a @ coef).reshape(n, nc)

    screen = sorted(((c0 - float(np.sum(lin_fit([g.z], r0)[1] ** 2)), i) for i, g in enumerate(groups)), reverse=True)
    ranking = [{"regressor": groups[i].regressor, "axis": AXES[groups[i].axis], "weighted_cost_reduction": g_ / c0}
               for g_, i in screen[:8]]

    def force_of(sel, coefs):
        f = np.zeros((n, 6))
        pos = 0
        for gi in sel:
            g = groups[gi]
            m = g.g.shape[1]
            f[:, g.axis] += g.g @ coefs[pos:pos + m]
            pos += m
        return f

    def nonlinear_fit(sel, coef):
        """Chord iterations (the linear sensitivities as the Jacobian) on the forced replay's residual."""
        a = design([groups[i].z for i in sel])
        best = None
        for _ in range(NONLINEAR_ITERATIONS):
            r = frame.residual(problem, fr.predict(force_of(sel, coef)))
            if r is None:
                break
            cost = profile_cost(r)
            if best is not None and cost >= best[0]:
                break
            best = (cost, coef.copy(), r)
            coef = coef + np.linalg.lstsq(a, r.ravel(), rcond=None)[0]
        return best

    chosen: list[int] = []
    coef_all = np.zeros(0)
    current = r0
    terms: list[Term] = []
    aic_first = math.inf
    for _ in range(max_terms):
        c_now = float(np.sum(current * current))
        scr = []
        for i, g in enumerate(groups):
            if i in chosen:
                continue
            coef, r1 = lin_fit([groups[k].z for k in chosen] + [g.z], r0)
            scr.append((float(np.sum(r1 * r1)), i, coef))
        scr.sort(key=lambda x: x[0])
        best = None
        for _, i, coef in scr[:NONLINEAR_CANDIDATES]:
            res = nonlinear_fit(chosen + [i], coef)
            if res is not None and (best is None or res[0] < best[0][0]):
                best = (res, i)
        if best is None:
            break
        (cost, coef, r1), i = best
        c1 = np.sum(r1 * r1, axis=0)
        rescale = np.sqrt(n / np.maximum(c1, 1e-300))
        stat = _robust(current, r1, rescale)
        dof = groups[i].g.shape[1]
        p = float(stats.chi2.sf(stat, dof)) if stat > 0 else 1.0
        cut = 1.0 - float(np.sum(c1)) / c_now if c_now > 0 else 0.0
        if p >= alpha_g or cut < settings.min_cost_reduction_fraction:
            break
        if not chosen:
            gain_ll = 0.5 * frame.n_eff_median * float(np.sum(np.log(frame.c0 / np.maximum(c1, 1e-300))))
            aic_first = 2.0 * dof - 2.0 * gain_ll
        chosen.append(i)
        g = groups[i]
        # the model before and with the term, the initial state eliminated: measured - residual
        traj = {"channels": list(problem.channels), "without": problem.y - current / sw, "with": problem.y - r1 / sw}
        coef_all, current = coef, r1
        terms.append(Term(g.regressor, AXES[g.axis], 0.0, math.inf, dof, cut, p, stat, g.omega, trajectory=traj))
    if not terms:
        return {**empty, "ranking": ranking}
    # intervals of the joint fit (intervals.sandwich, the same as the library effects'), linear sensitivities at
    # the nonlinear fit's residual
    a = design([groups[i].z for i in chosen])
    cov = sandwich(a.reshape(n, nc, -1), current).cov
    y_std = {q: float(np.std(problem.measured[q])) for q in problem.channels}
    pos = 0
    for term, k in zip(terms, chosen):
        m = term.columns
        c, cv = coef_all[pos:pos + m], cov[pos:pos + m, pos:pos + m]
        if m == 1:
            term.coefficient, term.std = float(c[0]), float(math.sqrt(max(cv[0, 0], 0.0)))
        else:   # a sin + b cos = A sin(w t + phase)
            amp = float(math.hypot(c[0], c[1]))
            jac = c / max(amp, 1e-300)
            term.coefficient, term.std = amp, float(math.sqrt(max(jac @ cv @ jac, 0.0)))
            term.phase_rad = float(math.atan2(c[1], c[0]))
        pos += m
    # the channels' error before (the library's model) and after the proposed terms (forced replay), with the
    # frame's initial-state elimination
    after = current / sw
    before = r0 / sw
    imp = {}
    for j, q in enumerate(problem.channels):
        if y_std[q] > 0:
            imp[q] = {"nrms_before": float(np.sqrt(np.mean(before[:, j] ** 2))) / y_std[q],
                      "nrms_after": float(np.sqrt(np.mean(after[:, j] ** 2))) / y_std[q]}
    for term in terms:
        term.improvement = imp
    return {"terms": terms, "aic": aic_first, "ranking": ranking}
