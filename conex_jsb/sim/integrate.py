"""Deterministic fixed-step RK4 integration of the slung load with a divergence guard (numba)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..load.model import N_OUTPUTS, rk4_step, system_outputs

OK, NONFINITE, OUT_OF_BOUNDS = 0, 1, 2


@njit(cache=True)
def guard_status(x, guard):
    """0 if the state is sane; 1 if any state is not finite; 2 if position, rate or speed exceed ``guard``
    (max |r_cg| ft, max |omega| rad/s, max |v| ft/s)."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return NONFINITE
    if math.sqrt(x[9] ** 2 + x[10] ** 2 + x[11] ** 2) > guard[0]:
        return OUT_OF_BOUNDS
    if math.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2) > guard[1]:
        return OUT_OF_BOUNDS
    if math.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2) > guard[2]:
        return OUT_OF_BOUNDS
    return OK


@njit(cache=True, nogil=True)
def run_tunnel_chunk(x0, k0, n_steps, dt_s, record_every, y_cmd_steps, airspeed_steps, wind_dir_e, hook_r_e_ft,
                     lat_axis_e, length_ft, kp, guard, states_out, outputs_out, rec0):
    """Advance ``n_steps`` fixed steps from global step ``k0`` with fixed hooks and the air moving along
    ``wind_dir_e`` at ``airspeed_steps[k]``. Records (state, outputs) at every ``record_every``-th global step
    into row ``rec0`` onward. Returns (x, n_recorded, status, failed_step)."""
    x = x0.copy()
    zero_v = np.zeros((2, 3))
    out = np.empty(N_OUTPUTS)
    rec = rec0
    for j in range(n_steps + 1):
        k = k0 + j
        v = airspeed_steps[k]
        wind = wind_dir_e * v
        if k % record_every == 0 and rec < states_out.shape[0] and (j < n_steps or k == y_cmd_steps.shape[0] - 1):
            system_outputs(x, y_cmd_steps[k], v, wind, hook_r_e_ft, zero_v, lat_axis_e, length_ft, kp, out)
            states_out[rec, :] = x
            outputs_out[rec, :] = out
            rec += 1
        if j == n_steps:
            break
        x_new = rk4_step(x, dt_s, y_cmd_steps[k], v, wind, hook_r_e_ft, zero_v, lat_axis_e, length_ft, kp)
        status = guard_status(x_new, guard)
        if status != OK:
            return x_new, rec - rec0, status, k + 1
        x = x_new
    return x, rec - rec0, OK, -1
