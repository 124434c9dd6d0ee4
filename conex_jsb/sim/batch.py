"""Batch path: many tunnel runs advanced together, step by step, in one compiled call of the one stepping loop
(:func:`conex_jsb.sim.integrate.advance_batch`, the run on the last axis of every array).

Every run of a batch shares the step ``dt_s``, the number of steps and the recording interval; each has its
own parameters (:func:`conex_jsb.load.model.batch_params`), cable lengths, hook positions, airspeed and
hook-command histories and initial state. ``simulate_tunnel`` runs the same loop on a batch of one from the
same :func:`conex_jsb.load.equilibrium.static_equilibrium`, so a batch run is that run, step for step
(bit for bit: every run's arithmetic is the same whatever its companions). The batch saves the Python between
chunks, records only the outputs the metrics need, lets the compiler put several runs' arithmetic in one SIMD
instruction and may split the runs over threads (the loop releases the GIL).
A run that trips the divergence guard stops there (status and step reported), the others go on; a run whose
load tumbles (yaws beyond ``sim.tumble_yaw_deg`` from trim) goes on, its ``t_tumble_s`` reported.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..load.equilibrium import EquilibriumError, static_equilibrium
from ..load.model import IX, N_STATES, LoadModel, batch_params
from .integrate import REASONS, advance_batch, guard_bounds, tumble_time_s, tumble_verdict
from .run import TUNNEL_WIND_DIR_E


def _advance_lanes(xs, n_steps, dt, record_every, y_cmd, v_steps, hook_r, lat, length, params, guard, out_idx,
                   rec_out, n_rec, status, failed):
    """The runs of ``xs`` (N_STATES, n) through the one stepping loop, all at once (numba, the GIL released)."""
    advance_batch(xs, 0, n_steps, dt, record_every, y_cmd, v_steps, TUNNEL_WIND_DIR_E, hook_r, lat, length, params,
                  guard, out_idx, NO_STATES_BATCH, rec_out, 0, n_rec, status, failed)


NO_STATES_BATCH = np.empty((0, 0, 0))
LANE_KEYS = ("y_cmd", "v", "hook_r", "lat", "length", "params", "guard")


def _lane_arrays(runs, models, ok, x_ok) -> dict:
    """The runs ``ok`` as the batch loop's arrays, the run on the last axis."""
    def last(arrs):
        return np.ascontiguousarray(np.stack(arrs, axis=-1), dtype=float)
    return {"x": last(list(x_ok)), "y_cmd": last([runs[i].y_cmd_steps_ft for i in ok]),
            "v": last([runs[i].airspeed_steps_fps for i in ok]), "hook_r": last([models[i].hooks.r0_e_ft for i in ok]),
            "lat": last([models[i].hooks.lat_axis_e for i in ok]), "length": last([models[i].length_ft for i in ok]),
            "params": batch_params([models[i].params for i in ok]),
            "guard": last([guard_bounds(models[i].cfg.sim) for i in ok])}


def _lane_slice(a, p: slice):
    """Runs ``p`` of a batch array or of batch parameters (a KernelParams of arrays; the sling's shared cable
    hooks kept whole)."""
    if isinstance(a, np.ndarray):
        return np.ascontiguousarray(a[..., p])
    if isinstance(a, tuple) and hasattr(a, "_fields"):
        return type(a)(*(v if name == "cable_hook" else _lane_slice(v, p) for name, v in zip(a._fields, a)))
    return a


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

    ``threads``: threads for this call, each a contiguous share of the runs (1 = this thread; None = one per
    CPU)."""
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
        lanes = _lane_arrays(runs, models, ok, x0[sel])
        n_ok = len(ok)
        rec_ok = np.full((n_rec, len(out_idx), n_ok), np.nan)
        n_rec_ok = np.zeros(n_ok, dtype=np.int64)
        st, fs = np.zeros(n_ok, dtype=np.int64), np.full(n_ok, -1, dtype=np.int64)
        n_threads = max(1, min(threads or os.cpu_count() or 1, n_ok))
        # contiguous slices of the run axis, one per thread (the loop releases the GIL)
        edges = np.linspace(0, n_ok, n_threads + 1).astype(int)
        parts = [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]
        outs = [(np.ascontiguousarray(rec_ok[:, :, p]), n_rec_ok[p].copy(), st[p].copy(), fs[p].copy()) for p in parts]
        xs = [np.ascontiguousarray(lanes["x"][:, p]) for p in parts]

        def work(j):
            p = parts[j]
            _advance_lanes(xs[j], n_steps, dt_s, record_every, *(_lane_slice(lanes[k], p) for k in LANE_KEYS),
                           out_idx, *outs[j])
        if n_threads == 1:
            work(0)
        else:
            with ThreadPoolExecutor(n_threads) as pool:
                list(pool.map(work, range(n_threads)))
        for j, p in enumerate(parts):
            x0[sel[p]] = xs[j].T
            rec[sel[p]] = np.moveaxis(outs[j][0], 2, 0)
            status[sel[p]], failed[sel[p]] = outs[j][2], outs[j][3]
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
