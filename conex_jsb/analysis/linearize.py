"""Linear models about the static equilibrium: central differences scaled by the state table.

``x_dot = A dx + B du``, ``dy = C dx + D du`` with ``u = (y_cmd_ft,)`` and outputs the paper's 20-element set
(12 rigid-body states, 4 hook force angles, 4 cable tensions) plus hook force magnitudes, sideslip and the
hook position. States are the active ones of the state table (constant states are dropped), in its order.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..config import Config
from ..load.equilibrium import static_equilibrium
from ..load.model import OX, STATE_TABLE, LoadModel, active_states
from ..units import kt_to_fps

PAPER_OUTPUTS = ("p_radps", "q_radps", "r_radps", "psi_rad", "theta_rad", "phi_rad", "u_fps", "v_fps", "w_fps",
                 "x_ft", "y_ft", "z_ft", "theta_fwd_rad", "phi_fwd_rad", "theta_rear_rad", "phi_rear_rad",
                 "T1_lb", "T2_lb", "T3_lb", "T4_lb")
EXTRA_OUTPUTS = ("tau_fwd_g", "tau_rear_g", "beta_rad", "y_hook_fwd_ft")
OUTPUTS = PAPER_OUTPUTS + EXTRA_OUTPUTS
INPUTS = ("y_cmd_ft",)
REL_STEP = 1e-3  # perturbation as a fraction of each state's table scale


@dataclass
class LinearModel:
    """A linearization with its operating point."""

    sys: control.StateSpace
    x_trim: np.ndarray          # full state (N_STATES,)
    y_trim: np.ndarray          # OUTPUTS at trim
    airspeed_kt: float
    state_index: np.ndarray     # indices into STATE_TABLE of the kept states
    model: LoadModel

    @property
    def state_names(self) -> list[str]:
        return [STATE_TABLE[i].name for i in self.state_index]


def _output_vector(model: LoadModel, x: np.ndarray, u) -> np.ndarray:
    o = model.outputs(x, u).values
    return np.array([o[OX[name]] for name in OUTPUTS])


def jacobians(model: LoadModel, x0: np.ndarray, u0: np.ndarray, keep: np.ndarray, rel_step: float = REL_STEP):
    """(A, B, C, D) by central differences; state j perturbed by ``rel_step * scale_j``, input by ``rel_step`` ft."""
    n = len(keep)
    scales = np.array([STATE_TABLE[i].scale for i in keep])
    a = np.empty((n, n))
    c = np.empty((len(OUTPUTS), n))
    for col, (j, s) in enumerate(zip(keep, scales)):
        h = rel_step * s
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        a[:, col] = (model.derivatives(0.0, xp, u0)[keep] - model.derivatives(0.0, xm, u0)[keep]) / (2 * h)
        c[:, col] = (_output_vector(model, xp, u0) - _output_vector(model, xm, u0)) / (2 * h)
    h = rel_step
    up, um = u0.copy(), u0.copy()
    up[0] += h
    um[0] -= h
    b = ((model.derivatives(0.0, x0, up)[keep] - model.derivatives(0.0, x0, um)[keep]) / (2 * h))[:, None]
    d = ((_output_vector(model, x0, up) - _output_vector(model, x0, um)) / (2 * h))[:, None]
    return a, b, c, d


def linearize(cfg: Config, airspeed_kt: float, x_trim: np.ndarray | None = None, model: LoadModel | None = None,
              rel_step: float = REL_STEP) -> LinearModel:
    """The linear model of the isolated load at ``airspeed_kt`` about its static equilibrium (or ``x_trim``)."""
    model = model or LoadModel(cfg)
    v = kt_to_fps(airspeed_kt)
    x0 = static_equilibrium(model, v) if x_trim is None else np.asarray(x_trim, dtype=float)
    u0 = np.array([x0[-1], v])  # the hook held where it is
    keep = np.nonzero(active_states(cfg))[0]
    a, b, c, d = jacobians(model, x0, u0, keep, rel_step)
    names = [STATE_TABLE[i].name for i in keep]
    sys = control.ss(a, b, c, d, states=names, inputs=list(INPUTS), outputs=list(OUTPUTS),
                     name=f"{cfg.load_name}@{airspeed_kt:g}kt")
    return LinearModel(sys, x0, _output_vector(model, x0, u0), float(airspeed_kt), keep, model)
