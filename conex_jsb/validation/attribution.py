"""Attribution: which missing effect explains the residual? Stepwise output-error search over the library.

For each candidate effect, its parameter is fitted by output error (a coarse grid over its bounds, then a
bounded scalar search) against the run, with everything accepted so far held in. The fit cost is the
negative log-likelihood of Gaussian residuals with an unknown variance per channel, counted with the
channel's *effective* number of samples (residuals are coloured; see residuals.effective_samples):

    J = sum_c (n_eff_c / 2) ln(SSE_c / N)

so ``LR = 2 (J_0 - J_1) = sum_c n_eff_c ln(SSE_0c / SSE_1c)`` is ~ chi2(k) when the candidate explains
nothing. Candidates are ranked by AIC = 2 J + 2 k. The best is added when (a) its LR test passes at the
false-alarm probability shared (Bonferroni) over all candidates of the step, (b) it cuts some channel's rms
residual by at least ``min_rms_reduction_fraction``, and (c) its fit is not stuck on a bound. Then the
search repeats until nothing passes. Parameter uncertainties come from the output-error Fisher information
with the same n_eff weighting (the colour of the residual widens them by sqrt(N / n_eff)).
Pure computation: candidates run in worker processes, no files.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from scipy import stats
from scipy.optimize import minimize, minimize_scalar

from ..config import Config
from ..effects import library
from ..effects.base import Applied, Effect
from .replay import Replayer, ReplayResult
from .residuals import effective_samples


@dataclass(frozen=True)
class Settings:
    false_alarm_probability: float = 0.01
    min_rms_reduction_fraction: float = 0.10
    max_effects_count: int = 4
    grid_points_count: int = 7
    local_iterations_count: int = 12
    workers_count: int = 0

    @staticmethod
    def from_config(cfg: Config) -> "Settings":
        s = cfg.section("validation")
        return Settings(float(s["false_alarm_probability"]), float(s["min_rms_reduction_fraction"]),
                        int(s["max_effects_count"]), int(s["grid_points_count"]), int(s["local_iterations_count"]),
                        int(s["workers_count"]))


@dataclass
class Fit:
    effect: Effect
    values: tuple[float, ...]
    cost: float                        # J at the fit
    sse: dict[str, float]
    evaluations: int
    at_bound: bool = False
    lr: float = 0.0
    p_value: float = 1.0
    aic: float = math.inf
    rms_reduction: dict[str, float] = field(default_factory=dict)
    accepted: bool = False
    reason: str = ""

    @property
    def name(self) -> str:
        return self.effect.name


def sse_of(measured: Mapping[str, np.ndarray], pred: Mapping[str, np.ndarray], channels) -> dict[str, float]:
    out = {}
    for q in channels:
        e = measured[q] - pred[q]
        out[q] = float(np.sum(e * e)) if np.all(np.isfinite(e)) else math.inf
    return out


def cost_of(sse: Mapping[str, float], n_eff: Mapping[str, float], n: int) -> float:
    total = 0.0
    for q, s in sse.items():
        if not math.isfinite(s):
            return math.inf
        total += 0.5 * n_eff[q] * math.log(max(s, 1e-300) / n)
    return total


class Problem:
    """One run's fitting problem, shared by the candidate fits (and sent to worker processes)."""

    def __init__(self, t_s, channels, cfg: Config):
        self.replayer = Replayer(t_s, channels, cfg)
        self.measured = self.replayer.measured
        self.channels = self.replayer.outputs
        self.n = int(len(t_s))

    def predict(self, applied: Sequence[Applied], base: ReplayResult | None = None) -> ReplayResult:
        if base is not None and applied and applied[-1].effect.place == "sensor":
            return self.replayer.sensors_only(base, applied)
        return self.replayer.run(applied)

    def sse(self, applied, base=None) -> dict[str, float]:
        try:
            return sse_of(self.measured, self.predict(applied, base).channels, self.channels)
        except Exception:   # noqa: BLE001 - a candidate that cannot be simulated (no equilibrium) explains nothing
            return {q: math.inf for q in self.channels}


