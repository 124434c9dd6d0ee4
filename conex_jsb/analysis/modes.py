"""Modes of the linear model: eigenvalues, the paper's eigenvector weights (section 4.3) and mode names.

Weights: each eigenvector is mapped to the paper's 20 outputs (12 states, 4 hook angles, 4 tensions) and
normalised: angles by 1, rates by sqrt(g/l_cg), velocities by sqrt(g/l_cg) l_cg, positions by l_cg, hook angles
by 1, tensions by the load weight; each element's magnitude is then divided by the absolute sum.
``l_cg`` is the distance from the midpoint between the hooks to the load c.g.

Names follow from the mode shape (never from a frequency): the lateral-directional share of the weights
versus the longitudinal share splits lateral from longitudinal; a mode that moves the lift points mostly
along their cables is cable stretching; among swinging modes the yaw weight versus the lateral-translation
weight separates the roll-yaw mode from the lateral pendulum. Modes living mostly in appended states (yaw
filter, actuator, hysteresis; by participation factor) are named after them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..frames import dcm_l_to_e
from ..load.model import STATE_TABLE
from ..load.linearize import OUTPUTS, PAPER_OUTPUTS, LinearModel
from ..units import rad_to_deg

# Displacement-type elements of the weights (rates and velocities excluded: they grow with frequency).
LATERAL = ("psi_rad", "phi_rad", "y_ft", "phi_fwd_rad", "phi_rear_rad")
LONGITUDINAL = ("theta_rad", "x_ft", "z_ft", "theta_fwd_rad", "theta_rear_rad")
TENSIONS = ("T1_lb", "T2_lb", "T3_lb", "T4_lb")
APPENDED_NAMES = {"cn_x1_deg": "unsteady yaw aerodynamics", "cn_x2_dps": "unsteady yaw aerodynamics",
                  "y_hook_fwd_ft": "hook actuator", "bw_z1": "cable hysteresis", "bw_z2": "cable hysteresis",
                  "bw_z3": "cable hysteresis", "bw_z4": "cable hysteresis"}


@dataclass
class Mode:
    name: str
    eigenvalue: complex
    weights: dict[str, float]        # the paper's normalised weights (sum 1) by output name
    phases_deg: dict[str, float]     # phase of each element relative to the largest
    appended_share: float            # participation of the appended states (yaw filter, actuator, hysteresis)
    stretch_ratio: float             # cable length change per lift point displacement (stretch_ratios)

    @property
    def real_rad_s(self) -> float:
        return float(self.eigenvalue.real)

    @property
    def imag_rad_s(self) -> float:
        return float(self.eigenvalue.imag)

    @property
    def frequency_rad_s(self) -> float:
        return float(abs(self.eigenvalue))

    @property
    def damping(self) -> float:
        w = abs(self.eigenvalue)
        return float(-self.eigenvalue.real / w) if w > 0 else 0.0

    @property
    def unstable(self) -> bool:
        """The mode grows from any disturbance (its eigenvalue's real part > 0)."""
        return self.real_rad_s > 0

    def as_dict(self) -> dict:
        return {"name": self.name, "real_rad_s": self.real_rad_s, "imag_rad_s": self.imag_rad_s,
                "frequency_rad_s": self.frequency_rad_s, "damping": self.damping, "unstable": self.unstable,
                "stretch_ratio": self.stretch_ratio, "appended_participation": self.appended_share,
                "weights": {k: round(v, 6) for k, v in self.weights.items()},
                "phases_deg": {k: round(v, 3) for k, v in self.phases_deg.items()}}


PAPER_ROWS = [OUTPUTS.index(n) for n in PAPER_OUTPUTS]


def l_cg_ft(lin: LinearModel) -> float:
    """Distance from the midpoint between the hooks to the load c.g. at trim."""
    hooks = lin.model.hooks.r0_e_ft
    mid = 0.5 * (hooks[0] + hooks[1])
    return float(np.linalg.norm(lin.x_trim[9:12] - mid))


def normalisation(lin: LinearModel) -> np.ndarray:
    """Divisors of the paper's 20 outputs (section 4.3)."""
    g = lin.model.params.g_ft_s2
    l_cg = l_cg_ft(lin)
    w0 = math.sqrt(g / l_cg)
    by_unit = {"radps": w0, "fps": w0 * l_cg, "ft": l_cg, "lb": lin.model.weight_lb}   # angles: 1
    return np.array([by_unit.get(name.rpartition("_")[2], 1.0) for name in PAPER_OUTPUTS])


def name_mode(weights: dict[str, float], stretch_ratio: float, appended_share: float,
              appended_top: str | None) -> str:
    """A mode's name from its dominant weights and how much it stretches the cables.

    * mostly appended states (participation > 0.5): named after them;
    * lateral vs longitudinal: the larger displacement share (the sling is symmetric in y, so modes split);
    * cable stretching when more than half of the lift points' motion is along their cables
      (``stretch_ratio`` > 0.5); otherwise a swinging mode: the lateral one is the roll-yaw mode when yaw
      outweighs lateral translation, else the lateral pendulum; the longitudinal one is the pendulum.
    """
    if appended_top is not None and appended_share > 0.5:
        return APPENDED_NAMES.get(appended_top, appended_top)
    lateral = sum(weights[n] for n in LATERAL) >= sum(weights[n] for n in LONGITUDINAL)
    if stretch_ratio > 0.5:
        return "lateral cable stretching" if lateral else "longitudinal cable stretching"
    if lateral:
        return "roll-yaw coupled" if weights["psi_rad"] > weights["y_ft"] else "lateral pendulum"
    return "longitudinal pendulum"


def lift_point_jacobian(lin: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """(J, e): d(lift point positions, 4x3 flattened)/d(kept states) at trim, and the unit cable directions.

    Only the c.g. position (identity) and the Euler angles (differenced rotation) move the lift points."""
    model, x0 = lin.model, lin.x_trim
    r_lift = model.params.r_lift_l_ft

    def rotated(angles):
        return r_lift @ dcm_l_to_e(angles[0], angles[1], angles[2]).T

    jac = np.zeros((12, len(lin.state_index)))
    h = 1e-6
    for k, i in enumerate(lin.state_index):
        if 9 <= i < 12:
            jac[i - 9::3, k] = 1.0
        elif 3 <= i < 6:
            ap, am = x0[3:6].copy(), x0[3:6].copy()
            ap[i - 3] += h
            am[i - 3] -= h
            jac[:, k] = ((rotated(ap) - rotated(am)) / (2 * h)).ravel()
    e = x0[9:12] + rotated(x0[3:6]) - model.hooks.r0_e_ft[model.params.cable_hook]
    return jac, e / np.linalg.norm(e, axis=1)[:, None]


def stretch_ratios(jac: np.ndarray, e: np.ndarray, vecs: np.ndarray) -> np.ndarray:
    """Per eigenvector (columns): sum |cable length change| / sum |lift point displacement| (0 to 1)."""
    dr = (jac @ vecs).reshape(4, 3, -1)
    total = np.linalg.norm(dr, axis=1).sum(axis=0)
    along = np.abs(np.einsum("ci,cin->cn", e, dr)).sum(axis=0)
    return np.where(total > 0, along / np.where(total > 0, total, 1.0), 0.0)


def participation(a: np.ndarray):
    """Eigenvalues, right eigenvectors and participation factors |w_k v_k| (rows: modes, sum 1)."""
    vals, vecs = np.linalg.eig(a)
    left = np.linalg.inv(vecs)
    pf = np.abs(left * vecs.T)
    return vals, vecs, pf / pf.sum(axis=1, keepdims=True)


def modes(lin: LinearModel) -> list[Mode]:
    """All modes (one per complex pair, upper half plane), sorted by frequency, highest first."""
    a, _, c, _ = lin.abcd
    vals, vecs, pf = participation(a)
    jac, e = lift_point_jacobian(lin)
    ratios = stretch_ratios(jac, e, vecs)
    cols = np.nonzero(vals.imag >= -1e-9)[0]
    y = (c[PAPER_ROWS] @ vecs[:, cols]) / normalisation(lin)[:, None]   # (20, modes)
    mag = np.abs(y)
    total = mag.sum(axis=0)
    weights_all = (mag / np.where(total > 0, total, 1.0)).T.tolist()
    ref = y[np.argmax(mag, axis=0), np.arange(len(cols))]
    phases_all = rad_to_deg(np.angle(y / ref)).T.tolist()
    appended_idx = [k for k, i in enumerate(lin.state_index) if i >= 12]
    out: list[Mode] = []
    for j, k in enumerate(cols):
        weights = dict(zip(PAPER_OUTPUTS, weights_all[j]))
        phases = dict(zip(PAPER_OUTPUTS, phases_all[j]))
        app_share = float(pf[k, appended_idx].sum()) if appended_idx else 0.0
        app_top = STATE_TABLE[lin.state_index[appended_idx[int(np.argmax(pf[k, appended_idx]))]]].name \
            if appended_idx else None
        sr = float(ratios[k])
        out.append(Mode(name_mode(weights, sr, app_share, app_top), complex(vals[k]), weights, phases, app_share, sr))
    out.sort(key=lambda m: -m.frequency_rad_s)
    _number_repeats(out)
    return out


_ORDINALS = {2: "2nd", 3: "3rd"}


def _number_repeats(ms: list[Mode]) -> None:
    """Repeated names get ordinal prefixes in order of decreasing frequency, as the paper's '2nd longitudinal'."""
    seen: dict[str, int] = {}
    for m in ms:
        k = seen.get(m.name, 0) + 1
        seen[m.name] = k
        if k > 1:
            m.name = f"{_ORDINALS.get(k, f'{k}th')} {m.name}"


def find_mode(ms: list[Mode], name: str) -> Mode:
    for m in ms:
        if m.name == name:
            return m
    raise KeyError(f"no mode named '{name}'; modes: {', '.join(m.name for m in ms)}")
