"""Linear models about the static equilibrium: central differences scaled by the state table.

``x_dot = A dx + B du``, ``dy = C dx + D du`` with ``u = (y_cmd_ft,)`` and outputs the paper's 20-element set
(12 rigid-body states, 4 hook force angles, 4 cable tensions) plus hook force magnitudes, sideslip and the
hook position. States are the active ones of the state table (constant states are dropped), in its order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import control
import numpy as np

from ..config import Config
from .equilibrium import static_equilibrium
from numba import njit

from .model import (I_HOOK, N_OUTPUTS, OX, STATE_TABLE, LoadForces, LoadInputs, LoadModel, active_states,
                    system_derivs, system_outputs)
from ..units import kt_to_fps

PAPER_OUTPUTS = ("p_radps", "q_radps", "r_radps", "psi_rad", "theta_rad", "phi_rad", "u_fps", "v_fps", "w_fps",
                 "x_ft", "y_ft", "z_ft", "theta_fwd_rad", "phi_fwd_rad", "theta_rear_rad", "phi_rear_rad",
                 "T1_lb", "T2_lb", "T3_lb", "T4_lb")
EXTRA_OUTPUTS = ("tau_fwd_g", "tau_rear_g", "beta_rad", "y_hook_fwd_ft")
OUTPUTS = PAPER_OUTPUTS + EXTRA_OUTPUTS
INPUTS = ("y_cmd_ft",)
OUTPUT_INDEX = np.array([OX[n] for n in OUTPUTS], dtype=np.int64)
REL_STEP = 1e-3  # perturbation as a fraction of each state's table scale


@dataclass
class LinearModel:
    """A linearization with its operating point; ``sys`` is the named python-control StateSpace."""

    abcd: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    x_trim: np.ndarray          # full state (N_STATES,)
    y_trim: np.ndarray          # OUTPUTS at trim
    airspeed_kt: float
    state_index: np.ndarray     # indices into STATE_TABLE of the kept states
    model: LoadModel
    name: str = "linear_model"

    @property
    def state_names(self) -> list[str]:
        return [STATE_TABLE[i].name for i in self.state_index]

    @cached_property
    def sys(self) -> control.StateSpace:
        a, b, c, d = self.abcd
        return control.ss(a, b, c, d, states=self.state_names, inputs=list(INPUTS), outputs=list(OUTPUTS),
                          name=self.name)


def _output_vector(model: LoadModel, x: np.ndarray, u) -> np.ndarray:
    o = model.outputs(x, u).values
    return o[OUTPUT_INDEX]


@njit(cache=True)
def _jacobian_kernel(x0, u0, kp, keep, steps, out_index, u_step, a, b, c, d):
    """Central differences of (xdot[keep], outputs[out_index]) in the kept states and in the command
    ``u0.y_cmd_ft`` (``u0`` a :class:`~conex_jsb.load.model.LoadInputs`)."""
    n = x0.shape[0]
    xd_p, xd_m = np.empty(n), np.empty(n)
    o_p, o_m = np.empty(N_OUTPUTS), np.empty(N_OUTPUTS)
    forces = LoadForces(np.empty(4), np.empty((2, 3)))
    y_cmd = u0.y_cmd_ft
    for col in range(keep.shape[0] + 1):
        xp, xm = x0.copy(), x0.copy()
        up, um = y_cmd, y_cmd
        if col < keep.shape[0]:
            h = steps[col]
            xp[keep[col]] += h
            xm[keep[col]] -= h
        else:
            h = u_step
            up, um = y_cmd + h, y_cmd - h
        u_p = LoadInputs(up, u0.airspeed_fps, u0.wind_e_fps, u0.hook_r0_e_ft, u0.hook_v_e_fps, u0.lat_axis_e,
                         u0.length_ft)
        u_m = LoadInputs(um, u0.airspeed_fps, u0.wind_e_fps, u0.hook_r0_e_ft, u0.hook_v_e_fps, u0.lat_axis_e,
                         u0.length_ft)
        system_derivs(xp, 0.0, u_p, kp, xd_p, forces)
        system_derivs(xm, 0.0, u_m, kp, xd_m, forces)
        system_outputs(xp, u_p, kp, o_p)
        system_outputs(xm, u_m, kp, o_m)
        for i in range(keep.shape[0]):
            val = (xd_p[keep[i]] - xd_m[keep[i]]) / (2 * h)
            if col < keep.shape[0]:
                a[i, col] = val
            else:
                b[i, 0] = val
        for i in range(out_index.shape[0]):
            val = (o_p[out_index[i]] - o_m[out_index[i]]) / (2 * h)
            if col < keep.shape[0]:
                c[i, col] = val
            else:
                d[i, 0] = val


def jacobians(model: LoadModel, x0: np.ndarray, u0: np.ndarray, keep: np.ndarray, rel_step: float = REL_STEP):
    """(A, B, C, D) by central differences; state j perturbed by ``rel_step * scale_j``, input by ``rel_step`` ft."""
    n, m = len(keep), len(OUTPUTS)
    steps = rel_step * np.array([STATE_TABLE[i].scale for i in keep])
    a, b, c, d = np.empty((n, n)), np.empty((n, 1)), np.empty((m, n)), np.empty((m, 1))
    _jacobian_kernel(np.asarray(x0, dtype=float), model.inputs(u0), model.params, np.asarray(keep, np.int64),
                     steps, OUTPUT_INDEX, rel_step, a, b, c, d)
    return a, b, c, d


def linearize(cfg: Config, airspeed_kt: float, x_trim: np.ndarray | None = None, model: LoadModel | None = None,
              rel_step: float = REL_STEP) -> LinearModel:
    """The linear model of the isolated load at ``airspeed_kt`` about its static equilibrium (or ``x_trim``)."""
    model = model or LoadModel(cfg)
    v = kt_to_fps(airspeed_kt)
    x0 = static_equilibrium(model, v) if x_trim is None else np.asarray(x_trim, dtype=float)
    u0 = np.array([x0[I_HOOK], v])  # the hook held where it is
    keep = np.nonzero(active_states(cfg))[0]
    abcd = jacobians(model, x0, u0, keep, rel_step)
    name = f"{cfg.load_name}_at_{airspeed_kt:g}kt".replace(".", "p")
    return LinearModel(abcd, x0, _output_vector(model, x0, u0), float(airspeed_kt), keep, model, name)