def fit_candidate(problem: Problem, effect: Effect, accepted: Sequence[Applied], n_eff: Mapping[str, float],
                  base: ReplayResult | None, settings: Settings) -> Fit:
    """Fit ``effect``'s single parameter (grid, then bounded Brent) with ``accepted`` held in."""
    if effect.n_params != 1:
        raise NotImplementedError(f"effect '{effect.name}': only one-parameter effects are fitted")
    par = effect.parameters[0]
    lo, hi = par.lower, par.upper
    n_eval = 0
    cache: dict[float, tuple[float, dict]] = {}

    def J(v: float) -> float:
        nonlocal n_eval
        v = float(min(max(v, lo), hi))
        if v not in cache:
            n_eval += 1
            sse = problem.sse(list(accepted) + [Applied(effect, (v,))], base)
            cache[v] = (cost_of(sse, n_eff, problem.n), sse)
        return cache[v][0]

    grid = sorted(set(np.linspace(lo, hi, settings.grid_points_count).tolist() + [par.absent]))
    costs = [J(v) for v in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    if math.isfinite(costs[i]) and b > a:
        minimize_scalar(J, bounds=(a, b), method="bounded",
                        options={"xatol": par.typical * 1e-3, "maxiter": settings.local_iterations_count})
    v_best = min(cache, key=lambda v: cache[v][0])
    span = hi - lo
    at_bound = (v_best - lo) < 1e-3 * span or (hi - v_best) < 1e-3 * span
    return Fit(effect, (v_best,), cache[v_best][0], cache[v_best][1], n_eval, at_bound)


# ---- worker processes ---------------------------------------------------------------------------------------
_WORKER: dict = {}


def _init_worker(t_s, channels, cfg):
    _WORKER["problem"] = Problem(t_s, channels, cfg)


def _fit_in_worker(args):
    effect, accepted, n_eff, settings, dz, eq = args
    problem = _WORKER["problem"]
    problem.replayer._dz_guess, problem.replayer._eq_guess = dz, eq
    return fit_candidate(problem, effect, accepted, n_eff, None, settings)


def _worker_count(settings: Settings) -> int:
    n = settings.workers_count or len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, int(n or 1))


@dataclass
class Step:
    candidates: list[Fit]              # ranked, best first
    accepted: Fit | None
    cost_before: float
    n_eff: dict[str, float]


@dataclass
class Attribution:
    steps: list[Step]
    applied: list[Applied]
    uncertainty: list[dict]            # per applied effect: {"std": ..., "ci95": [lo, hi], ...}
    baseline: ReplayResult
    final: ReplayResult
    n_eff_final: dict[str, float]


def _score(fit: Fit, sse0: Mapping[str, float], n_eff: Mapping[str, float], n_candidates: int,
           settings: Settings) -> None:
    k = fit.effect.n_params
    lr = 0.0
    red = {}
    for q, s0 in sse0.items():
        s1 = fit.sse[q]
        if not math.isfinite(s1):
            lr = -math.inf
            break
        lr += n_eff[q] * math.log(max(s0, 1e-300) / max(s1, 1e-300))
        red[q] = 1.0 - math.sqrt(s1 / s0) if s0 > 0 else 0.0
    fit.lr = lr
    fit.p_value = float(stats.chi2.sf(lr, k)) if math.isfinite(lr) and lr > 0 else 1.0
    fit.aic = 2.0 * fit.cost + 2.0 * k
    fit.rms_reduction = red
    alpha = settings.false_alarm_probability / max(n_candidates, 1)
    best_red = max(red.values()) if red else 0.0
    if fit.p_value >= alpha:
        fit.reason = f"not significant (p = {fit.p_value:.3g} >= {alpha:.3g})"
    elif best_red < settings.min_rms_reduction_fraction:
        fit.reason = (f"significant but small: best rms reduction {100 * best_red:.1f} % "
                      f"< {100 * settings.min_rms_reduction_fraction:.0f} %")
    elif fit.at_bound:
        fit.reason = "fit stopped on a parameter bound: not a credible explanation"
    else:
        fit.reason = "passes"


def _refine(problem: Problem, applied: list[Applied], n_eff, max_evals: int) -> list[Applied]:
    """Joint refit of every accepted effect's parameter (Powell, bounded)."""
    if len(applied) < 2:
        return applied
    lows = np.array([a.effect.parameters[0].lower for a in applied])
    highs = np.array([a.effect.parameters[0].upper for a in applied])
    scale = np.array([a.effect.parameters[0].typical for a in applied])
    x0 = np.array([a.values[0] for a in applied])

    def J(z):
        v = np.clip(x0 + z * scale, lows, highs)
        trial = [Applied(a.effect, (float(x),)) for a, x in zip(applied, v)]
        return cost_of(problem.sse(trial), n_eff, problem.n)

    res = minimize(J, np.zeros(len(applied)), method="Powell",
                   options={"maxfev": max_evals, "xtol": 1e-3, "ftol": 1e-6})
    if res.fun <= J(np.zeros(len(applied))):
        v = np.clip(x0 + res.x * scale, lows, highs)
        return [Applied(a.effect, (float(x),)) for a, x in zip(applied, v)]
    return applied


