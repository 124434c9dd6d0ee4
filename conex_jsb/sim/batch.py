"""Batch path: many tunnel runs advanced together in one compiled call (numba, ``prange`` over runs).

Every run of a batch shares the step ``dt_s``, the number of steps and the recording interval; each has its
own parameters (a ``numba.typed.List`` of :class:`~conex_jsb.load.model.KernelParams`), cable lengths,
hook positions, airspeed and hook-command histories and initial state. Each run is the one stepping loop
of :func:`conex_jsb.sim.integrate.advance` from :func:`conex_jsb.load.equilibrium.static_equilibrium`, so a
batch run is the run of :func:`conex_jsb.sim.run.simulate_tunnel`, step for step; the batch saves the
Python between chunks, records only the outputs the metrics need and may use several threads.
A run that trips the divergence guard stops there (status and step reported), the others go on; a run whose
load tumbles (yaws beyond ``sim.tumble_yaw_deg`` from trim) goes on, its ``t_tumble_s`` reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange
from numba.typed import List

from ..config import Config
from ..load.equilibrium import EquilibriumError, static_equilibrium
from ..load.model import IX, N_STATES, LoadModel
from .integrate import REASONS, advance, guard_bounds, tumble_time_s, tumble_verdict
from .run import TUNNEL_WIND_DIR_E


@njit(cache=True)
def _run_one(i, x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params, guard, out_idx,
             rec_out, status, failed_step):
    """Run ``i`` of the batch from ``x0[i]`` through the one stepping loop
    (:func:`conex_jsb.sim.integrate.advance`), in place: ``x0[i]`` ends as its final state."""
    _, s, f = advance(x0[i], 0, n_steps, dt, record_every, y_cmd[i], v_steps[i], wind_dir, hook_r[i], lat, length[i],
                      params[i], guard[i], out_idx, np.empty((0, 0)), rec_out[i], 0)
    status[i] = s
    failed_step[i] = f


@njit(cache=True, parallel=True)
def run_batch_kernel(x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params, guard,
                     out_idx, rec_out, status, failed_step):
    """Every run of the batch, ``prange`` over the runs (numba's threads)."""
    for k in prange(x0.shape[0]):
        _run_one(np.int64(k), x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params,
                 guard, out_idx, rec_out, status, failed_step)


@njit(cache=True)
def run_batch_serial(x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params, guard,
                     out_idx, rec_out, status, failed_step):
    """Every run of the batch in turn: on one thread ~14 % less CPU time than the ``prange`` kernel (measured,
    16 x 60 s runs: 0.94 s vs 1.08 s)."""
    for i in range(x0.shape[0]):
        _run_one(i, x0, n_steps, dt, record_every, y_cmd, v_steps, wind_dir, hook_r, lat, length, params, guard,
                 out_idx, rec_out, status, failed_step)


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
    errors: list                     # (n_runs,) error text, the verdict of a tumble, or ""
    t_tumble_s: np.ndarray           # (n_runs,) when the load tumbled (a run that went on); NaN where it did not


NO_EQUILIBRIUM = -1
ATTITUDE = ("psi_rad", "theta_rad", "phi_rad")    # tumble_time_s's order


def run_batch(runs: list[BatchRun], dt_s: float, duration_s: float, record_every: int,
              output_names: tuple[str, ...], threads: int | None = 1) -> BatchResult:
    """Advance ``runs`` together for ``duration_s`` from rest at each one's static equilibrium (at its first
    airspeed) plus its perturbation. Records ``output_names`` every ``record_every`` steps.

    ``threads``: numba threads for this call (1 = serial; None = numba's default)."""
    from ..load.model import OUTPUT_NAMES
    n = len(runs)
    n_steps = int(round(duration_s / dt_s))
    n_rec = n_steps // record_every + 1
    # the attitude is recorded too, for the tumble verdict (conex_jsb.sim.integrate.tumble_time_s)
    recorded = tuple(output_names) + tuple(a for a in ATTITUDE if a not in output_names)
    out_idx = np.array([OUTPUT_NAMES.index(o) for o in recorded], dtype=np.int64)
    models = [LoadModel(r.cfg) for r in runs]
    for r in runs:
        if r.airspeed_steps_fps.shape != (n_steps + 1,) or r.y_cmd_steps_ft.shape != (n_steps + 1,):
            raise ValueError(f"batch run histories must have n_steps + 1 = {n_steps + 1} samples")
    v0 = np.array([r.airspeed_steps_fps[0] for r in runs])
    x0 = np.zeros((n, N_STATES))
    errors = [""] * n
    status = np.zeros(n, dtype=np.int64)
    ok = []
    for name in (n_ for r in runs for n_ in r.perturb):
        if name not in IX:
            raise ValueError(f"perturbation of unknown state '{name}'")
    for i, m in enumerate(models):
        try:
            x0[i] = static_equilibrium(m, float(v0[i]))
            ok.append(i)
        except EquilibriumError as err:
            status[i] = NO_EQUILIBRIUM
            errors[i] = str(err)
    psi_trim = x0[:, IX["psi_rad"]].copy()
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
        guard = np.stack([guard_bounds(models[i].cfg.sim) for i in ok])
        args = (xs, n_steps, dt_s, record_every, np.stack([runs[i].y_cmd_steps_ft for i in ok]).astype(float),
                np.stack([runs[i].airspeed_steps_fps for i in ok]).astype(float), TUNNEL_WIND_DIR_E,
                np.stack([models[i].hooks.r0_e_ft for i in ok]), models[0].hooks.lat_axis_e,
                np.stack([models[i].length_ft for i in ok]), _typed_params([models[i] for i in ok]), guard, out_idx,
                rec_ok, st, fs)
        if threads == 1:
            run_batch_serial(*args)
        else:
            prev = numba.get_num_threads()
            if threads is not None:
                numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
            try:
                run_batch_kernel(*args)
            finally:
                numba.set_num_threads(prev)
        x0[sel], rec[sel], status[sel], failed[sel] = xs, rec_ok, st, fs
    t_fail = np.where(failed >= 0, failed * dt_s, np.nan)
    t_rec = np.arange(n_rec) * record_every * dt_s
    t_tumble = np.full(n, np.nan)
    col = {a: recorded.index(a) for a in ATTITUDE}
    for i in range(n):
        if status[i] > 0:
            errors[i] = f"simulation diverged at t = {t_fail[i]:.4f} s ({REASONS[status[i]]})"
        elif status[i] == 0:
            t = tumble_time_s(t_rec, *(rec[i, :, col[a]] for a in ATTITUDE), psi_trim[i],
                              runs[i].cfg.sim.tumble_yaw_deg)
            if t is not None:
                t_tumble[i], errors[i] = t, tumble_verdict(t)
    return BatchResult(t_rec, rec[:, :, :len(output_names)], tuple(output_names), status, t_fail, x0, errors,
                       t_tumble)
