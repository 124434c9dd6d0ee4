"""Batch kernel: many tunnel runs advanced together in one compiled loop (numba, ``prange`` over runs).

Every run of a batch shares the step ``dt_s``, the number of steps and the recording interval; each has its
own parameters (a ``numba.typed.List`` of :class:`~conex_jsb.load.model.KernelParams`), cable lengths,
hook positions, airspeed and hook-command histories and initial state. The loop calls the physics core's
own :func:`~conex_jsb.load.model.system_derivs` and :func:`~conex_jsb.load.model.system_outputs`, so a
batch run is the same model as :func:`conex_jsb.sim.run.simulate_tunnel`; it gains its speed by

- one compiled call per batch instead of Python between chunks (no per-run interpreter work);
- RK4 stages into preallocated scratch (no temporaries per step);
- the static equilibrium (the initial state) found by a compiled Newton iteration with continuation in
  airspeed, :func:`batch_equilibrium`, instead of scipy's least squares through Python callbacks;
- recording only the outputs the metrics need at the rate they need;
- optionally, several threads (``prange``) when the worker owns more than one core.

The divergence guard is :func:`conex_jsb.sim.integrate.guard_status`; a run that trips it stops there
(status and step reported), the others go on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numba.typed import List

from ..config import Config
from ..load.equilibrium import EquilibriumError, static_equilibrium
from ..load.model import I_CN, I_HOOK, IX, N_OUTPUTS, N_STATES, LoadModel, system_derivs, system_outputs
from .integrate import OK, guard_status
from .run import TUNNEL_WIND_DIR_E

_POSE = np.array([IX["x_ft"], IX["y_ft"], IX["z_ft"], IX["psi_rad"], IX["theta_rad"], IX["phi_rad"]])
_ACCEL = np.array([IX["u_fps"], IX["v_fps"], IX["w_fps"], IX["p_radps"], IX["q_radps"], IX["r_radps"]])
_POSE_SCALE = np.array([1.0, 1.0, 1.0, 0.05, 0.05, 0.05])
_BETA = 25  # OUTPUT_NAMES index of beta_rad


@njit(cache=True)
def _rk4_inplace(x, dt, y_cmd, v, wind, hook_r, zero_v, lat, length, kp, k1, k2, k3, k4, xs, tension, fh):
    """x <- one classical RK4 step (the arithmetic of ``conex_jsb.load.model.rk4_step``), in place."""
    n = x.shape[0]
    system_derivs(x, 0.0, y_cmd, v, wind, hook_r, zero_v, lat, length, kp, k1, tension, fh)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    system_derivs(xs, 0.5 * dt, y_cmd, v, wind, hook_r, zero_v, lat, length, kp, k2, tension, fh)
    for i in range(n):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    system_derivs(xs, 0.5 * dt, y_cmd, v, wind, hook_r, zero_v, lat, length, kp, k3, tension, fh)
    for i in range(n):
        xs[i] = x[i] + dt * k3[i]
    system_derivs(xs, dt, y_cmd, v, wind, hook_r, zero_v, lat, length, kp, k4, tension, fh)
    for i in range(n):
        x[i] = x[i] + (dt / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def _advance_run(x, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, kp, guard,
                 out_idx, rec_out):
    """Advance one run; record outputs ``out_idx`` every ``record_every`` steps into ``rec_out``.
    Returns (status, failed_step)."""
    n = x.shape[0]
    k1, k2, k3, k4, xs = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tension = np.empty(4)
    fh = np.empty((2, 3))
    zero_v = np.zeros((2, 3))
    wind = np.empty(3)
    out = np.empty(N_OUTPUTS)
    rec = 0
    for k in range(n_steps + 1):
        vk = v_steps[k]
        for i in range(3):
            wind[i] = wind_dir[i] * vk
        if k % record_every == 0 and rec < rec_out.shape[0]:
            system_outputs(x, y_cmd[k], vk, wind, hook_r, zero_v, lat, length, kp, out)
            for j in range(out_idx.shape[0]):
                rec_out[rec, j] = out[out_idx[j]]
            rec += 1
        if k == n_steps:
            break
        _rk4_inplace(x, dt, y_cmd[k], vk, wind, hook_r, zero_v, lat, length, kp, k1, k2, k3, k4, xs, tension, fh)
        status = guard_status(x, guard)
        if status != OK:
            return status, k + 1
    return OK, -1


@njit(cache=True, parallel=True)
def run_batch_kernel(x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params, guard,
                     out_idx, rec_out, status, failed_step):
    """Advance every run ``i`` of the batch from ``x0[i]`` (in place: ``x0`` holds the final states)."""
    for k in prange(x0.shape[0]):
        i = np.int64(k)
        s, f = _advance_run(x0[i], n_steps, dt, record_every, y_cmd[i], v_steps[i], wind_dir, hook_r[i], lat,
                            length[i], params[i], guard[i], out_idx, rec_out[i])
        status[i] = s
        failed_step[i] = f


# ----------------------------------------------------------------------------------------------------------
# Static equilibrium, compiled (Newton on the six pose variables, continuation in airspeed)
# ----------------------------------------------------------------------------------------------------------
@njit(cache=True)
def _eq_residual(x, pose, v, y_hook, hook_r, lat, length, kp, scale_acc, res, xdot, tension, fh, out):
    zero_v = np.zeros((2, 3))
    wind = np.zeros(3)
    wind[0] = -v
    for j in range(6):
        x[_POSE[j]] = pose[j]
    x[I_HOOK] = y_hook
    system_outputs(x, y_hook, v, wind, hook_r, zero_v, lat, length, kp, out)
    x[I_CN] = math.degrees(out[_BETA])
    x[I_CN + 1] = 0.0
    system_derivs(x, 0.0, y_hook, v, wind, hook_r, zero_v, lat, length, kp, xdot, tension, fh)
    for j in range(6):
        res[j] = xdot[_ACCEL[j]] / scale_acc[j]


@njit(cache=True)
def _solve6(a, b):
    """Solve a (6, 6) system by Gaussian elimination with partial pivoting (in place); False if singular."""
    n = 6
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[p, c]):
                p = r
        if abs(a[p, c]) < 1e-300:
            return False
        if p != c:
            for j in range(n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            b[c], b[p] = b[p], b[c]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c, n):
                a[r, j] -= f * a[c, j]
            b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        s = b[c]
        for j in range(c + 1, n):
            s -= a[c, j] * b[j]
        b[c] = s / a[c, c]
    return True


@njit(cache=True)
def _equilibrium_one(x, speeds, y_hook, hook_r, lat, length, kp, scale_acc, max_iter):
    """Newton (finite-difference Jacobian, backtracking) at each speed of ``speeds`` from the pose in ``x``.
    Returns the final |residual| (scaled)."""
    res, trial = np.empty(6), np.empty(6)
    jac = np.empty((6, 6))
    xdot = np.empty(x.shape[0])
    tension, fh, out = np.empty(4), np.empty((2, 3)), np.empty(N_OUTPUTS)
    pose, pose_t = np.empty(6), np.empty(6)
    norm = np.inf
    for s in range(speeds.shape[0]):
        v = speeds[s]
        for j in range(6):
            pose[j] = x[_POSE[j]]
        _eq_residual(x, pose, v, y_hook, hook_r, lat, length, kp, scale_acc, res, xdot, tension, fh, out)
        norm = 0.0
        for j in range(6):
            norm = max(norm, abs(res[j]))
        for _ in range(max_iter):
            if norm < 1e-12:
                break
            for c in range(6):
                h = 1e-7 * _POSE_SCALE[c]
                for j in range(6):
                    pose_t[j] = pose[j]
                pose_t[c] += h
                _eq_residual(x, pose_t, v, y_hook, hook_r, lat, length, kp, scale_acc, trial, xdot, tension, fh,
                             out)
                for j in range(6):
                    jac[j, c] = (trial[j] - res[j]) / h
            step = -res.copy()
            if not _solve6(jac, step):
                break
            lam = 1.0
            improved = False
            for _ls in range(30):
                for j in range(6):
                    pose_t[j] = pose[j] + lam * step[j]
                _eq_residual(x, pose_t, v, y_hook, hook_r, lat, length, kp, scale_acc, trial, xdot, tension, fh,
                             out)
                nt = 0.0
                for j in range(6):
                    nt = max(nt, abs(trial[j]))
                if nt < norm:
                    improved = True
                    break
                lam *= 0.5
            if not improved:
                break
            for j in range(6):
                pose[j] = pose_t[j]
                res[j] = trial[j]
            norm = nt
        _eq_residual(x, pose, v, y_hook, hook_r, lat, length, kp, scale_acc, res, xdot, tension, fh, out)
    return norm


@njit(cache=True, parallel=True)
def batch_equilibrium_kernel(x, speeds, n_speeds, y_hook, hook_r, lat, length, params, scale_acc, max_iter, norm):
    for k in prange(x.shape[0]):
        i = np.int64(k)
        norm[i] = _equilibrium_one(x[i], speeds[i, :n_speeds[i]], y_hook[i], hook_r[i], lat, length[i], params[i],
                                   scale_acc[i], max_iter)


def batch_equilibrium(models: list[LoadModel], airspeed_fps: np.ndarray, step_fps: float = 20.0,
                      max_iter: int = 50) -> np.ndarray:
    """Rest states (n, N_STATES) of ``models`` at ``airspeed_fps``: the equilibrium of
    :func:`conex_jsb.load.equilibrium.static_equilibrium` (same continuation and acceptance test), found in
    compiled code. A run whose Newton iteration fails the test falls back to ``static_equilibrium`` itself,
    which raises :class:`EquilibriumError` if it also finds none."""
    from ..load.equilibrium import hanging_guess
    n = len(models)
    airspeed_fps = np.asarray(airspeed_fps, dtype=float)
    lists = [list(np.arange(0.0, v, step_fps)) + [v] for v in airspeed_fps]
    width = max(len(s) for s in lists)
    speeds = np.zeros((n, width))
    n_speeds = np.array([len(s) for s in lists], dtype=np.int64)
    for i, s in enumerate(lists):
        speeds[i, :len(s)] = s
    x = np.stack([hanging_guess(m) for m in models])
    scale = np.array([[1, 1, 1, 0.1, 0.1, 0.1]]) * np.array([[m.weight_lb / m.params.mass_slug / 100.0]
                                                           for m in models])
    norm = np.empty(n)
    batch_equilibrium_kernel(x, speeds, n_speeds, np.zeros(n), np.stack([m.hooks.r0_e_ft for m in models]),
                             models[0].hooks.lat_axis_e, np.stack([m.length_ft for m in models]),
                             _typed_params(models), scale, max_iter, norm)
    for i, m in enumerate(models):
        if not _accepted(m, x[i], float(airspeed_fps[i])):
            x[i] = static_equilibrium(m, float(airspeed_fps[i]))
    return x


def _accepted(model: LoadModel, x: np.ndarray, v: float) -> bool:
    """The acceptance test of ``static_equilibrium``."""
    res = np.abs(model.derivatives(0.0, x, (0.0, v))[_ACCEL])
    return bool(np.all(np.isfinite(res)) and res[:3].max() <= 1e-6 * model.weight_lb / model.params.mass_slug
                and res[3:].max() <= 1e-6)


def _typed_params(models: list[LoadModel]) -> List:
    lst = List()
    for m in models:
        lst.append(m.params)
    return lst


# ----------------------------------------------------------------------------------------------------------
@dataclass
class BatchRun:
    """One run of a batch: its configuration, airspeed and hook-command histories per step, perturbation."""

    cfg: Config
    airspeed_steps_fps: np.ndarray   # (n_steps + 1,)
    y_cmd_steps_ft: np.ndarray       # (n_steps + 1,)
    perturb: dict


@dataclass
class BatchResult:
    t_s: np.ndarray                  # (n_rec,)
    outputs: np.ndarray              # (n_runs, n_rec, len(output_names)); NaN after a failure
    output_names: tuple
    status: np.ndarray               # (n_runs,) 0 ok, 1 non-finite, 2 out of bounds, -1 no equilibrium
    t_fail_s: np.ndarray             # (n_runs,) NaN where ok
    final_states: np.ndarray         # (n_runs, N_STATES)
    errors: list                     # (n_runs,) error text or ""


NO_EQUILIBRIUM = -1


def run_batch(runs: list[BatchRun], dt_s: float, duration_s: float, record_every: int,
              output_names: tuple[str, ...], threads: int | None = 1) -> BatchResult:
    """Advance ``runs`` together for ``duration_s`` from rest at each one's static equilibrium (at its first
    airspeed) plus its perturbation. Records ``output_names`` every ``record_every`` steps.

    ``threads``: numba threads for this call (1 = serial; None = numba's default)."""
    from ..load.model import OUTPUT_NAMES
    n = len(runs)
    n_steps = int(round(duration_s / dt_s))
    n_rec = n_steps // record_every + 1
    out_idx = np.array([OUTPUT_NAMES.index(o) for o in output_names], dtype=np.int64)
    models = [LoadModel(r.cfg) for r in runs]
    for r in runs:
        if r.airspeed_steps_fps.shape != (n_steps + 1,) or r.y_cmd_steps_ft.shape != (n_steps + 1,):
            raise ValueError(f"batch run histories must have n_steps + 1 = {n_steps + 1} samples")
    v0 = np.array([r.airspeed_steps_fps[0] for r in runs])
    x0 = np.zeros((n, N_STATES))
    errors = [""] * n
    status = np.zeros(n, dtype=np.int64)
    ok = []
    for i, (m, r) in enumerate(zip(models, runs)):
        for name in r.perturb:
            if name not in IX:
                raise ValueError(f"perturbation of unknown state '{name}'")
    try:
        x0[:] = batch_equilibrium(models, v0)
        ok = list(range(n))
    except EquilibriumError:
        for i, m in enumerate(models):  # one by one, to find which ones have none
            try:
                x0[i] = batch_equilibrium([m], v0[i:i + 1])[0]
                ok.append(i)
            except EquilibriumError as err:
                status[i] = NO_EQUILIBRIUM
                errors[i] = str(err)
    for i in ok:
        for name, value in runs[i].perturb.items():
            x0[i, IX[name]] += value
    rec = np.full((n, n_rec, len(out_idx)), np.nan)
    failed = np.full(n, -1, dtype=np.int64)
    if ok:
        sel = np.array(ok)
        xs = np.ascontiguousarray(x0[sel])
        rec_ok = np.full((len(sel), n_rec, len(out_idx)), np.nan)
        st, fs = np.zeros(len(sel), dtype=np.int64), np.full(len(sel), -1, dtype=np.int64)
        guard = np.array([[models[i].cfg.sim.max_distance_ft, models[i].cfg.sim.max_rate_radps,
                           models[i].cfg.sim.max_speed_fps] for i in ok])
        prev = numba.get_num_threads()
        if threads is not None:
            numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
        try:
            run_batch_kernel(xs, n_steps, dt_s, record_every,
                             np.stack([runs[i].y_cmd_steps_ft for i in ok]).astype(float),
                             np.stack([runs[i].airspeed_steps_fps for i in ok]).astype(float),
                             TUNNEL_WIND_DIR_E, np.stack([models[i].hooks.r0_e_ft for i in ok]),
                             models[0].hooks.lat_axis_e, np.stack([models[i].length_ft for i in ok]),
                             _typed_params([models[i] for i in ok]), guard, out_idx, rec_ok, st, fs)
        finally:
            numba.set_num_threads(prev)
        x0[sel], rec[sel], status[sel], failed[sel] = xs, rec_ok, st, fs
    t_fail = np.where(failed >= 0, failed * dt_s, np.nan)
    for i in range(n):
        if status[i] > 0:
            errors[i] = (f"simulation diverged at t = {t_fail[i]:.4f} s ("
                         f"{'a state is not finite' if status[i] == 1 else 'a state left the guard bounds'})")
    return BatchResult(np.arange(n_rec) * record_every * dt_s, rec, tuple(output_names), status, t_fail, x0, errors)
