"""Gain scheduling beyond the paper: (K, zeta, omega) of eq. (6) per airspeed from the linear model, and a
scheduled ACH that interpolates between the designs. Pure: no I/O.

A design at one airspeed maximises the smallest closed-loop damping ratio subject to
- stability with the gain scaled by ``10^(+-gain_margin_floor_db / 20)`` (both gain margins at least the floor:
  the plant is open-loop unstable, so K has a lower as well as an upper bound),
- ``|phase margin| >= phase_margin_floor_deg`` at every gain crossover (read on a frequency grid),
- a roll oscillation of ``disturbance_roll_rad`` at any frequency drives the hook within its travel and
  rate limits: ``max |C(jw)| d <= travel`` and ``max w |C(jw)| d <= rate``.
The search is Nelder-Mead (scipy) over log K, zeta, log omega from the paper's gains and a few other starts;
the poles come from python-control's closed loop at every trial.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize

from ..config import Config
from ..units import rad_to_deg
from .ach import AchSettings, GainSchedule, ach_settings
from .design import OSCILLATORY_IMAG_RAD_S, ach_plant, min_damping
from .settings import DesignSettings, design_settings

_GRID_RAD_S = np.logspace(-1.5, 1.7, 1500)
_BOUNDS = {"k": (0.5, 200.0), "zeta": (0.1, 2.0), "omega": (0.5, 15.0)}


def _c_jw(k, zeta, omega, washout, w):
    s = 1j * w
    return k * omega ** 2 * s / ((s + washout) * (s * s + 2 * zeta * omega * s + omega ** 2))


def _soft_min_damping(poles: np.ndarray, sharpness: float = 60.0) -> float:
    """A smooth lower bound of the smallest damping ratio (log-sum-exp), which also rewards raising the
    next-weakest modes -- the plain minimum is flat wherever a mode the hook cannot reach sets it."""
    osc = poles[poles.imag > OSCILLATORY_IMAG_RAD_S]
    if osc.size == 0:
        return 1.0
    z = -osc.real / np.abs(osc)
    return float(-np.log(np.sum(np.exp(-sharpness * (z - z.min())))) / sharpness + z.min())


@dataclass
class Evaluation:
    k_ft_per_rad: float
    zeta: float
    omega_rad_s: float
    min_damping_ratio: float
    soft_min_damping: float
    stable: bool
    gain_margin_ok: bool
    min_abs_phase_margin_deg: float
    travel_ft: float
    rate_ft_s: float
    feasible: bool


UNREACHABLE_RESIDUE = 1e-6   # an open-loop mode whose residue in y_cmd -> measurement is below this fraction of
                             # the largest one is out of the hook's reach (e.g. the longitudinal modes of a
                             # symmetric trim: 1e-9 and below in the coupled model, the lateral ones 1e-3..1)


def _eq6_realization(k: float, zeta: float, omega: float, washout: float):
    """Eq. (6) in controllable canonical form (A, B, C): ``K w^2 s / (s^3 + d2 s^2 + d1 s + d0)``, strictly
    proper. Built directly, not by python-control's tf -> ss conversion and feedback, which cost several times
    more per closed loop on the ~30-state coupled model (the poles agree: tests/control)."""
    d = np.polymul([1.0, washout], [1.0, 2.0 * zeta * omega, omega * omega])
    a = np.zeros((3, 3))
    a[0, :] = -d[1:]
    a[1, 0] = a[2, 1] = 1.0
    return a, np.array([[1.0], [0.0], [0.0]]), np.array([[0.0, k * omega * omega, 0.0]])


class DesignProblem:
    """One airspeed's design problem on a fixed plant (its frequency response computed once).

    ``reachable_only``: the damping objective ignores the closed-loop poles that sit on open-loop modes the
    hook cannot reach (residue below ``UNREACHABLE_RESIDUE``); stability still counts every pole."""

    def __init__(self, plant: control.StateSpace, base: AchSettings, floors: DesignSettings,
                 reachable_only: bool = False):
        self.plant, self.base, self.floors = plant, base, floors
        self.p_jw = np.asarray(plant(1j * _GRID_RAD_S)).reshape(-1)
        self._abcd = tuple(np.asarray(m, float) for m in (plant.A, plant.B, plant.C, plant.D))
        self.unreachable = np.array([], complex)
        if reachable_only:
            a, b, c, _ = self._abcd
            lam, v = np.linalg.eig(a)
            res = np.abs((c @ v).ravel() * (np.linalg.solve(v, b)).ravel())
            self.unreachable = lam[res < UNREACHABLE_RESIDUE * res.max()]

    def closed_loop_poles(self, k: float, zeta: float, omega: float) -> np.ndarray:
        """Poles of ``1 + C P = 0`` (negative feedback, as design.closed_loop)."""
        a, b, c, d = self._abcd
        ac, bc, cc = _eq6_realization(k, zeta, omega, self.base.washout_rad_s)
        # u = -cc xc (eq. 6 is strictly proper); y = c x + d u drives the compensator
        a_cl = np.block([[a, -b @ cc], [bc @ c, ac - bc @ d @ cc]])
        return np.linalg.eigvals(a_cl)

    def _objective_poles(self, poles: np.ndarray) -> np.ndarray:
        if self.unreachable.size == 0:
            return poles
        keep = np.ones(poles.size, bool)
        for lam in self.unreachable:
            dist = np.where(keep, np.abs(poles - lam), np.inf)
            j = int(np.argmin(dist))
            if dist[j] <= 1e-4 * (1.0 + abs(lam)):
                keep[j] = False
        return poles[keep]

    def evaluate(self, k: float, zeta: float, omega: float) -> Evaluation:
        f, b = self.floors, self.base
        poles = self.closed_loop_poles(k, zeta, omega)
        stable = bool(np.all(poles.real < 0))
        scale = 10 ** (f.gain_margin_floor_db / 20)
        gm_ok = stable and all(np.all(self.closed_loop_poles(k * g, zeta, omega).real < 0) for g in (scale, 1 / scale))
        poles = self._objective_poles(poles)
        c = _c_jw(k, zeta, omega, b.washout_rad_s, _GRID_RAD_S)
        loop = c * self.p_jw
        mag = np.abs(loop)
        cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
        pms = [(rad_to_deg(np.angle(-loop[i])) + 180.0) % 360.0 - 180.0 for i in cross]
        min_pm = min((abs(p) for p in pms), default=180.0)
        travel = float(np.max(np.abs(c)) * f.disturbance_roll_rad)
        rate = float(np.max(np.abs(c) * _GRID_RAD_S) * f.disturbance_roll_rad)
        feasible = (gm_ok and min_pm >= f.phase_margin_floor_deg and travel <= b.travel_limit_ft
                    and rate <= b.rate_limit_ft_s)
        return Evaluation(float(k), float(zeta), float(omega), min_damping(poles), _soft_min_damping(poles), stable,
                          gm_ok, float(min_pm),
                          travel, rate, feasible)

    def _cost(self, z: np.ndarray) -> float:
        k, zeta, omega = math.exp(z[0]), z[1], math.exp(z[2])
        lo = [math.log(_BOUNDS["k"][0]), _BOUNDS["zeta"][0], math.log(_BOUNDS["omega"][0])]
        hi = [math.log(_BOUNDS["k"][1]), _BOUNDS["zeta"][1], math.log(_BOUNDS["omega"][1])]
        out = sum(max(0.0, l - v) + max(0.0, v - h) for v, l, h in zip(z, lo, hi))
        if out > 0:
            return 10.0 + out
        e = self.evaluate(k, zeta, omega)
        f, b = self.floors, self.base
        penalty = (0.0 if e.gain_margin_ok else 1.0) \
            + max(0.0, f.phase_margin_floor_deg - e.min_abs_phase_margin_deg) / 90.0 \
            + max(0.0, e.travel_ft / b.travel_limit_ft - 1.0) + max(0.0, e.rate_ft_s / b.rate_limit_ft_s - 1.0)
        return -e.soft_min_damping + 2.0 * penalty

    def optimise(self, starts: list[tuple[float, float, float]]) -> Evaluation:
        """Nelder-Mead from ``starts`` and from the two best points of a coarse grid."""
        grid = [(k, z, w) for k in np.geomspace(2.0, 80.0, 8) for z in (0.3, 0.6, 0.9, 1.3)
                for w in np.geomspace(1.5, 8.0, 6)]
        seeds = sorted(grid, key=lambda g: self._cost(np.array([math.log(g[0]), g[1], math.log(g[2])])))[:2]
        best = None
        for k, zeta, omega in list(starts) + seeds:
            r = minimize(self._cost, np.array([math.log(k), zeta, math.log(omega)]), method="Nelder-Mead",
                         options={"xatol": 1e-3, "fatol": 1e-5, "maxiter": 400})
            e = self.evaluate(math.exp(r.x[0]), r.x[1], math.exp(r.x[2]))
            if best is None or (e.feasible, e.min_damping_ratio) > (best.feasible, best.min_damping_ratio):
                best = e
        return best


def design_schedule(cfg: Config, kind: str = "lagged-roll", airspeeds_kt=None, linear_models=None,
                    reachable_only: bool = False, progress=None) -> GainSchedule:
    """Design (K, zeta, omega) at each airspeed of ``[controllers.design].airspeeds_kt`` (or ``airspeeds_kt``).
    ``linear_models``: one per airspeed (anything with ``.sys``, or a StateSpace); ``reachable_only``: see
    DesignProblem; ``progress(i, n)`` after each airspeed."""
    from ..load.linearize import linearize
    floors = design_settings(cfg)
    base = ach_settings(cfg, kind)
    speeds = list(airspeeds_kt or floors.airspeeds_kt)
    designs, fixed = [], []
    prev = None
    for i, v in enumerate(speeds):
        lm = linear_models[i] if linear_models is not None else linearize(cfg, v)
        problem = DesignProblem(ach_plant(getattr(lm, "sys", lm), base.measurement), base, floors, reachable_only)
        paper = problem.evaluate(base.k_ft_per_rad, base.zeta, base.omega_rad_s)
        starts = [(base.k_ft_per_rad, base.zeta, base.omega_rad_s), (10.0, 0.5, 2.0), (40.0, 0.8, 5.0)]
        if prev is not None:
            starts.insert(0, (prev.k_ft_per_rad, prev.zeta, prev.omega_rad_s))
        best = problem.optimise(starts)
        if paper.feasible and paper.min_damping_ratio > best.min_damping_ratio:
            best = paper        # never worse than the fixed gains where they are admissible
        designs.append(best)
        fixed.append(paper)
        prev = best
        if progress is not None:
            progress(i + 1, len(speeds))
    return GainSchedule(base.measurement, speeds, designs, fixed)