def uncertainty(problem: Problem, applied: list[Applied], final: ReplayResult, n_eff: Mapping[str, float]
                ) -> list[dict]:
    """1-sigma and 95 % intervals from the Fisher information of the n_eff-weighted output error."""
    if not applied:
        return []
    sens = []
    for i, a in enumerate(applied):
        p = a.effect.parameters[0]
        h = 0.05 * p.typical
        v = a.values[0]
        up, dn = min(v + h, p.upper), max(v - h, p.lower)
        preds = []
        for x in (up, dn):
            trial = list(applied)
            trial[i] = Applied(a.effect, (x,))
            preds.append(problem.predict(trial).channels)
        sens.append({q: (preds[0][q] - preds[1][q]) / (up - dn) for q in problem.channels})
    m = len(applied)
    fisher = np.zeros((m, m))
    sse = sse_of(problem.measured, final.channels, problem.channels)
    for q in problem.channels:
        w = n_eff[q] / max(sse[q], 1e-300)
        for i in range(m):
            for j in range(m):
                fisher[i, j] += w * float(np.nansum(sens[i][q] * sens[j][q]))
    # The channels' residuals are correlated with each other (one mis-started mode shows in many channels):
    # summing their information as if independent overcounts it by C / C_eff, C_eff the participation
    # ratio of the residual correlation matrix across channels.
    res = np.array([np.nan_to_num(problem.measured[q] - final.channels[q]) for q in problem.channels])
    res = res - res.mean(axis=1, keepdims=True)
    sd = res.std(axis=1)
    res = res[sd > 0] / sd[sd > 0, None]
    lam = np.clip(np.linalg.eigvalsh(res @ res.T / res.shape[1]), 0.0, None) if res.size else np.ones(1)
    c_eff = float(lam.sum() ** 2 / max(float((lam ** 2).sum()), 1e-300))
    channel_inflation = max(1.0, len(problem.channels) / max(c_eff, 1.0))
    try:
        cov = np.linalg.inv(fisher) * channel_inflation
    except np.linalg.LinAlgError:
        cov = np.full((m, m), np.inf)
    out = []
    n_ratio = {q: problem.n / n_eff[q] for q in problem.channels}
    for i, a in enumerate(applied):
        sd = float(math.sqrt(cov[i, i])) if np.isfinite(cov[i, i]) and cov[i, i] >= 0 else math.inf
        v = a.values[0]
        corr = {applied[j].name: float(cov[i, j] / math.sqrt(cov[i, i] * cov[j, j]))
                for j in range(m) if j != i and cov[i, i] > 0 and cov[j, j] > 0}
        out.append({"parameter": a.effect.parameters[0].name, "value": v, "std": sd,
                    "ci95": [v - 1.96 * sd, v + 1.96 * sd], "correlation": corr,
                    "colour_inflation": float(math.sqrt(np.median(list(n_ratio.values())))),
                    "channel_correlation_inflation": float(math.sqrt(channel_inflation))})
    return out


def attribute(t_s, channels: Mapping[str, np.ndarray], cfg: Config, settings: Settings | None = None,
              effects: Sequence[Effect] | None = None, progress=None) -> Attribution:
    """Stepwise attribution on one prepared run. ``effects`` restricts the library (default: all applicable)."""
    settings = settings or Settings.from_config(cfg)
    problem = Problem(t_s, channels, cfg)
    applied: list[Applied] = []
    baseline = problem.predict(applied)
    current = baseline
    steps: list[Step] = []
    n_workers = _worker_count(settings)
    pool = None
    if n_workers > 1:
        pool = ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork"), initializer=_init_worker,
                                   initargs=(problem.replayer.t_s, channels, cfg))
    try:
        for _ in range(settings.max_effects_count):
            sse0 = sse_of(problem.measured, current.channels, problem.channels)
            n_eff = {q: effective_samples(problem.measured[q] - current.channels[q]) for q in problem.channels}
            cost0 = cost_of(sse0, n_eff, problem.n)
            cfg_now = current.cfg
            done = {a.name for a in applied}
            pool_cands = effects if effects is not None else library(cfg_now, problem.measured)
            cands = [e for e in pool_cands if e.name not in done and e.applicable(cfg_now, problem.measured)]
            sensor = [e for e in cands if e.place == "sensor"]
            heavy = [e for e in cands if e.place != "sensor"]
            fits = [fit_candidate(problem, e, applied, n_eff, current, settings) for e in sensor]
            if pool is not None and heavy:
                args = [(e, list(applied), n_eff, settings, problem.replayer._dz_guess, problem.replayer._eq_guess)
                        for e in heavy]
                fits += list(pool.map(_fit_in_worker, args))
            else:
                fits += [fit_candidate(problem, e, applied, n_eff, None, settings) for e in heavy]
            for f in fits:
                _score(f, sse0, n_eff, len(cands), settings)
            fits.sort(key=lambda f: f.aic)
            best = fits[0] if fits else None
            chosen = best if best is not None and best.reason == "passes" else None
            step = Step(fits, chosen, cost0, n_eff)
            steps.append(step)
            if progress:
                progress(step)
            if chosen is None:
                break
            chosen.accepted = True
            applied.append(Applied(chosen.effect, chosen.values))
            applied = _refine(problem, applied, n_eff, max_evals=12 * len(applied))
            current = problem.predict(applied)
    finally:
        if pool is not None:
            pool.shutdown()
    final = current
    n_eff_final = {q: effective_samples(problem.measured[q] - final.channels[q]) for q in problem.channels}
    unc = uncertainty(problem, applied, final, n_eff_final)
    return Attribution(steps, applied, unc, baseline, final, n_eff_final)
