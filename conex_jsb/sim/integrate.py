"""The one fixed-step loop of the load: RK4 steps (:func:`conex_jsb.load.model.rk4_step_batch`) with
recording and a divergence guard (numba), over a batch of runs (:func:`advance_batch`; one run is a batch of one,
:func:`advance`). Tunnel runs call it in chunks, a study's batch once per chunk of runs, the
closed loop once per step with its controllers in between, the JSBSim coupling once per JSBSim step (its
sub-steps, the hooks moving: conex_jsb.host.coupling.coupled_step_kernel)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..load.model import (N_OUTPUTS, X_POSITION, X_RATES, X_VELOCITY, LoadInputs, as_lanes, lanes_of, outputs_batch,
                          rk4_step_batch, scratch)
from ..units import deg_to_rad

OK, NONFINITE, OUT_OF_BOUNDS = 0, 1, 2
REASONS = {NONFINITE: "a state is not finite", OUT_OF_BOUNDS: "a state left the guard bounds"}
TUMBLE_REASON = "the load yawed beyond sim.tumble_yaw_deg from trim"
ALL_OUTPUTS = np.arange(N_OUTPUTS)
NO_STATES = np.empty((0, 0))


def guard_bounds(sim) -> np.ndarray:
    """The divergence guard of ``cfg.sim``: (max |r_cg| ft, max |omega| rad/s, max |v| ft/s)."""
    return np.array([sim.max_distance_ft, sim.max_rate_radps, sim.max_speed_fps])


def tumble_verdict(t_s: float) -> str:
    """What a run whose load tumbled at ``t_s`` reports in place of a limit cycle (CLI, study rows, lco)."""
    return f"tumbled at t = {t_s:.2f} s ({TUMBLE_REASON})"


def tumble_time_s(t_s, psi_rad, theta_rad, phi_rad, psi_trim_rad: float, tumble_yaw_deg: float) -> float | None:
    """The first recorded time (s) at which the load is :func:`yawed_beyond` ``tumble_yaw_deg`` from the trim's
    ``psi_trim_rad``; None if it never is. A tumble is a result: the run goes on, marked "tumbled" with this time;
    a run that then leaves the sane state space is diverged as any other."""
    i = first_tumble_index(*(np.ascontiguousarray(a, dtype=float) for a in (psi_rad, theta_rad, phi_rad)),
                           float(psi_trim_rad), float(deg_to_rad(tumble_yaw_deg)))
    return None if i < 0 else float(t_s[i])


@njit(cache=True)
def _norm3(x, i):
    return math.sqrt(x[i] ** 2 + x[i + 1] ** 2 + x[i + 2] ** 2)


@njit(cache=True)
def yawed_beyond(psi_rad, theta_rad, phi_rad, psi_trim_rad, limit_rad):
    """The tumble criterion: the load, still upright (roll and pitch within 90 deg of level), has yawed (3-2-1, rad,
    integrated without wrapping) more than ``limit_rad`` from the trim's ``psi_trim_rad``: past 90 deg the inverted-V
    sling's front and rear cables would cross. A box rolled or pitched over is no tumble under the cables but a run
    going wrong (a numerical blow-up spins it about every axis): the divergence guard judges it."""
    upright = abs(theta_rad) < 0.5 * math.pi and abs(phi_rad) < 0.5 * math.pi
    return upright and abs(psi_rad - psi_trim_rad) > limit_rad


@njit(cache=True)
def first_tumble_index(psi_rad, theta_rad, phi_rad, psi_trim_rad, limit_rad):
    """The first index of the records (rad) at which the load is :func:`yawed_beyond` the limit; -1 if none."""
    for i in range(psi_rad.shape[0]):
        if yawed_beyond(psi_rad[i], theta_rad[i], phi_rad[i], psi_trim_rad, limit_rad):
            return i
    return -1


@njit(cache=True, inline="always")
def _norm3(x, k, i):
    return math.sqrt(x[k, i] ** 2 + x[k + 1, i] ** 2 + x[k + 2, i] ** 2)


@njit(cache=True, inline="always")
def guard_status(x, guard, i):
    """0 if the state of run ``i`` (``x`` (N_STATES, n)) is sane; 1 if any state is not finite; 2 if position,
    rate or speed exceed ``guard[:, i]`` (max |r_cg| ft, max |omega| rad/s, max |v| ft/s)."""
    for k in range(x.shape[0]):
        if not math.isfinite(x[k, i]):
            return NONFINITE
    if _norm3(x, X_POSITION, i) > guard[0, i]:
        return OUT_OF_BOUNDS
    if _norm3(x, X_RATES, i) > guard[1, i]:
        return OUT_OF_BOUNDS
    if _norm3(x, X_VELOCITY, i) > guard[2, i]:
        return OUT_OF_BOUNDS
    return OK


@njit(cache=True, nogil=True)
def advance_batch(x, k0, n_steps, dt_s, record_every, y_cmd_steps, airspeed_steps, wind_dir_e, hook_r_e_ft,
                  lat_axis_e, length_ft, kp, guard, out_idx, states_out, outputs_out, rec0, n_rec_out, status_out,
                  failed_out, hook_r_steps=None, hook_v_steps=None, lat_axis_steps=None, force_steps=None,
                  hook_v_e_fps=None, wind_e_fps=None, hook_force_mean_out=None):
    """The one stepping loop, over a batch of runs: :func:`advance` with every per-run array carrying the run on
    its last axis (``x`` (N_STATES, n); ``y_cmd_steps``, ``airspeed_steps`` (K, n); ``hook_r_e_ft`` (2, 3, n);
    ``lat_axis_e`` (3, n); ``length_ft`` (4, n); ``kp`` :func:`conex_jsb.load.model.lanes_of`; ``guard``
    (3, n); ``states_out`` (R, N_STATES, n) or no rows; ``outputs_out`` (R, len(out_idx), n); the optional
    arrays likewise; ``wind_dir_e`` (3,) shared). A run that trips the guard stops there: its state stays the
    offending one, it records no more, ``status_out[i]`` and ``failed_out[i]`` (the global step) say why and
    when; the others go on. ``n_rec_out[i]``: the rows run ``i`` recorded."""
    n = x.shape[1]
    w = scratch(n)
    out = np.empty((N_OUTPUTS, n))
    y, v, wind = np.empty(n), np.empty(n), np.empty((3, n))
    if wind_e_fps is not None:
        wind = wind_e_fps
    hook_r, hook_v, lat = hook_r_e_ft, np.zeros((2, 3, n)), lat_axis_e
    if hook_v_e_fps is not None:
        hook_r, hook_v = np.empty((2, 3, n)), hook_v_e_fps
    hook_force_sum = np.empty((2, 3, n))
    if hook_force_mean_out is not None:
        hook_force_mean_out[...] = 0.0
    active = np.ones(n, dtype=np.bool_)
    n_active = n
    for i in range(n):
        status_out[i], failed_out[i] = OK, -1
    rec = rec0
    last = y_cmd_steps.shape[0] - 1
    for j in range(n_steps + 1):
        k = k0 + j
        if hook_r_steps is not None:
            hook_r, hook_v, lat = hook_r_steps[k], hook_v_steps[k], lat_axis_steps[k]
        elif hook_v_e_fps is not None:
            for h in range(2):
                for c in range(3):
                    for i in range(n):
                        hook_r[h, c, i] = hook_r_e_ft[h, c, i] + hook_v_e_fps[h, c, i] * (j * dt_s)
        for i in range(n):
            y[i] = y_cmd_steps[k, i]
            v[i] = airspeed_steps[k, i]
        if wind_e_fps is None:
            for c in range(3):
                for i in range(n):
                    wind[c, i] = wind_dir_e[c] * v[i]
        u = LoadInputs(y, v, wind, hook_r, hook_v, lat, length_ft)
        if k % record_every == 0 and rec < outputs_out.shape[0] and (j < n_steps or k == last):
            outputs_batch(x, u, kp, out, w)
            for i in range(n):
                if active[i]:
                    for m in range(out_idx.shape[0]):
                        outputs_out[rec, m, i] = out[out_idx[m], i]
                    if states_out.shape[0] > 0:
                        for m in range(x.shape[0]):
                            states_out[rec, m, i] = x[m, i]
            rec += 1
        if j == n_steps:
            break
        if force_steps is None:
            rk4_step_batch(x, dt_s, u, kp, hook_force_sum, w, active)
        else:
            rk4_step_batch(x, dt_s, u, kp, hook_force_sum, w, active, force_steps[k])
        if hook_force_mean_out is not None:
            for h in range(2):
                for c in range(3):
                    for i in range(n):
                        if active[i]:
                            hook_force_mean_out[h, c, i] += hook_force_sum[h, c, i] / (6.0 * n_steps)
        for i in range(n):
            if active[i]:
                status = guard_status(x, guard, i)
                if status != OK:
                    status_out[i], failed_out[i], n_rec_out[i] = status, k + 1, rec - rec0
                    active[i] = False
                    n_active -= 1
        if n_active == 0:
            return
    for i in range(n):
        if active[i]:
            n_rec_out[i] = rec - rec0


@njit(cache=True, nogil=True)
def advance(x, k0, n_steps, dt_s, record_every, y_cmd_steps, airspeed_steps, wind_dir_e, hook_r_e_ft, lat_axis_e,
            length_ft, kp, guard, out_idx, states_out, outputs_out, rec0, hook_r_steps=None, hook_v_steps=None,
            lat_axis_steps=None, force_steps=None, hook_v_e_fps=None, wind_e_fps=None, hook_force_mean_out=None):
    """Advance one run's ``x`` in place by ``n_steps`` fixed steps from global step ``k0``, fixed hooks (or, when
    ``hook_r_steps`` / ``hook_v_steps`` (K, 2, 3) and ``lat_axis_steps`` (K, 3) are given, hooks at
    ``hook_r_steps[k]`` moving at ``hook_v_steps[k]`` over step ``k``, E: a flight's measured hooks), the air moving
    along ``wind_dir_e`` at ``airspeed_steps[k]``, hook command ``y_cmd_steps[k]`` held over step ``k``.
    At every ``record_every``-th global step records outputs ``out_idx`` into ``outputs_out`` (and the state
    into ``states_out`` if it has rows) from row ``rec0`` on; the last global step (of ``y_cmd_steps``) is
    recorded when reached. ``force_steps`` (optional, (n, 6)): an external force and moment on the load held over
    step ``k`` (Fx, Fy, Fz lb; L, M, N ft lb; load body axes, see :func:`conex_jsb.load.model.system_derivs`);
    left out, it is compiled away. The JSBSim coupling's stage (conex_jsb.host.coupling): ``hook_v_e_fps`` (2, 3)
    moves the fixed hooks at that velocity (E, ft/s; at ``hook_r_e_ft + hook_v_e_fps * j * dt_s`` over the
    run's step ``j``), ``wind_e_fps`` (3,) is the wind in E (ft/s) in place of ``wind_dir_e`` times the
    airspeed, and ``hook_force_mean_out`` (2, 3) receives the RK4-weighted mean hook force over the run (E, lb:
    (k1 + 2 k2 + 2 k3 + k4) / 6 a step, averaged over the steps). Returns (n_recorded, status, failed_step).

    The batch loop :func:`advance_batch` on a batch of one (the arrays it writes must be contiguous)."""
    n_rec, status, failed = np.zeros(1, np.int64), np.zeros(1, np.int64), np.full(1, -1, np.int64)
    advance_batch(as_lanes(x), k0, n_steps, dt_s, record_every, as_lanes(y_cmd_steps), as_lanes(airspeed_steps), wind_dir_e,
                  as_lanes(hook_r_e_ft), as_lanes(lat_axis_e), as_lanes(length_ft), lanes_of(kp, 1), as_lanes(guard), out_idx,
                  as_lanes(states_out), as_lanes(outputs_out), rec0, n_rec, status, failed, as_lanes(hook_r_steps),
                  as_lanes(hook_v_steps), as_lanes(lat_axis_steps), as_lanes(force_steps), as_lanes(hook_v_e_fps),
                  as_lanes(wind_e_fps), as_lanes(hook_force_mean_out))
    return n_rec[0], status[0], failed[0]


def run_tunnel_chunk(x0, k0, n_steps, dt_s, record_every, y_cmd_steps, airspeed_steps, wind_dir_e, hook_r_e_ft,
                     lat_axis_e, length_ft, kp, guard, states_out, outputs_out, rec0):
    """:func:`advance` from a copy of ``x0`` recording every state and output. Returns (x, n_recorded, status,
    failed_step); after a failure ``x`` is the offending state."""
    x = np.array(x0, dtype=float)
    n_rec, status, failed = advance(x, k0, n_steps, dt_s, record_every, y_cmd_steps, airspeed_steps, wind_dir_e,
                                    hook_r_e_ft, lat_axis_e, length_ft, kp, guard, ALL_OUTPUTS, states_out,
                                    outputs_out, rec0)
    return x, n_rec, status, failed
