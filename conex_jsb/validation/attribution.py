"""Attribution: which missing effect explains the residual? Stepwise output-error search over the library.

Each step has a *frame*, built from the current model (declared + accepted effects):

* channel weights ``w_c = 1 / sigma_c^2`` from the current residual (Gaussian, unknown variance per channel);
* the initial state as a nuisance: the replay starts from the state estimated from the first samples, and
  the output sensitivities to every initial-state component (one replay each) span a subspace that is
  projected out of every residual of the step. The initial-state error is thus eliminated the same way, by
  output error over the whole run, for the null model and for every candidate: a candidate is neither
  rewarded nor penalised for moving the estimated start (it used to be: a 0.16 % inertia change "explained"
  a mis-started transient on clean data).

For each candidate its parameter is fitted (grid over its bounds, then bounded Brent) on the projected,
weighted cost ``C = sum_c w_c |P e_c|^2``. With ``r0``/``r1`` the projected weighted residuals of the null and
the fit and ``d = r0 - r1`` the change the candidate makes, the colour-robust test statistic is

    T = (d . r0)^2 / (N * LRV(s)),   s_t = sum_c d_c(t) r1_c(t)

(LRV: long-run variance, residuals.long_run_variance). ``d . r0`` is what the candidate explains; ``N LRV(s)``
is its variance under "explains nothing" when the residual is coloured in time *and* correlated across
channels (a heteroscedasticity-and-autocorrelation-consistent score test; white independent residuals give
the ordinary likelihood ratio), plus what an error of the measured airspeed's level (its own noise, an
input: errors in variables) could make the candidate appear to explain. ``T ~ chi2(k)``, k = parameters (+ 1 for an effect that switches a model
choice). Candidates are ranked by AIC: ``2k - sum_c n_eff_c ln(C0_c / C1_c)`` (Gaussian, unknown variance
per channel, each channel's samples counted by their effective number). The best-ranked one that passes is
added when
(a) ``p < false_alarm_probability / candidates`` (Bonferroni), (b) it cuts the total weighted cost of the
channels it acts on by at least ``min_cost_reduction_fraction`` (all channels for a model or input effect,
its own for a sensor bias or scale), (c) its fit is not on a bound, (d) it changes some channel by at least
what that channel's instrument resolves (``instrument_resolution_*``: a record without noise otherwise "finds"
its numerical residue). Accepted effects are refitted jointly
and the search repeats until nothing passes.

Uncertainty: the sandwich ``G^-1 Omega G^-1``, ``G = J^T J`` from the projected weighted sensitivities J of
the final fit and ``Omega`` the long-run covariance of the scores ``J_t^T r_t``: it is widened by the colour
of the residuals and by their correlation across channels, as measured on this run, not assumed. The
measured airspeed is an input with noise: the uncertainty of its level (long-run variance of its fit's
residual) is propagated through the sensitivity of the outputs to it (errors in variables).
Pure computation: candidates run in worker processes, no files.
"""

from __future__ import annotations

import copy
import math
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, fields
from typing import Mapping, Sequence

import numpy as np
from scipy import stats
from scipy.optimize import minimize, minimize_scalar

from ..config import Config
from ..effects import library
from ..effects.base import Applied, Effect, Parameter
from ..effects.instruments import resolution
from ..load.model import I_HOOK, N_STATES, STATE_TABLE
from .replay import Replayer, ReplayResult, flight_window_s, smooth_airspeed
from .intervals import sandwich
from .proposal import propose
from .residuals import effective_samples, long_run_variance, profile_cost, robust_statistic

# initial-state components treated as nuisance parameters (all but the hook actuator, which the hook input -
# command or measured position - drives); perturbation = this fraction of the state's typical scale
NUISANCE_STATES = tuple(i for i in range(N_STATES) if i != I_HOOK)
NUISANCE_STEP = 0.1
_RANK_TOL = 1e-6
# a proposed term outside the library replaces a passing library effect only when it ranks better by this much
# (AIC; > 10: "essentially no support" for the worse model, Burnham & Anderson): a term equivalent to the
# effect (N = k r for a linear yaw damping) ties within noise and the library effect is kept. choice
STAND_IN_AIC_MARGIN = 10.0


def screen_windows(k: int, settings: "Settings") -> list[int] | None:
    """The windows a flight's model candidates are screened on (None: fitted on the whole record): with
    ``flight_screen_windows_min_count`` windows or more, a third of them (at least two), spread after the first."""
    if k < settings.flight_screen_windows_min_count:
        return None
    return sorted({int(i) for i in np.round(np.linspace(1, k - 1, max(2, k // 3)))})


@dataclass(frozen=True)
class Settings:
    """The ``[validation]`` section's search settings (values and provenance in presets/validation.toml)."""

    false_alarm_probability: float
    min_cost_reduction_fraction: float
    max_effects_count: int
    grid_points_count: int
    local_iterations_count: int
    workers_count: int
    # a flight: its windows (multiple shooting), the screening of its candidates, its start fit
    flight_window_swing_periods: float
    flight_screen_windows_min_count: int
    flight_screen_keep_count: int
    flight_own_start_refits_count: int
    flight_start_rounds_count: int
    flight_start_tolerance_probability: float

    @staticmethod
    def from_config(cfg: Config) -> "Settings":
        s = cfg.section("validation")
        kind = {"float": float, "int": int}
        return Settings(**{f.name: kind[f.type](s[f.name]) for f in fields(Settings)})


@dataclass
class Fit:
    effect: Effect
    values: tuple[float, ...]
    cost: float                        # projected weighted cost C at the fit
    channel_cost: dict[str, float]     # its per-channel parts
    evaluations: int
    at_bound: bool = False
    lr: float = 0.0                    # the colour-robust statistic T
    dof: int = 1
    p_value: float = 1.0
    aic: float = math.inf              # 2k - T: colour-robust AIC relative to the step's null (lower is better)
    cost_reduction: float = 0.0        # fraction of the weighted cost of the channels it acts on
    rms_reduction: dict[str, float] = field(default_factory=dict)
    # the channel it changes most for its instrument: (quantity, rms change (internal units), over resolution)
    visible: tuple[str, float, float] | None = None
    accepted: bool = False
    reason: str = ""

    @property
    def name(self) -> str:
        return self.effect.name


class Problem:
    """One run's fitting problem, shared by the candidate fits (and inherited by worker processes)."""

    def __init__(self, t_s, channels, cfg: Config, hook_stations_b_ft=None, settings: "Settings | None" = None):
        # a flight is replayed in windows of a few swing periods, each with its own start (multiple shooting;
        # presets/validation.toml's flight_window_swing_periods says why)
        self.settings = settings or Settings.from_config(cfg)
        t = np.asarray(t_s, float)
        window_s = None if hook_stations_b_ft is None else flight_window_s(
            t - t[0], channels, self.settings.flight_window_swing_periods)
        self.replayer = Replayer(t_s, channels, cfg, hook_stations_b_ft, window_s)
        # a flight's candidates start from the refinement of the frame's model (Frame._build refines it)
        self.replayer.hold_refinement = True
        self.measured = self.replayer.measured
        self.channels = self.replayer.outputs
        self.n = int(len(t_s))
        self.y = np.column_stack([self.measured[q] for q in self.channels])    # N x C
        self.resolution = np.array([resolution(cfg, q) for q in self.channels])   # per channel, internal units

    def predict(self, applied: Sequence[Applied], base: ReplayResult | None = None,
                x0: np.ndarray | None = None, only=None, outside: ReplayResult | None = None) -> ReplayResult:
        if base is not None and applied and applied[-1].effect.place == "sensor":
            return self.replayer.sensors_only(base, applied)
        return self.replayer.run(applied, x0, only, outside)

    def prediction(self, applied, base=None, x0=None, only=None, outside=None) -> np.ndarray | None:
        """N x C predicted channels, or None when the candidate cannot be simulated (explains nothing).
        ``only``: replay just these windows of a windowed flight, ``outside`` (a replay) standing elsewhere."""
        try:
            res = self.predict(applied, base, x0, only, outside)
        except Exception:   # noqa: BLE001 - no equilibrium, a failed start: the candidate explains nothing
            return None
        p = np.column_stack([res.channels[q] for q in self.channels])
        return p if np.all(np.isfinite(p)) else None


@dataclass(frozen=True)
class _AirspeedLevel(Effect):
    """Internal: a constant offset of the airspeed that drives the replay (its measurement uncertainty)."""
    name: str = "airspeed_level"
    place: str = "input"
    parameters: tuple = (Parameter("offset_fps", -100.0, 100.0, 0.0, 0.1),)

    def transform_inputs(self, t_s, inputs, values):
        out = dict(inputs)
        out["airspeed"] = out["airspeed"] + float(values[0])
        return out


def airspeed_level_variance(problem: Problem) -> float:
    """Variance of the driving airspeed's level: the long-run variance of what its fit leaves, over N
    (the mean of coloured noise is uncertain by far more than sigma^2 / N)."""
    if "airspeed" not in problem.measured:
        return 0.0
    rp = problem.replayer
    v = np.asarray(problem.measured["airspeed"], float)
    e = v - smooth_airspeed(rp.t_rel, v, rp.airspeed_knot_s)
    return long_run_variance(e) / max(e.size, 1)


class Frame:
    """One step's weights, initial-state nuisance subspace and null residual."""

    def __init__(self, problem: Problem, applied: Sequence[Applied], n_workers: int = 1):
        self.channels = problem.channels
        self.applied = list(applied)
        # a flight record starts mid-motion: the first-instant estimate holds the aerodynamic filter states at
        # rest, where they are not (3 s into a swing the lagged sideslip was -1.26 deg against 0.02 at rest,
        # and at rest they left 1-92 % NRMS on a clean flight). The start is then fitted by output error
        # over the whole run (Gauss-Newton on the projection's own sensitivities, every nuisance state), and
        # the fitted correction joins every candidate's estimated start (Replayer.start_correction); it stops
        # when the next correction would explain no more than noise (chi2 on the subspace's rank), at most
        # flight_start_rounds_count builds
        rp = problem.replayer
        rounds = problem.settings.flight_start_rounds_count if rp.flight is not None else 1
        self._build(problem, n_workers)
        for _ in range(rounds - 1):
            alpha = problem.settings.flight_start_tolerance_probability
            if self.start_excess <= stats.chi2.isf(alpha, self.rank) and abs(self.start_gain) <= stats.chi2.isf(alpha, 1):
                break   # what the next correction would explain is noise, and the last one changed the fit by less
            try:
                with rp.starts_kept(on_error_only=True):
                    rp.start_correction = rp.start_correction + self.dx0
                    if self.windowed:   # the later windows' starts, absolute, for this model's rest state
                        rp.window_starts = self.base.starts[1:] + self.dx0_windows[1:]
                        rp.window_ref_eq = self.base.x_eq.copy()
                    self._build(problem, n_workers)
            except RuntimeError:   # the step left the model's reach: keep the last start that replayed
                self._build(problem, n_workers)
                break
        if self.windowed and rp.window_starts is None:   # the candidates replay the later windows from here
            rp.window_starts, rp.window_ref_eq = self.base.starts[1:].copy(), self.base.x_eq.copy()

    def _build(self, problem: Problem, n_workers: int) -> None:
        applied = self.applied
        with problem.replayer.refining():   # the frame's model: its own start refinement, held for its candidates
            self.base = problem.predict(applied)
        pred0 = np.column_stack([self.base.channels[q] for q in self.channels])
        if not np.all(np.isfinite(pred0)):
            raise RuntimeError(f"the model {[a.name for a in applied] or 'declared'} cannot replay this run "
                               f"(diverged at t = {self.base.diverged_at_s} s)")
        e0 = problem.y - pred0
        # what the last start correction changed beyond its linear part: the projected cost in the previous
        # build's weights and subspace, before and after (colour-scaled as start_excess; none at the first)
        self.start_gain = math.inf
        if getattr(self, "c0", None) is not None:
            r = self.project(e0 * np.sqrt(self.w))
            self.start_gain = (float(np.sum(self.c0)) - float(np.sum(r * r))) * self.n_eff_median / problem.n
        # sensitivities to the initial state, per unit of NUISANCE_STEP * scale (independent replays: parallel).
        # A windowed flight: one replay per state perturbs it in every window at once; the windows replay
        # independently, so each window's part of the change is that window's own start sensitivity
        windows = self._windows = problem.replayer.windows
        self.windowed = len(windows) > 1
        starts = []
        for i in NUISANCE_STATES:
            x0 = self.start_states(np.zeros_like(self.base.starts))
            x0[..., i] += NUISANCE_STEP * STATE_TABLE[i].scale
            starts.append(x0)
        preds = _map(_predict_in_worker, [(applied, x0) for x0 in starts], n_workers, problem=problem)
        sens = []   # (window, state, its sensitivity on the window's samples (n_w x C), zero elsewhere)
        for i, p in zip(NUISANCE_STATES, preds):
            if p is not None:
                d = p - pred0
                for w, (i0, i1) in enumerate(windows):
                    dw = d[i0:i1]
                    if np.any(dw != 0.0):
                        sens.append((w, i, dw))
        self.w = 1.0 / np.maximum(np.mean(e0 * e0, axis=0), 1e-300)
        for _ in range(2):   # weights from the projected residual (the start's error removed)
            self._basis(sens)
            r = self.project(e0 * np.sqrt(self.w))
            self.w = self.w * problem.n / np.maximum(np.sum(r * r, axis=0), 1e-300)
        self._basis(sens)
        self._null(problem, e0)
        # the measured airspeed's level is uncertain (errors in variables): its output signature and variance
        # (a flight's replay is driven by the hooks' speed, not the airspeed column: nothing to propagate)
        self.var_v = airspeed_level_variance(problem) if problem.replayer.flight is None else 0.0
        self.sv = None
        if self.var_v > 0:
            h = 0.3
            pv = [problem.prediction(self.applied + [Applied(_AirspeedLevel(), (x,))], None,
                                     self.start_states(np.zeros_like(self.base.starts))) for x in (h, -h)]
            if pv[0] is not None and pv[1] is not None:
                self.sv = self.project((pv[0] - pv[1]) / (2 * h) * np.sqrt(self.w))

    def _null(self, problem: Problem, e0: np.ndarray) -> None:
        """The null residual ``e0`` (N x C, measured - replayed) weighted and projected, its per-channel cost and
        effective samples, and the initial-state correction the projection stands for."""
        r_raw = e0 * np.sqrt(self.w)
        self.r0 = self.project(r_raw)
        self.c0 = np.sum(self.r0 * self.r0, axis=0)
        self.n_eff = np.array([effective_samples(self.r0[:, j]) for j in range(self.r0.shape[1])])
        self.n_eff_median = float(np.median(self.n_eff))
        # the weighted cost the start correction removes, in units of what noise alone would (the colour: N /
        # N_eff): ~ chi2(rank) when the start is right, the start fit's stopping test
        self.start_excess = float(np.sum(r_raw * r_raw) - np.sum(self.c0)) * self.n_eff_median / problem.n
        # the initial-state correction the projection stands for (to replay the reported fits from it)
        self.dx0_windows = np.zeros((len(self._windows), N_STATES))
        flat = r_raw.ravel()
        for lo, hi, u, sv, v, w, states in self._blocks:
            coef = v @ ((u.T @ flat[lo:hi]) / sv)
            for i, c in zip(states, coef):
                self.dx0_windows[w, i] = c * NUISANCE_STEP * STATE_TABLE[i].scale
        self.dx0 = self.dx0_windows[0]

    def moved_to(self, problem: Problem, applied: Sequence[Applied]) -> "Frame":
        """This frame (weights, initial-state subspace, starts) with the null residual of ``applied``, the same
        effects at other values (one replay, no new frame build)."""
        new = copy.copy(self)
        new.applied = list(applied)
        new.base = problem.predict(new.applied)
        pred0 = np.column_stack([new.base.channels[q] for q in self.channels])
        if not np.all(np.isfinite(pred0)):
            raise RuntimeError(f"the model {[a.name for a in applied]} cannot replay this run "
                               f"(diverged at t = {new.base.diverged_at_s} s)")
        new._null(problem, problem.y - pred0)
        return new

    def start_states(self, dx0: np.ndarray) -> np.ndarray:
        """The replay's start moved by ``dx0`` (K, N_STATES): every window's (K, N_STATES) when windowed, else
        the one start (N_STATES,)."""
        x = self.base.starts + dx0
        return x if self.windowed else x[0]

    def _basis(self, sens):
        """The initial-state subspace, one orthonormal basis per window: a window's samples change only with its
        own start, so the weighted sensitivity matrix is block-diagonal and its SVD is the windows' own (the
        rank cut relative to the largest singular value of all)."""
        c = self.w.size
        blocks = []
        for w, (i0, i1) in enumerate(self._windows):
            cols = [(i, d) for ww, i, d in sens if ww == w]
            if cols:
                a = np.column_stack([(d * np.sqrt(self.w)).ravel() for _, d in cols])
                u, sv, vt = np.linalg.svd(a, full_matrices=False)
                blocks.append((i0 * c, i1 * c, u, sv, vt.T, w, [i for i, _ in cols]))
        top = max((float(b[3][0]) for b in blocks), default=0.0)
        self._blocks = []
        for lo, hi, u, sv, v, w, states in blocks:
            keep = sv > _RANK_TOL * top
            if np.any(keep):   # (flat rows lo:hi, basis, singular values, right vectors, window, its states)
                self._blocks.append((lo, hi, u[:, keep], sv[keep], v[:, keep], w, states))
        self.rank = sum(b[2].shape[1] for b in self._blocks)

    def project(self, r: np.ndarray) -> np.ndarray:
        """Remove the initial-state subspace from an N x C weighted residual."""
        if not self._blocks:
            return r
        out = np.array(r, dtype=float).ravel()
        for lo, hi, u, *_ in self._blocks:
            seg = out[lo:hi]
            seg -= u @ (u.T @ seg)
        return out.reshape(r.shape)

    def residual(self, problem: Problem, pred: np.ndarray | None) -> np.ndarray | None:
        return None if pred is None else self.project((problem.y - pred) * np.sqrt(self.w))


def fit_candidate(problem: Problem, frame: Frame, effect: Effect, accepted: Sequence[Applied],
                  base: ReplayResult | None, settings: Settings, only: Sequence[int] | None = None,
                  around: float | None = None) -> Fit:
    """Fit ``effect``'s single parameter (grid, then bounded Brent) with ``accepted`` held in; test it.
    ``only``: on these windows of a windowed flight (the null model's replay elsewhere: screening);
    ``around``: from this value (a screened one), the grid then its two neighbours one grid spacing away."""
    if effect.n_params != 1:
        raise NotImplementedError(f"effect '{effect.name}': only one-parameter effects are fitted")
    par = effect.parameters[0]
    lo, hi = par.lower, par.upper
    cache: dict[float, tuple[float, np.ndarray | None]] = {}

    def J(v: float) -> float:
        v = float(min(max(v, lo), hi))
        if v not in cache:
            r = frame.residual(problem, problem.prediction(list(accepted) + [Applied(effect, (v,))], base,
                                                           None, only, None if only is None else frame.base))
            cache[v] = (math.inf if r is None else profile_cost(r), r)
        return cache[v][0]

    if around is None:
        grid = sorted(set(np.linspace(lo, hi, settings.grid_points_count).tolist() + [par.absent]))
    else:
        h = (hi - lo) / max(settings.grid_points_count - 1, 1)
        grid = sorted({max(lo, around - h), float(around), min(hi, around + h)})
    costs = [J(v) for v in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    # an effect that moves nothing on this run (the airspeed's on a flight, whose hooks' speed drives) has one
    # cost everywhere: nothing to search
    if math.isfinite(costs[i]) and b > a and max(costs) > min(costs):
        minimize_scalar(J, bounds=(a, b), method="bounded",
                        options={"xatol": par.typical * 1e-3, "maxiter": settings.local_iterations_count})
    v_best = min(cache, key=lambda v: cache[v][0])
    span = hi - lo
    at_bound = (v_best - lo) < 1e-3 * span or (hi - v_best) < 1e-3 * span
    cost, r1 = cache[v_best]
    fit = Fit(effect, (v_best,), cost, {}, len(cache), at_bound)
    fit.dof = effect.n_params + (1 if effect.switch else 0)
    if r1 is None:
        fit.reason = "cannot be simulated over the whole run"
        return fit
    c1 = np.sum(r1 * r1, axis=0)
    fit.channel_cost = dict(zip(problem.channels, c1.tolist()))
    fit.rms_reduction = {q: 1.0 - math.sqrt(c1[j] / frame.c0[j]) if frame.c0[j] > 0 else 0.0
                         for j, q in enumerate(problem.channels)}
    acts = [j for j, q in enumerate(problem.channels) if not effect.channels or q in effect.channels]
    c0s = float(np.sum(frame.c0[acts]))
    fit.cost_reduction = 1.0 - float(np.sum(c1[acts])) / c0s if c0s > 0 else 0.0
    # what it changes in each channel's own units (the weights undone) against that channel's resolution
    change = np.sqrt(np.mean((frame.r0 - r1) ** 2, axis=0) / frame.w)
    ratio = change / np.maximum(problem.resolution, 1e-300)
    j = int(np.argmax(ratio))
    fit.visible = (problem.channels[j], float(change[j]), float(ratio[j]))
    # the test in the fit's own noise scale (each channel whitened by its residual at the fit)
    rescale = np.sqrt(r1.shape[0] / np.maximum(c1, 1e-300))
    fit.lr = robust_statistic(frame.r0 * rescale, r1 * rescale, None if frame.sv is None else frame.sv * rescale,
                              frame.var_v)
    fit.p_value = float(stats.chi2.sf(fit.lr, fit.dof)) if fit.lr > 0 else 1.0
    # AIC relative to the null: Gaussian likelihood with an unknown variance per channel; the samples are
    # counted by the step's median effective number (coloured residuals), the same for every candidate
    gain = 0.5 * frame.n_eff_median * float(np.sum(np.log(frame.c0 / np.maximum(c1, 1e-300))))
    fit.aic = 2.0 * fit.dof - 2.0 * gain
    return fit


def _decide(fit: Fit, n_candidates: int, settings: Settings) -> None:
    if fit.reason:
        return
    alpha = settings.false_alarm_probability / max(n_candidates, 1)
    if fit.p_value >= alpha:
        fit.reason = f"not significant (colour-robust p = {fit.p_value:.3g} >= {alpha:.3g})"
    elif fit.visible is not None and fit.visible[2] < 1.0:
        fit.reason = (f"below the instruments' resolution: changes no channel by more than its instrument "
                      f"resolves (at most {fit.visible[0]}, {fit.visible[2]:.2g} of its resolution)")
    elif fit.cost_reduction < settings.min_cost_reduction_fraction:
        fit.reason = (f"significant but small: cuts the weighted cost by {100 * fit.cost_reduction:.1f} % "
                      f"< {100 * settings.min_cost_reduction_fraction:.0f} %")
    elif fit.at_bound:
        fit.reason = "fit stopped on a parameter bound: not a credible explanation"
    else:
        fit.reason = "passes"


# ---- worker processes: forked per step, they inherit the problem and the step's frame ---------------------
_SHARED: dict = {}


def _fit_in_worker(args):
    effect, accepted, settings, only, around = args
    return fit_candidate(_SHARED["problem"], _SHARED["frame"], effect, accepted, None, settings, only, around)


def _fit_heavy(problem: Problem, frame: Frame, jobs: list[tuple], n_workers: int,
               meanwhile=lambda: []) -> tuple[list, list[Fit]]:
    """Model and input candidates (each evaluation a replay): ``jobs`` of (effect, accepted, settings, only,
    around), over the worker processes, ``meanwhile()`` run in this one as they work. Returns (what
    ``meanwhile`` returned, the fits)."""
    _SHARED.update(problem=problem, frame=frame)
    try:
        if n_workers > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork")) as pool:
                futs = [pool.submit(_fit_in_worker, j) for j in jobs]
                extra = meanwhile()
                return extra, [f.result() for f in futs]
        extra = meanwhile()
        return extra, [_fit_in_worker(j) for j in jobs]
    finally:
        _SHARED.clear()


def _predict_in_worker(args):
    applied, x0 = args
    return _SHARED["problem"].prediction(applied, None, x0)


def single_blas_thread():
    """Context: every loaded BLAS on one thread (restored on exit; threadpoolctl). The candidate fits already
    use every core as processes; OpenBLAS's own threads on top of them oversubscribe the cores and its spinning
    threads made the residual projection ~15x slower (measured: bench/bench_validation.py, 120 s run 183 ->
    131 s)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def _map(fn, items: list, n_workers: int, **shared) -> list:
    """``[fn(item) for item in items]`` over ``n_workers`` forked processes that inherit ``shared``."""
    if n_workers <= 1 or len(items) < 2:
        _SHARED.update(shared)
        try:
            return [fn(it) for it in items]
        finally:
            _SHARED.clear()
    _SHARED.update(shared)
    try:
        with ProcessPoolExecutor(min(n_workers, len(items)), mp_context=mp.get_context("fork")) as pool:
            return list(pool.map(fn, items))
    finally:
        _SHARED.clear()


def _worker_count(settings: Settings) -> int:
    if settings.workers_count:
        return max(1, int(settings.workers_count))
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, int(n))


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
    baseline: ReplayResult             # the declared model, from its output-error refined initial state
    final: ReplayResult                # the augmented model, likewise
    n_eff_final: dict[str, float]
    frequency_curves: dict | None = None   # set by report.build_report (measured and replayed FRFs)
    removed: list[dict] = field(default_factory=list)   # accepted, then dropped by the backward check
    proposed: list[dict] = field(default_factory=list)  # terms outside the library (proposal.py), best first
    proposal_ranking: list[dict] = field(default_factory=list)
    # the replay's windows (s from the record's start; one unless a long flight: multiple shooting)
    windows_s: list[tuple[float, float]] = field(default_factory=list)


def _refine(problem: Problem, frame: Frame, applied: list[Applied], max_evals: int) -> list[Applied]:
    """Joint refit of every accepted effect's parameter (Powell, bounded) on ``frame``'s cost (one parameter
    too: Powell's line search is then a bounded Brent from the current value)."""
    if not applied:
        return applied
    lows = np.array([a.effect.parameters[0].lower for a in applied])
    highs = np.array([a.effect.parameters[0].upper for a in applied])
    scale = np.array([a.effect.parameters[0].typical for a in applied])
    x0 = np.array([a.values[0] for a in applied])

    def trial(z):
        v = np.clip(x0 + z * scale, lows, highs)
        return [Applied(a.effect, (float(x),)) for a, x in zip(applied, v)]

    def J(z):
        r = frame.residual(problem, problem.prediction(trial(z)))
        return math.inf if r is None else profile_cost(r)

    res = minimize(J, np.zeros(len(applied)), method="Powell",
                   options={"maxfev": max_evals, "xtol": 1e-3, "ftol": 1e-6})
    return _polish(problem, frame, trial(res.x) if res.fun <= J(np.zeros(len(applied))) else applied)


def _polish(problem: Problem, frame: Frame, applied: list[Applied], iterations: int = 4) -> list[Applied]:
    """Gauss-Newton steps on the profile cost from the Powell refit, each kept only when it lowers the cost.

    Powell stopped short in the narrow valley of correlated parameters: in the paper story (cable curve and
    unsteady yaw) it left (1.00050, 1.00143) while (1.00025, 1.0) cost 29 less (the 1-sigma being 0.00025 and
    0.0008). The profile cost's Gauss-Newton matrix is ``sum_c (N / |r_c|^2) J_c^T J_c``."""
    def cost_of(ap):
        r = frame.residual(problem, problem.prediction(ap))
        return (math.inf, None) if r is None else (profile_cost(r), r)

    cur = list(applied)
    c, r = cost_of(cur)
    for _ in range(iterations):
        jac = _jacobian(problem, frame, cur)
        if r is None or jac is None:
            break
        sw = np.sqrt(r.shape[0] / np.maximum(np.sum(r * r, axis=0), 1e-300))
        a = np.column_stack([(j * sw).ravel() for j in jac])
        delta = np.linalg.lstsq(a, (r * sw).ravel(), rcond=None)[0]   # r = y - pred, d r / d v = -jac
        step, moved = 1.0, False
        for _ in range(4):
            tr = [Applied(x.effect, (float(np.clip(x.values[0] + step * d, x.effect.parameters[0].lower,
                                                      x.effect.parameters[0].upper)),)) for x, d in zip(cur, delta)]
            ct, rt = cost_of(tr)
            if ct < c:
                cur, c, r, moved = tr, ct, rt, True
                break
            step *= 0.5
        if not moved or all(abs(step * d) < 1e-3 * x.effect.parameters[0].typical for x, d in zip(cur, delta)):
            break
    return cur


def _jacobian(problem: Problem, frame: Frame, applied: list[Applied]) -> list[np.ndarray] | None:
    """Projected weighted output sensitivities to each accepted parameter (central differences), N x C each;
    None when a perturbed model cannot be simulated."""
    jac = []
    for i, a in enumerate(applied):
        p = a.effect.parameters[0]
        h = 0.05 * p.typical
        v = a.values[0]
        up, dn = min(v + h, p.upper), max(v - h, p.lower)
        preds = []
        for x in (up, dn):
            tr = list(applied)
            tr[i] = Applied(a.effect, (x,))
            preds.append(problem.prediction(tr))
        if preds[0] is None or preds[1] is None:
            return None
        jac.append(frame.project((preds[0] - preds[1]) / (up - dn) * np.sqrt(frame.w)))
    return jac


def _own_start_refits(problem: Problem, frame: Frame, fits: list[Fit], accepted: list[Applied],
                      settings: Settings, n_workers: int) -> list[Fit]:
    """A flight's best-ranked candidates (``fits`` sorted by AIC, the first ``flight_own_start_refits_count``
    that replayed) refitted from their own start: the start fitted for the step's model with the candidate in at its
    first fit's value, then the candidate's parameter refitted from there, tested against the step's frame (its
    null residual and weights) as every other candidate. The step's start is restored after."""
    rp = problem.replayer
    out = list(fits)
    done = 0
    for i, f in enumerate(fits):
        if done >= settings.flight_own_start_refits_count:
            break
        if f.reason:
            continue
        done += 1
        try:
            with rp.starts_kept():
                Frame(problem, list(accepted) + [Applied(f.effect, f.values)], n_workers)   # sets the starts
                g = fit_candidate(problem, frame, f.effect, accepted, None, settings)
        except RuntimeError:   # the candidate cannot replay from its own start: keep the first fit
            g = None
        if g is not None and not g.reason and g.aic < f.aic:
            out[i] = g
    return out


def _settle(problem: Problem, applied: list[Applied], n_workers: int,
            rounds: int = 3) -> tuple[list[Applied], Frame]:
    """The frame of the model ``applied`` makes, and the accepted parameters refitted in it.

    A candidate is fitted in the frame of the model before it (weights, start estimate and initial-state
    subspace of that model). Once accepted, the model's own frame is built and the parameters are refitted
    there: the previous model's start subspace does not remove the new model's start error, and a fit left in
    it keeps that error (unsteady yaw alone at 40 kt: gain 1.006-1.025 +- 0.002-0.013 over seeds 1-6, truth
    1, with the final residual up to 1.24 x the noise on r; refitted in its own frame the cost minimum is at
    1.00). The frame is rebuilt at the refitted values (its null residual is the next step's and the
    uncertainty's), and the refit repeated there until the values stay within the refit's tolerance (at most
    ``rounds``): the frame's start estimate depends on the model, and in the paper story the cost minimum of
    the frame rebuilt after one refit sat a sigma away from that refit's values. On a flight, whose frame
    build fits the start (several rounds of replays), a refit that moved no value by more than its 1-sigma
    keeps the frame, its null residual replayed at the refitted values (:meth:`Frame.moved_to`)."""
    frame = Frame(problem, applied, n_workers)
    for _ in range(rounds):
        refit = _refine(problem, frame, applied, max_evals=60 * len(applied))
        moved = any(abs(b.values[0] - a.values[0]) > 1e-3 * a.effect.parameters[0].typical
                    for a, b in zip(applied, refit))
        if [a.values for a in refit] != [a.values for a in applied]:
            if problem.replayer.flight is not None:
                near = frame.moved_to(problem, refit)
                sd = [u["std"] for u in uncertainty(problem, near, refit)]
                if all(abs(b.values[0] - a.values[0]) <= e for a, b, e in zip(applied, refit, sd)):
                    return refit, near
            frame = Frame(problem, refit, n_workers)
        applied = refit
        if not moved:
            break
    return applied, frame


def uncertainty(problem: Problem, frame: Frame, applied: list[Applied]) -> list[dict]:
    """1-sigma and 95 % intervals (intervals.sandwich: the wider of the HAC and the time-block sandwich), plus
    what the uncertain level of the measured airspeed (an input: errors in variables) moves the estimate by.
    ``hac_std`` is the colour-robust standard error the backward Wald check uses (the search's own statistic)."""
    if not applied:
        return []
    jac = _jacobian(problem, frame, applied)
    m = len(applied)
    ok = jac is not None and all(np.all(np.isfinite(j)) for j in jac)
    inf = np.full((m, m), np.inf)
    cov = hac = blk = white = inf
    if ok:
        extra = None
        if frame.sv is not None:
            b = np.array([float(np.sum(j * frame.sv)) for j in jac])
            extra = np.outer(b, b) * frame.var_v
        iv = sandwich(np.stack(jac, axis=-1), frame.r0, extra)
        cov, hac, blk, white = iv.cov, iv.hac, iv.block, iv.white

    def sd_of(c, i):
        return float(math.sqrt(c[i, i])) if np.isfinite(c[i, i]) and c[i, i] >= 0 else math.inf

    out = []
    for i, a in enumerate(applied):
        sd = sd_of(cov, i)
        sw = float(math.sqrt(white[i, i])) if np.isfinite(white[i, i]) and white[i, i] > 0 else math.nan
        v = a.values[0]
        corr = {applied[j].name: float(cov[i, j] / math.sqrt(cov[i, i] * cov[j, j]))
                for j in range(m) if j != i and np.isfinite(cov[i, j]) and cov[i, i] > 0 and cov[j, j] > 0}
        out.append({"parameter": a.effect.parameters[0].name, "value": v, "std": sd,
                    "ci95": [v - 1.96 * sd, v + 1.96 * sd], "correlation": corr,
                    "hac_std": sd_of(hac, i), "block_std": sd_of(blk, i),
                    "white_noise_std": sw, "colour_inflation": sd / sw if sw and math.isfinite(sw) else math.nan})
    return out


def _refined_replay(problem: Problem, frame: Frame) -> ReplayResult:
    """The frame's model replayed from its estimated start plus the output-error initial-state correction."""
    try:
        res = problem.predict(frame.applied, x0=frame.start_states(frame.dx0_windows))
    except Exception:   # noqa: BLE001 - keep the unrefined replay
        return frame.base
    if any(not np.all(np.isfinite(res.channels[q])) for q in problem.channels):
        return frame.base
    return res


def attribute(t_s, channels: Mapping[str, np.ndarray], cfg: Config, settings: Settings | None = None,
              effects: Sequence[Effect] | None = None, progress=None,
              instruments: Mapping[str, Sequence[str]] | None = None, hook_stations_b_ft=None) -> Attribution:
    """Stepwise attribution on one prepared run. ``effects`` restricts the library (default: all applicable);
    ``instruments``: the run's instrument groups (default by quantity, ``effects.instruments``);
    ``hook_stations_b_ft``: a flight's hook stations (the recorded aircraft motion drives the hooks)."""
    settings = settings or Settings.from_config(cfg)
    with single_blas_thread():
        return _attribute(t_s, channels, cfg, settings, effects, progress, instruments, hook_stations_b_ft)


def _attribute(t_s, channels, cfg: Config, settings: Settings, effects, progress, instruments=None,
               hook_stations_b_ft=None) -> Attribution:
    problem = Problem(t_s, channels, cfg, hook_stations_b_ft, settings)
    applied: list[Applied] = []
    steps: list[Step] = []
    n_workers = _worker_count(settings)
    band = float(cfg.value("validation.spectrum_band_max_rad_s"))
    stand_in = None
    frame = Frame(problem, applied, n_workers)
    baseline_frame = frame
    for _ in range(settings.max_effects_count):
        current = frame.base
        n_eff = dict(zip(problem.channels, frame.n_eff.tolist()))
        cfg_now = current.cfg
        done = {a.name for a in applied}
        lib = library(cfg_now, problem.measured, instruments)
        # a restricted list (``--effects``) gets the library's bounds for this configuration, by name
        pool_cands = lib if effects is None else [next((e for e in lib if e.name == x.name), x) for x in effects]
        cands = [e for e in pool_cands if e.name not in done and e.applicable(cfg_now, problem.measured)]
        sensor = [e for e in cands if e.place == "sensor"]
        heavy = [e for e in cands if e.place != "sensor"]
        only = screen_windows(len(problem.replayer.windows), settings)
        fits, heavy_fits = _fit_heavy(problem, frame, [(e, list(applied), settings, only, None) for e in heavy],
                                      n_workers, lambda: [fit_candidate(problem, frame, e, applied, current, settings)
                                                          for e in sensor])
        if only is not None:   # screened on a part of the record: the best fitted on all of it, the rest say so
            heavy_fits.sort(key=lambda f: f.aic)
            best = [f for f in heavy_fits if not f.reason][:settings.flight_screen_keep_count]
            kept = {id(f) for f in best}
            _, full = _fit_heavy(problem, frame, [(f.effect, list(applied), settings, None, f.values[0])
                                                  for f in best], n_workers)
            for f in heavy_fits:
                if id(f) not in kept and not f.reason:
                    f.reason = (f"screened on windows {', '.join(str(w + 1) for w in only)} of "
                                f"{len(problem.replayer.windows)} (AIC there {f.aic:.1f}): not among the "
                                f"{settings.flight_screen_keep_count} best, not fitted on the whole record")
            heavy_fits = [f for f in heavy_fits if id(f) not in kept] + full
        fits += heavy_fits
        fits.sort(key=lambda f: f.aic)
        if problem.replayer.flight is not None:
            fits = _own_start_refits(problem, frame, fits, applied, settings, n_workers)
        for f in fits:
            _decide(f, len(cands), settings)
        fits.sort(key=lambda f: f.aic)
        passing = [f for f in fits if f.reason == "passes"]
        chosen = passing[0] if passing else None   # the best-ranked of those that pass all three tests
        if chosen is not None:
            # a library effect must not stand in for a term outside it: a proposed term (same tests) that ranks
            # better (AIC) than the chosen effect stops the search here; the term is reported, not added
            prop = propose(problem, frame, settings, band, max_terms=1)
            if prop["terms"] and prop["aic"] < chosen.aic - STAND_IN_AIC_MARGIN:
                prop = propose(problem, frame, settings, band)   # the full proposal, in this (final) frame
                t0 = prop["terms"][0]
                chosen.reason = (f"passes, but a term outside the library ranks better (AIC {prop['aic']:.1f} < "
                                 f"{chosen.aic:.1f}): {t0.axis} = k {t0.regressor}; not added")
                chosen, stand_in = None, prop
        step = Step(fits, chosen, float(np.sum(frame.c0)), n_eff)
        steps.append(step)
        if progress:
            progress(step)
        if chosen is None:
            break
        chosen.accepted = True
        applied.append(Applied(chosen.effect, chosen.values))
        applied, frame = _settle(problem, applied, n_workers)
    final_frame = frame
    unc = uncertainty(problem, final_frame, applied)
    # backward check (bidirectional stepwise): after the joint refits an accepted effect may no longer be
    # needed, its value back at "absent" within its uncertainty (a sensor scale that only compensated a not yet
    # converged dynamic parameter). Wald test at the same Bonferroni level as the step that added it; switch
    # effects are exempt (their "absent" value describes the switched-on effect, not its absence).
    removed: list[dict] = []
    while applied:
        worst = None
        for i, (a, u) in enumerate(zip(applied, unc)):
            if a.effect.switch or not math.isfinite(u["hac_std"]) or u["hac_std"] <= 0:
                continue
            st = next(st for st in steps if st.accepted is not None and st.accepted.name == a.name)
            alpha = settings.false_alarm_probability / max(len(st.candidates), 1)
            z = abs(a.values[0] - a.effect.parameters[0].absent) / u["hac_std"]
            if z < stats.norm.isf(alpha / 2) and (worst is None or z < worst[1]):
                worst = (i, z, alpha)
        if worst is None:
            break
        i, z, alpha = worst
        a = applied.pop(i)
        removed.append({"name": a.name, "value": float(a.values[0]), "std": float(unc[i]["hac_std"]), "z": float(z),
                        "reason": f"after the joint refit {a.effect.parameters[0].name} = {a.values[0]:.4g} is "
                                  f"{z:.2f} sigma from absent (Wald p >= {alpha:.3g}): removed"})
        applied, frame = _settle(problem, applied, n_workers)
        final_frame = frame
        unc = uncertainty(problem, final_frame, applied)
    baseline = _refined_replay(problem, baseline_frame)
    final = _refined_replay(problem, final_frame) if applied else baseline
    n_eff_final = {q: effective_samples(final_frame.r0[:, j] / math.sqrt(final_frame.w[j]))
                   for j, q in enumerate(problem.channels)}
    # the stand-in's proposal was made in this frame unless the backward check changed the model
    prop = stand_in if stand_in is not None and not removed else propose(problem, final_frame, settings, band)
    t = problem.replayer.t_rel
    windows_s = [(float(t[i0]), float(t[i1 - 1])) for i0, i1 in problem.replayer.windows]
    return Attribution(steps, applied, unc, baseline, final, n_eff_final, removed=removed,
                       proposed=[t.as_dict() for t in prop["terms"]], proposal_ranking=prop["ranking"],
                       windows_s=windows_s)
