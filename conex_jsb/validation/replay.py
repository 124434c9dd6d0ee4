"""Replay: simulate the declared (or augmented) configuration with the run's own inputs.

The forward hook is driven by the recorded command through the model's own actuator when the run has one
(``y_cmd``: a command is exact, the measured hook position is not, and its noise inside the sweep band would
drive the replay, errors in variables); a hook-actuator lag then is the library effect ``actuator_lag``.
Without a command, the measured hook position drives (the command fed to the actuator is ``y + tau dy/dt``,
the inverse of its lag). The airspeed is the measured one.
The initial state is estimated from the first samples: the rigid-body states that best explain the measured
outputs and their slopes at the first instant, pulled toward the model's own static equilibrium where the
channels say nothing. Pure computation; no I/O.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from numba import njit
from scipy.linalg import solve_banded
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from ..config import Config
from ..frames import air_velocity_ned, dcm_l_to_e
from ..kernel_cache import ensure_fresh
from ..effects.base import Applied, apply_inputs, apply_model_effects, apply_sensors
from ..effects.hook_station import STATIONS
from ..load.equilibrium import EquilibriumError, equilibrium_under_hooks, static_equilibrium
from ..load.model import (N_OUTPUTS, N_RIGID, N_STATES, OUTPUT_NAMES, STATE_TABLE, LoadForces, LoadInputs, LoadModel,
                          system_derivs, system_outputs)
from ..runfile import AIRCRAFT_QUANTITIES, QUANTITIES
from ..sim.inputs import HookInput
from ..sim.integrate import OK
from ..units import deg_to_rad, kt_to_fps
from ..sim.run import SimulationDiverged, simulate_tunnel
from .residuals import dominant_line, effective_samples, periodogram

# quantity -> index into the model's outputs
OUTPUT_OF = {n.rpartition("_")[0] if n.rpartition("_")[0] in QUANTITIES else n: i for i, n in enumerate(OUTPUT_NAMES)}
OUTPUT_OF = {q: i for q, i in OUTPUT_OF.items() if q in QUANTITIES}
INPUTS = ("airspeed", "y_cmd", "y_hook_fwd") + AIRCRAFT_QUANTITIES
INIT_WINDOW_S = 0.5
PRIOR_WEIGHT = 3.0   # prior on each rigid state: its STATE_TABLE scale about the model's equilibrium
_STATE_SCALE = np.array([s.scale for s in STATE_TABLE[:N_RIGID]])


class Tabulated:
    """A time-tabulated signal usable as simulate_tunnel's airspeed schedule (called with step times)."""

    def __init__(self, t_s: np.ndarray, values: np.ndarray):
        self.t_s, self.values = np.asarray(t_s, float), np.asarray(values, float)

    def __call__(self, t):
        return np.interp(np.asarray(t, float), self.t_s, self.values)


@dataclass
class ReplayResult:
    t_s: np.ndarray                   # the run's time grid
    channels: dict[str, np.ndarray]   # predicted measured channels (after sensor effects), internal units
    x0: np.ndarray
    cfg: Config
    diverged_at_s: float | None = None
    raw: dict[str, np.ndarray] | None = None   # predicted channels before sensor effects
    states: np.ndarray | None = None           # N x N_STATES on the run's grid (the model's trajectory)
    drive: dict[str, np.ndarray] | None = None  # the inputs that drove it on the run's grid: y_cmd, airspeed
    # a flight replayed in windows (multiple shooting, Replayer(window_s=...)): every window's start (K, N_STATES),
    # the first being ``x0``; and the model's rest state under the first sample's hooks, which the later
    # windows' carried starts follow from one model to the next (Replayer.window_starts)
    window_x0: np.ndarray | None = None
    x_eq: np.ndarray | None = None

    @property
    def starts(self) -> np.ndarray:
        """(K, N_STATES): every window's start (one row when the replay is not windowed)."""
        return np.atleast_2d(self.x0) if self.window_x0 is None else self.window_x0


def output_channels(channels: Mapping[str, np.ndarray], hook_driven: bool) -> list[str]:
    """The measured channels the model predicts (inputs excluded)."""
    skip = set(INPUTS)
    return [q for q in channels if q in OUTPUT_OF and q not in skip]


def noise_scale(y: np.ndarray, dt_s: float, window_s: float = 1.0) -> float:
    """Rough per-channel noise level, coloured noise included: the rms of what a ``window_s`` quadratic
    smoother leaves, floored."""
    w = max(5, int(round(window_s / dt_s)) | 1)
    if y.size <= w:
        return float(np.std(y) + 1e-9)
    r = y - savgol_filter(y, w, 2)
    return float(max(np.std(r), 1e-6 * (np.ptp(y) + 1e-9), 1e-9))


def _local_fit(t: np.ndarray, y: np.ndarray, window_s: float) -> tuple[float, float]:
    m = t - t[0] <= window_s
    tt, yy = t[m] - t[0], y[m]
    if tt.size < 4:
        return float(y[0]), 0.0
    c = np.polyfit(tt, yy, 2)
    return float(c[2]), float(c[1])


def _rk4_lag_factor(dt_s: float, tau_s: float) -> float:
    """One RK4 step of y' = (u - y)/tau with u held: y_next = a y + (1 - a) u."""
    h = dt_s / tau_s
    return 1.0 - h + h * h / 2.0 - h ** 3 / 6.0 + h ** 4 / 24.0


def hook_driver(channels: Mapping[str, object]) -> str:
    """Which recorded signal drives the forward hook: ``y_cmd`` when recorded, else ``y_hook_fwd``, else none."""
    for q in ("y_cmd", "y_hook_fwd"):
        if q in channels:
            return q
    return "none"


def hook_command(t_rel: np.ndarray, channels: Mapping[str, np.ndarray], cfg: Config) -> tuple[np.ndarray, np.ndarray, str]:
    """The command on the simulation's step times; (step times, values, which).

    The recorded command when there is one (the model's actuator, lag included, turns it into the hook
    position). Else the command that makes the model's hook actuator reproduce the measured hook position:
    the inverse is exact for the integrator, the measured position (lightly smoothed) is interpolated onto
    the step times and ``u_k = (y_{k+1} - a y_k) / (1 - a)`` inverts one RK4 step of the first-order lag.
    """
    dt = cfg.sim.dt_s
    t_steps = np.arange(int(round(t_rel[-1] / dt)) + 2) * dt
    driver = hook_driver(channels)
    if driver == "y_cmd":
        return t_steps, np.interp(t_steps, t_rel, np.asarray(channels["y_cmd"], float)), "y_cmd"
    if driver == "y_hook_fwd":
        y = np.asarray(channels["y_hook_fwd"], float)
        h = float(t_rel[1] - t_rel[0])
        w = max(5, int(round(0.04 / h)) | 1)
        if y.size > w:
            y = savgol_filter(y, w, 2)
        ys = np.interp(t_steps, t_rel, y)
        a = _rk4_lag_factor(dt, cfg.fwd_hook_actuator.time_constant_s)
        u = np.empty_like(ys)
        u[:-1] = (ys[1:] - a * ys[:-1]) / (1.0 - a)
        u[-1] = u[-2]
        return t_steps, u, "y_hook_fwd"
    return t_steps, np.zeros_like(t_steps), "none"


def _hat_fit(t: np.ndarray, v: np.ndarray, k: int) -> np.ndarray:
    """Least-squares continuous piecewise-linear fit with ``k`` equal intervals over ``t`` (hat functions):
    each sample touches two neighbouring knots, so the normal equations are tridiagonal (banded solve)."""
    h = (t[-1] - t[0]) / k
    i = np.clip(((t - t[0]) / h).astype(int), 0, k - 1)
    f = (t - t[0]) / h - i
    g = 1.0 - f
    m = k + 1
    diag = np.bincount(i, g * g, m) + np.bincount(i + 1, f * f, m)
    off = np.bincount(i, g * f, m)[:k]
    rhs = np.bincount(i, g * v, m) + np.bincount(i + 1, f * v, m)
    ab = np.zeros((3, m))
    ab[0, 1:], ab[1], ab[2, :-1] = off, diag, off
    coef = solve_banded((1, 1), ab, rhs)
    return coef[i] * g + coef[i + 1] * f


def smooth_airspeed(t_rel: np.ndarray, v: np.ndarray, min_knot_spacing_s: float = 0.5) -> np.ndarray:
    """The airspeed that drives the replay: a continuous piecewise-linear fit to the measured one.

    Its sensor noise would otherwise drive the replay (drag noise shows in theta and the tensions). The knot
    spacing is chosen by BIC over T, T/2, T/4, ... down to ``min_knot_spacing_s``, every model's residual
    counted with the effective sample count of the finest fit's residual (the noise is coloured): a constant tunnel speed gets a straight line, ramps and
    set-point changes get knots where the data need them."""
    v = np.asarray(v, float)
    t = np.asarray(t_rel, float)
    span = float(t[-1] - t[0])
    if v.size < 8 or span <= 0:
        return np.full_like(v, np.mean(v))
    fits = []
    k = 1
    while True:
        fits.append((k + 1, _hat_fit(t, v, k)))
        k *= 2
        if span / k < min_knot_spacing_s or k + 1 > v.size // 4:
            break
    # one sample count for every model: the colour of the finest fit's residual (mostly sensor noise)
    n_eff = effective_samples(v - fits[-1][1])
    best, best_bic = None, math.inf
    for m, fit in fits:
        rss = float(np.sum((v - fit) ** 2))
        bic = n_eff * math.log(max(rss, 1e-300) / v.size) + m * math.log(n_eff)
        if bic < best_bic:
            best, best_bic = fit, bic
    return best


def _undo_sensors(qs, y0, s0, sensors):
    """Invert bias and scale-factor effects on the first-sample values (delays do not move a value)."""
    y0, s0 = y0.copy(), s0.copy()
    for a in reversed(sensors):
        for j, q in enumerate(qs):
            probe = a.effect.transform_outputs(np.zeros(1), {q: np.array([0.0, 1.0])[:1]}, np.asarray(a.values))
            off = float(probe[q][0])
            one = float(a.effect.transform_outputs(np.zeros(1), {q: np.array([1.0])}, np.asarray(a.values))[q][0])
            gain = one - off
            if gain != 0:
                y0[j] = (y0[j] - off) / gain
                s0[j] = s0[j] / gain
    return y0, s0


@dataclass(frozen=True)
class FlightHooks:
    """A flight's measured hook motion on the replay's step times (E): positions at each step's start
    ``r_e_ft`` (K, 2, 3), their velocity over the step ``v_e_fps`` (K, 2, 3), the forward hook's lateral axis
    (aircraft body y) ``lat_axis_e`` (K, 3), and the hooks' free-stream airspeed ``airspeed_fps`` (K,)."""

    r_e_ft: np.ndarray
    v_e_fps: np.ndarray
    lat_axis_e: np.ndarray
    airspeed_fps: np.ndarray
    wind_e_fps: np.ndarray


@njit(cache=True)
def _hooks_on_steps(r_e_ft, v_e_fps, psi_rad, theta_rad, phi_rad, w_b_rps, stations_b_ft):
    """Hooks' positions r + R s_h and velocities v + R (omega x s_h) in E, and the body y axis in E, per step
    (R from :func:`frames.dcm_l_to_e`); compiled: a new station is rebuilt for every candidate that moves one."""
    k, n_hooks = r_e_ft.shape[0], stations_b_ft.shape[0]
    r_h, v_h, lat = np.empty((k, n_hooks, 3)), np.empty((k, n_hooks, 3)), np.empty((k, 3))
    for i in range(k):
        R = dcm_l_to_e(psi_rad[i], theta_rad[i], phi_rad[i])
        p, q, rr = w_b_rps[i, 0], w_b_rps[i, 1], w_b_rps[i, 2]
        for h in range(n_hooks):
            sx, sy, sz = stations_b_ft[h, 0], stations_b_ft[h, 1], stations_b_ft[h, 2]
            cx, cy, cz = q * sz - rr * sy, rr * sx - p * sz, p * sy - q * sx
            for j in range(3):
                r_h[i, h, j] = r_e_ft[i, j] + (R[j, 0] * sx + R[j, 1] * sy + R[j, 2] * sz)
                v_h[i, h, j] = v_e_fps[i, j] + (R[j, 0] * cx + R[j, 1] * cy + R[j, 2] * cz)
        for j in range(3):
            lat[i, j] = R[j, 1]
    return r_h, v_h, lat


def flight_hooks(t_rel: np.ndarray, channels: Mapping[str, np.ndarray], stations_b_ft: np.ndarray,
                 t_steps: np.ndarray, wind_e_fps: np.ndarray | None = None) -> FlightHooks:
    """Each hook's position and velocity in E on ``t_steps`` from the recorded aircraft motion: the c.g.
    position as a cubic Hermite spline through the recorded positions and velocities, the attitude (3-2-1,
    yaw unwrapped) and body rates as cubic splines; hook h at ``r + R_eb s_h``, moving at
    ``v + R_eb (omega x s_h)`` with ``s_h`` its station (``stations_b_ft`` (2, 3), body axes from the c.g.)."""
    from scipy.interpolate import CubicHermiteSpline, CubicSpline
    t = np.asarray(t_rel, float)
    tt = np.clip(t_steps, t[0], t[-1])
    col = lambda q: np.asarray(channels[q], float)
    r = np.column_stack([CubicHermiteSpline(t, col(f"ac_{a}"), col(f"ac_v{a}"))(tt) for a in "xyz"])
    v = np.column_stack([CubicHermiteSpline(t, col(f"ac_{a}"), col(f"ac_v{a}")).derivative()(tt) for a in "xyz"])
    att = [CubicSpline(t, np.unwrap(col(f"ac_{a}")) if a == "psi" else col(f"ac_{a}"))(tt)
           for a in ("psi", "theta", "phi")]
    w = np.column_stack([CubicSpline(t, col(f"ac_{a}"))(tt) for a in "pqr"])
    ensure_fresh()
    r_h, v_h, lat = _hooks_on_steps(r, v, att[0], att[1], att[2], w, np.asarray(stations_b_ft, float))
    wind = np.zeros(3) if wind_e_fps is None else np.asarray(wind_e_fps, float)
    airspeed = np.linalg.norm(v_h.mean(axis=1) - wind, axis=1)
    return FlightHooks(r_h, v_h, lat, airspeed, wind)


_SWING_BAND_RAD_S = (1.0, 12.0)   # where the roll-yaw swing's spectral peak is looked for (choice)


def swing_period_s(t_rel: np.ndarray, channels: Mapping[str, np.ndarray]) -> float | None:
    """The period of the load's roll-yaw swing: the dominant line (:func:`residuals.dominant_line`, the most
    line-like bin of the whole record's Hann periodogram) of the measured yaw rate ``r`` (else roll rate ``p``)
    within :data:`_SWING_BAND_RAD_S`; None without either channel or a line there."""
    q = next((c for c in ("r", "p") if c in channels), None)
    if q is None or len(t_rel) < 16:
        return None
    om, psd, lobe = periodogram(np.asarray(t_rel, float), np.asarray(channels[q], float), _SWING_BAND_RAD_S[1])
    sel = om >= _SWING_BAND_RAD_S[0]
    omega = dominant_line(om[sel], psd[sel], lobe)["omega_rad_s"]
    return float(2 * np.pi / omega) if math.isfinite(omega) and omega > 0 else None


def flight_window_s(t_rel: np.ndarray, channels: Mapping[str, np.ndarray], periods: float) -> float | None:
    """The window length of a flight's multiple-shooting replay: ``periods`` swing periods
    (:func:`swing_period_s`; the attribution's ``flight_window_swing_periods``); None (one window) when no
    swing is found."""
    period = swing_period_s(t_rel, channels)
    return None if period is None else periods * period


def window_bounds(n: int, t_rel: np.ndarray, window_s: float | None) -> list[tuple[int, int]]:
    """Sample ranges [i0, i1) of ``floor(T / window_s)`` equal windows (at least one), so each is at least
    ``window_s`` long."""
    span = float(t_rel[-1] - t_rel[0])
    k = 1 if not window_s or window_s <= 0 else max(1, int(span // window_s))
    edges = np.round(np.linspace(0, n, k + 1)).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class Replayer:
    """Replays one prepared run for any list of applied effects. Pure; caches the declared equilibrium.
    ``hook_stations_b_ft`` (2, 3): a flight, whose recorded aircraft motion (docs/model.md's aircraft columns)
    drives the hooks through :func:`flight_hooks`; None: the tunnel's fixed hooks. ``window_s`` (a flight only):
    replay in windows at least this long (:func:`window_bounds`), each from its own start (multiple shooting):
    the first from the estimated start plus :attr:`start_correction`, every later one from
    :attr:`window_starts` (absolute, fitted by the attribution's frame) moved by how far the replayed model's
    rest state under the first sample's hooks lies from the model they were fitted for (a hook station or a
    cable length moves the load's place under the hooks); before any is fitted, from the first-instant
    estimate at the window's own start."""

    def __init__(self, t_s: np.ndarray, channels: Mapping[str, np.ndarray], cfg: Config,
                 hook_stations_b_ft: np.ndarray | None = None, window_s: float | None = None):
        self.t_s = np.asarray(t_s, float)
        self.t_rel = self.t_s - self.t_s[0]
        self.measured = {k: np.asarray(v, float) for k, v in channels.items()}
        self.cfg = cfg
        self.outputs = output_channels(self.measured, "y_hook_fwd" in self.measured)
        self.airspeed_knot_s = float(cfg.value("validation.airspeed_min_knot_spacing_s"))
        self.start_horizon_s = float(cfg.value("validation.flight_start_horizon_s"))
        self._refined: dict[int, np.ndarray] = {}   # the last start refinement at each sample (_refine_start)
        # the attribution's candidates start from the refinement of the model they are fitted against (the
        # frame's, held per sample in _held) instead of refining their own: see _refine_start
        self.hold_refinement = False
        self._held: dict[int, np.ndarray] = {}
        dt = float(self.t_rel[1] - self.t_rel[0])
        # noise of the first-instant values: the white part a 0.25 s smoother leaves, widened 3x for colour
        self.sigma = {q: 3.0 * noise_scale(self.measured[q], dt, 0.25) for q in self.outputs}
        # each channel's spread over the record: the weights of a flight's output-error start refinement (NRMS)
        self.spread = {q: float(max(np.std(self.measured[q]), self.sigma[q], 1e-12)) for q in self.outputs}
        self.init_value = {}
        self.init_slope = {}
        for q in self.outputs:
            v, s = _local_fit(self.t_rel, self.measured[q], INIT_WINDOW_S)
            self.init_value[q], self.init_slope[q] = v, s
        self._eq_guess: np.ndarray | None = None
        self._dz_guess: np.ndarray | None = None
        self._airspeed_fits: dict[bytes, np.ndarray] = {}
        self.flight: FlightHooks | None = None
        # added to every estimated start: the output-error start correction of the attribution's current model
        # (attribution.Frame; a flight starts mid-motion, its aerodynamic filter states not at rest)
        self.start_correction = np.zeros(N_STATES)
        self.stations_b_ft = None if hook_stations_b_ft is None else np.array(hook_stations_b_ft, dtype=float)
        self._flights: dict[bytes, FlightHooks] = {}
        # a flight's steady wind (its configuration's [air], E = the local NED frame where the record starts; the
        # flight moves a few nautical miles at most): the load's aerodynamics see the air moving
        self.wind_e_fps = air_velocity_ned(kt_to_fps(float(cfg.value("air.wind_speed_kt"))),
                                           deg_to_rad(float(cfg.value("air.wind_from_deg"))))
        if self.stations_b_ft is not None:
            self.flight = self.flight_for(self.stations_b_ft)
        self.windows = window_bounds(self.t_rel.size, self.t_rel, window_s if self.flight is not None else None)
        # the later windows' fitted starts (K - 1, N_STATES) and the rest state of the model they were fitted for
        self.window_starts: np.ndarray | None = None
        self.window_ref_eq: np.ndarray | None = None
        self._raw_replays: dict[bytes, ReplayResult] = {}

    def flight_for(self, stations_b_ft: np.ndarray, aircraft: Mapping[str, np.ndarray] | None = None) -> FlightHooks:
        """The flight's hook motion for these hook stations (the declared ones, or a station effect's) and the
        aircraft's motion ``aircraft`` (the inputs: the recorded one, or as an aircraft-INS effect corrects it;
        default the recorded), cached per stations and corrected motion."""
        ac = {q: self.measured[q] if aircraft is None or q not in aircraft else np.asarray(aircraft[q], float)
              for q in AIRCRAFT_QUANTITIES}
        key = b"|".join([np.ascontiguousarray(stations_b_ft, float).tobytes()] +
                        [b"" if ac[q] is self.measured[q] else ac[q].tobytes() for q in AIRCRAFT_QUANTITIES])
        f = self._flights.get(key)
        if f is None:
            if len(self._flights) > 64:
                self._flights.clear()
            dt_sim = self.cfg.sim.dt_s
            t_steps = np.arange(int(round(self.t_rel[-1] / dt_sim)) + 2) * dt_sim
            f = self._flights[key] = flight_hooks(self.t_rel, ac, stations_b_ft, t_steps, self.wind_e_fps)
        return f

    def driving_airspeed(self, v: np.ndarray) -> np.ndarray:
        """The piecewise-linear airspeed fit that drives the replay, cached per input series (the fit is the
        same for every candidate that leaves the airspeed alone; it was half of a 120 s replay's cost)."""
        key = np.ascontiguousarray(v, float).tobytes()
        fit = self._airspeed_fits.get(key)
        if fit is None:
            if len(self._airspeed_fits) > 64:
                self._airspeed_fits.clear()
            fit = self._airspeed_fits[key] = smooth_airspeed(self.t_rel, v, self.airspeed_knot_s)
        return fit

    @contextmanager
    def starts_kept(self, on_error_only: bool = False):
        """Context: the fitted starts (:attr:`start_correction`, :attr:`window_starts`, :attr:`window_ref_eq`) as
        on entry restored on exit; ``on_error_only``: only when the block raises (a trial start that failed)."""
        saved = (self.start_correction.copy(), self.window_starts, self.window_ref_eq, dict(self._held))
        try:
            yield
        except BaseException:
            self.start_correction, self.window_starts, self.window_ref_eq, self._held = saved
            raise
        if not on_error_only:
            self.start_correction, self.window_starts, self.window_ref_eq, self._held = saved

    @contextmanager
    def refining(self):
        """Context: a flight's starts refined by output error for the model replayed (:meth:`_refine_start`)
        even while :attr:`hold_refinement` holds them (the attribution's frame build: the model a step's
        candidates are fitted against); the refinement is then the one held."""
        held, self.hold_refinement = self.hold_refinement, False
        try:
            yield
        finally:
            self.hold_refinement = held

    # -- inputs --------------------------------------------------------------------------------------------
    def inputs(self, applied: Sequence[Applied]) -> dict[str, np.ndarray]:
        raw = {q: self.measured[q] for q in INPUTS if q in self.measured}
        if self.stations_b_ft is not None:   # a flight's declared hook stations drive it too
            raw[STATIONS] = self.stations_b_ft
        return apply_inputs(self.t_rel, raw, applied)

    # -- initial state -------------------------------------------------------------------------------------
    def initial_state(self, cfg: Config, applied: Sequence[Applied], y_cmd0: float, v0: float,
                      flight: FlightHooks | None = None) -> np.ndarray:
        """``flight``: the hook motion of a flight (default: its declared stations')."""
        return self._start(cfg, applied, y_cmd0, v0, flight)[0]

    def rest_state(self, cfg: Config, y_cmd0: float, v0: float, flight: FlightHooks | None = None,
                   i0: int = 0) -> np.ndarray:
        """The model's rest state under the hooks at sample ``i0`` (a flight's: ``flight``, default its declared
        stations'; a tunnel's at airspeed ``v0``)."""
        return self._rest(cfg, y_cmd0, v0, flight, i0)[0]

    def _start(self, cfg: Config, applied: Sequence[Applied], y_cmd0: float, v0: float,
               flight: FlightHooks | None = None, i0: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(estimated start at sample ``i0`` (plus the start correction at 0), the rest state there)."""
        x_eq, model, (r0, hv, lat, wind, v0) = self._rest(cfg, y_cmd0, v0, flight, i0)
        x0 = self._fit_start(x_eq, applied, y_cmd0, v0, wind, r0, hv, lat, model, i0)
        if self.flight is not None:
            x0 = self._refine_start(x0, cfg, applied, self.flight if flight is None else flight, i0)
        return (x0 if i0 else x0 + self.start_correction), x_eq

    def _rest(self, cfg: Config, y_cmd0: float, v0: float, flight: FlightHooks | None, i0: int):
        """(rest state, the model, the hooks at sample ``i0``: (r0, hv, lat, wind, v0))."""
        model = LoadModel(cfg)
        # the hook at rest at its first position: the command's when the command drives (exact), else measured
        y_hook0 = y_cmd0 if hook_driver(self.measured) != "y_hook_fwd" else float(self.measured["y_hook_fwd"][0])
        if self.flight is not None:
            f = self.flight if flight is None else flight
            k = int(round(self.t_rel[i0] / cfg.sim.dt_s))
            r0, hv, lat, wind, v0 = f.r_e_ft[k], f.v_e_fps[k], f.lat_axis_e[k], f.wind_e_fps, float(f.airspeed_fps[k])
            x_eq = equilibrium_under_hooks(cfg, r0, hv, wind, y_hook0)
        else:
            r0, hv, lat, wind = model.hooks.r0_e_ft, model.hooks.v_e_fps, model.hooks.lat_axis_e, \
                model.tunnel_wind_e_fps(v0)
            x_eq = self._tunnel_equilibrium(model, v0, y_hook0)
        return x_eq, model, (r0, hv, lat, wind, v0)

    def _tunnel_equilibrium(self, model: LoadModel, v0: float, y_hook0: float) -> np.ndarray:
        try:
            x_eq = static_equilibrium(model, v0, y_hook0, guess=self._eq_guess) if self._eq_guess is not None \
                else static_equilibrium(model, v0, y_hook0)
        except (EquilibriumError, np.linalg.LinAlgError):
            # the declared model's rest state is too far from this candidate's for Newton (a singular step
            # from it stopped the c.g. fits at 0.48 ft: every candidate beyond failed): continuation in airspeed
            x_eq = static_equilibrium(model, v0, y_hook0)
        if self._eq_guess is None:
            self._eq_guess = x_eq.copy()
        return x_eq

    def _fit_start(self, x_eq, applied, y_cmd0, v0, wind, r0, hv, lat, model, i0: int = 0) -> np.ndarray:
        """The rigid states that best explain the measured values and slopes at sample ``i0`` (the first
        instant of the record, or of a window), pulled toward ``x_eq``."""
        qs = self.outputs
        idx = np.array([OUTPUT_OF[q] for q in qs], dtype=int)
        sig = np.array([self.sigma[q] for q in qs])
        # slope noise: coloured noise moves a slope fitted over the window by about 2 sigma / window
        sig_slope = 4.0 * sig / INIT_WINDOW_S
        if i0:
            fits = [_local_fit(self.t_rel[i0:], self.measured[q][i0:], INIT_WINDOW_S) for q in qs]
            y0, s0 = np.array([v for v, _ in fits]), np.array([d for _, d in fits])
        else:
            y0 = np.array([self.init_value[q] for q in qs])
            s0 = np.array([self.init_slope[q] for q in qs])
        sensors = [a for a in applied if a.effect.place == "sensor"]
        if sensors:   # compare like with like: the measured start seen through the fitted sensor effects, undone
            y0, s0 = _undo_sensors(qs, y0, s0, sensors)
        kp, lengths = model.params, model.length_ft
        out = np.zeros(N_OUTPUTS)
        out2 = np.zeros(N_OUTPUTS)
        xdot = np.zeros(N_STATES)
        tension, fh = np.zeros(4), np.zeros((2, 3))
        eps = 1e-4
        u = LoadInputs(y_cmd0, v0, wind, r0, hv, lat, lengths)
        u_ahead, forces = u._replace(hook_r0_e_ft=r0 + eps * hv), LoadForces(tension, fh)

        def resid(dz):
            x = x_eq.copy()
            x[:N_RIGID] += dz * _STATE_SCALE
            system_outputs(x, u, kp, out)
            system_derivs(x, 0.0, u, kp, xdot, forces)
            system_outputs(x + eps * xdot, u_ahead, kp, out2)
            v = out[idx]
            s = (out2[idx] - v) / eps
            return np.concatenate([(v - y0) / sig, (s - s0) / sig_slope, PRIOR_WEIGHT * dz])

        sol = least_squares(resid, np.zeros(N_RIGID), method="lm", xtol=1e-10, ftol=1e-10, max_nfev=400)
        x0 = x_eq.copy()
        x0[:N_RIGID] += sol.x * _STATE_SCALE
        return x0

    def _refine_start(self, x0: np.ndarray, cfg: Config, applied: Sequence[Applied], f: FlightHooks,
                      i0: int = 0) -> np.ndarray:
        """A flight's start at sample ``i0`` refined by output error over the next ``flight_start_horizon_s``
        (presets/validation.toml): the rigid states (from ``x0``, the first-instant estimate; the other states
        kept) whose replay under the recorded hooks, seen through the sensor effects of ``applied``, best
        matches every measured channel there, each weighted by its spread over the record (trust-region least
        squares).
        A release from an attitude perturbation snaps the cables faster than the first-instant value-and-slope
        fit resolves at the rate a flight is recorded; the replay over the horizon resolves it.
        With :attr:`hold_refinement` (an attribution's candidates) the start is ``x0`` moved by the last
        refinement at ``i0`` (the frame model's) instead: a candidate's own start differs from it by what the
        frame's initial-state subspace projects out, and refining every candidate's start cost ~225 replays of
        the horizon each (434 refinements, ~98,000 one-second replays in a 10 s flight's attribution)."""
        held = self._held.get(i0) if self.hold_refinement else None
        if held is not None:
            return self._moved(x0, held)
        t = self.t_rel
        i1 = max(int(np.searchsorted(t, t[i0] + self.start_horizon_s + 1e-9)), i0 + 2)
        if i1 > t.size or self.start_horizon_s <= 0:
            return x0
        qs = self.outputs
        weight = 1.0 / np.array([self.spread[q] for q in qs])
        t_steps, y_cmd, _ = hook_command(t, self.inputs(applied), cfg)
        dt = cfg.sim.dt_s
        k0 = int(round(t[i0] / dt))
        model = LoadModel(cfg)
        cols = np.array([OUTPUT_OF[q] for q in qs])
        sensors = [a for a in applied if a.effect.place == "sensor"]

        def residual(dz, i_end):
            """Measured minus replayed from the start moved by ``dz`` over the samples ``i0 .. i_end - 1``."""
            measured = np.column_stack([self.measured[q][i0:i_end] for q in qs])
            failed = np.full(measured.size, 1e6 / math.sqrt(measured.size))   # a replay that fails: far off
            k1 = int(round(t[i_end - 1] / dt))
            _, outputs, _, status, _ = self._fly_steps(model, cfg, y_cmd, self._moved(x0, dz), f, k0, k1 + 1 - k0)
            if status != OK:
                return failed
            t_win = t[i0:i_end]
            pred = {q: np.interp(t_win, t_steps[k0:k1 + 1], outputs[:, c]) for q, c in zip(qs, cols)}
            if sensors:
                pred = apply_sensors(t_win, pred, sensors)
            r = ((np.column_stack([pred[q] for q in qs]) - measured) * weight).ravel()
            return r if np.all(np.isfinite(r)) else failed

        resid = lambda dz: residual(dz, i1)
        # from the last refinement at this sample (the candidates of an attribution differ little: one or two
        # Jacobians instead of ten), unless the first-instant estimate itself fits better
        guess = self._refined.get(i0)
        zero = resid(np.zeros(N_RIGID))
        if guess is None or not np.sum(resid(guess) ** 2) < np.sum(zero ** 2):
            guess = np.zeros(N_RIGID)
        # central differences and tight tolerances: two records that differ by round-off (a bias undone) start
        # within 1e-8 of each other (forward differences left 6e-7 rad/s, more than an instrument's thousandth)
        sol = least_squares(resid, guess, jac="3-point", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=60)
        self._held[i0] = np.zeros(N_RIGID)
        if not np.sum(sol.fun ** 2) < np.sum(zero ** 2):
            return x0
        # kept only when it replays the whole window better than the estimate it refines: a model the record
        # does not fit (a hook station declared 0.5 ft off) can match one second from a start that then swings
        # away (the baseline's theta at 605 % NRMS against the first-instant start's replay)
        i_end = next((b for a, b in self.windows if a == i0), t.size)
        if not np.sum(residual(sol.x, i_end) ** 2) < np.sum(residual(np.zeros(N_RIGID), i_end) ** 2):
            return x0
        self._refined[i0] = sol.x.copy()
        self._held[i0] = sol.x.copy()
        return self._moved(x0, sol.x)

    @staticmethod
    def _moved(x0: np.ndarray, dz: np.ndarray) -> np.ndarray:
        """``x0`` with its rigid states moved by ``dz`` (in units of each state's STATE_TABLE scale)."""
        out = np.array(x0, dtype=float)
        out[:N_RIGID] += dz * _STATE_SCALE
        return out

    def _fly_steps(self, model: LoadModel, cfg: Config, y_cmd: np.ndarray, x0: np.ndarray, f: FlightHooks,
                   k0: int, n_rows: int):
        """The load under the flight's measured hooks from state ``x0`` at step ``k0``: the core's fixed-step
        loop (sim.integrate.advance) with per-step hook positions, velocities and lateral axes, the steps
        ``k0 .. k0 + n_rows - 1`` recorded. Returns (states, outputs) (``n_rows`` rows, NaN past a failure),
        the rows recorded, the status (sim.integrate.OK: every step flown) and the step it failed at."""
        from ..sim.integrate import ALL_OUTPUTS, advance
        # the guard: rates and speeds relative to the aircraft; positions are unbounded in E (the flight moves)
        guard = np.array([math.inf, cfg.sim.max_rate_radps, cfg.sim.max_speed_fps + float(np.max(f.airspeed_fps))])
        states, outputs = np.full((n_rows, N_STATES), np.nan), np.full((n_rows, N_OUTPUTS), np.nan)
        x = np.array(x0, dtype=float)
        y = np.ascontiguousarray(y_cmd, float)
        # advance records the record's last step when it reaches it, any other by running one step past it
        n_steps = n_rows - 1 if k0 + n_rows >= y.size else n_rows
        n_rec, status, failed = advance(x, k0, n_steps, cfg.sim.dt_s, 1, y, f.airspeed_fps, np.zeros(3),
                                        f.r_e_ft[k0], f.lat_axis_e[k0], model.length_ft, model.params, guard,
                                        ALL_OUTPUTS, states, outputs, 0, f.r_e_ft, f.v_e_fps, f.lat_axis_e,
                                        wind_e_fps=f.wind_e_fps)
        return states, outputs, n_rec, status, failed

    # -- the replay ----------------------------------------------------------------------------------------
    def run(self, applied: Sequence[Applied] = (), x0: np.ndarray | None = None,
            only: Sequence[int] | None = None, outside: ReplayResult | None = None) -> ReplayResult:
        """Replay with ``applied`` effects, from ``x0`` when given, else from the state estimated from the
        first samples (:meth:`initial_state`). A windowed flight: ``x0`` (K, N_STATES) gives every window's
        start, a single state the first window's (the later ones then as without ``x0``); ``only``: replay
        just these windows, the others' channels (before the sensor effects) taken from ``outside`` (else NaN):
        the attribution's screening. A replay that differs from one already made only in sensor effects that
        leave the start estimate alone (delays) is that replay seen through them (cached: a joint refit of an
        instrument's delay replayed the same trajectory at every evaluation)."""
        key = self._raw_key(applied) if x0 is None and only is None else None
        hit = None if key is None else self._raw_replays.get(key)
        if hit is not None:
            return self.sensors_only(hit, applied)
        res = self._run(applied, x0, only, outside)
        if key is not None:
            if len(self._raw_replays) >= 8:
                self._raw_replays.pop(next(iter(self._raw_replays)))
            self._raw_replays[key] = res
        return res

    def _raw_key(self, applied: Sequence[Applied]) -> bytes | None:
        """The cache key of the trajectory ``applied`` replays from the current starts, None when a sensor effect
        moves the start estimate (a bias or scale: the first-instant values are seen through it)."""
        sensors = [a for a in applied if a.effect.place == "sensor"]
        if sensors:
            qs = self.outputs
            y0 = np.array([self.init_value[q] for q in qs])
            s0 = np.array([self.init_slope[q] for q in qs])
            y1, s1 = _undo_sensors(qs, y0, s0, sensors)
            if not (np.array_equal(y0, y1) and np.array_equal(s0, s1)):
                return None
        parts = [repr([(a.name, tuple(float(v) for v in a.values)) for a in applied if a.effect.place != "sensor"])
                 .encode(), self.start_correction.tobytes()]
        if self.flight is not None:   # a flight's start: refined for this model, or the held refinement
            parts += [b"held"] + [self._held[i].tobytes() for i in sorted(self._held)] if self.hold_refinement \
                else [b"refined"]
        if self.window_starts is not None:
            parts += [self.window_starts.tobytes(), self.window_ref_eq.tobytes()]
        return b"|".join(parts)

    def _run(self, applied, x0, only, outside) -> ReplayResult:
        cfg = apply_model_effects(self.cfg, applied)
        inputs = self.inputs(applied)
        t_steps, y_cmd, _ = hook_command(self.t_rel, inputs, cfg)
        v = self.driving_airspeed(inputs["airspeed"])
        flight = None if self.flight is None else self.flight_for(inputs[STATIONS], inputs)
        windowed = len(self.windows) > 1
        x_eq = None
        given = None if x0 is None else np.array(x0, dtype=float)
        if given is not None and given.ndim == 2:
            starts = given
        else:
            if given is None or windowed:
                if only is None or 0 in only:
                    est, x_eq = self._start(cfg, applied, float(y_cmd[0]), float(v[0]), flight)
                else:   # the first window is not replayed: its rest state alone places the later windows' starts
                    est = x_eq = self.rest_state(cfg, float(y_cmd[0]), float(v[0]), flight)
                x0 = est if given is None else given
            else:
                x0 = given
            starts = np.atleast_2d(x0)
            if windowed:
                starts = np.vstack([x0, self._later_starts(cfg, applied, y_cmd, v, flight, x_eq)])
        duration = float(self.t_rel[-1]) + cfg.sim.dt_s
        hook = HookInput(kind="csv", table_t_s=t_steps, table_y_cmd_ft=y_cmd)
        diverged = None
        if self.flight is not None:
            res, diverged = self._fly(cfg, t_steps, y_cmd, starts, flight, only)
        else:
            try:
                res = simulate_tunnel(cfg, Tabulated(self.t_rel, v), duration, hook, x0=starts[0])
            except SimulationDiverged as err:
                res, diverged = err.partial, err.t_s
        pred = {}
        states = None
        if res.t_s.size >= 2:
            cols = [res.outputs[:, OUTPUT_OF[q]] for q in self.outputs]
            on_grid = self.on_grid_of(res, np.column_stack(cols + [res.states]))
            if diverged is not None:
                on_grid[self.t_rel > min(diverged, float(res.t_s[-1])) + 1e-9] = np.nan
            pred = {q: on_grid[:, j] for j, q in enumerate(self.outputs)}
            states = on_grid[:, len(cols):]
            if diverged is not None:   # the states as far as they were replayed
                states = states if np.all(np.isfinite(states[0])) else None
        else:
            pred = {q: np.full_like(self.t_rel, np.nan) for q in self.outputs}
        if only is not None and outside is not None:
            keep = np.zeros(self.t_rel.size, bool)
            for w in only:
                keep[self.windows[w][0]:self.windows[w][1]] = True
            pred = {q: np.where(keep, v, outside.raw[q]) for q, v in pred.items()}
        raw = dict(pred)
        pred = apply_sensors(self.t_rel, pred, applied)
        drive = {"y_cmd": np.interp(self.t_rel, t_steps, y_cmd), "airspeed": np.asarray(v, float)}
        return ReplayResult(self.t_s, pred, starts[0].copy(), cfg, diverged, raw, states, drive,
                            starts if windowed else None, x_eq)

    def on_grid_of(self, res, values: np.ndarray) -> np.ndarray:
        """``values`` (rows on ``res.t_s``) on the run's grid, each window from its own steps (the steps from its
        first sample to before the next window's)."""
        if len(self.windows) == 1:
            return np.column_stack([np.interp(self.t_rel, res.t_s, values[:, j]) for j in range(values.shape[1])])
        out = np.full((self.t_rel.size, values.shape[1]), np.nan)
        ok = np.isfinite(values[:, 0])
        for w, (i0, i1) in enumerate(self.windows):
            t = self.t_rel[i0:i1]
            sel = ok & (res.t_s >= t[0] - 1e-6)
            if i1 < self.t_rel.size:
                sel &= res.t_s < self.t_rel[i1] - 1e-6
            if np.count_nonzero(sel) >= 2:
                out[i0:i1] = np.column_stack([np.interp(t, res.t_s[sel], values[sel, j])
                                              for j in range(values.shape[1])])
        return out

    def _later_starts(self, cfg, applied, y_cmd, v, flight, x_eq) -> np.ndarray:
        """The starts of the windows after the first (K - 1, N_STATES): the fitted ones (:attr:`window_starts`)
        moved by this model's rest state's difference from theirs, or before any is fitted the first-instant
        estimate at each window's own start."""
        if self.window_starts is not None:
            return self.window_starts + (x_eq - self.window_ref_eq)
        dt = cfg.sim.dt_s
        out = []
        for i0, _ in self.windows[1:]:
            k = int(round(self.t_rel[i0] / dt))
            out.append(self._start(cfg, applied, float(y_cmd[k]), float(v[i0]), flight, i0)[0])
        return np.array(out)

    def _fly(self, cfg: Config, t_steps: np.ndarray, y_cmd: np.ndarray, starts: np.ndarray, f: FlightHooks,
             only: Sequence[int] | None = None):
        """The load under the flight's measured hooks: the core's fixed-step loop (sim.integrate.advance)
        with per-step hook positions, velocities and lateral axes, every step recorded; each window from its
        own start (``starts`` (K, N_STATES), one row per :attr:`windows`). Returns (a result with ``t_s``,
        ``outputs``, ``states`` on the step times, NaN where no window replayed; the time it diverged, or
        None)."""
        from types import SimpleNamespace
        model = LoadModel(cfg)
        dt = cfg.sim.dt_s
        k = t_steps.size
        states, outputs = np.full((k, N_STATES), np.nan), np.full((k, N_OUTPUTS), np.nan)
        last = len(self.windows) - 1
        for w, ((i0, i1), x0) in enumerate(zip(self.windows, starts)):
            if only is not None and w not in only:
                continue
            k0 = int(round(self.t_rel[i0] / dt))
            k1 = k if w == last else int(round(self.t_rel[i1 - 1] / dt)) + 1   # the window's steps k0 .. k1 - 1
            st, out, n_rec, status, failed = self._fly_steps(model, cfg, y_cmd, x0, f, k0, k1 - k0)
            states[k0:k1], outputs[k0:k1] = st, out
            if status != OK:
                n = k0 + n_rec
                states[n:], outputs[n:] = np.nan, np.nan
                res = SimpleNamespace(t_s=t_steps[:n], outputs=outputs[:n], states=states[:n])
                return res, float(failed * dt)
        return SimpleNamespace(t_s=t_steps, outputs=outputs, states=states), None

    def sensors_only(self, base: ReplayResult, applied: Sequence[Applied]) -> ReplayResult:
        """The replay ``base`` seen through the sensor effects of ``applied`` (no new simulation)."""
        pred = apply_sensors(self.t_rel, dict(base.raw), applied)
        return ReplayResult(self.t_s, pred, base.x0, base.cfg, base.diverged_at_s, base.raw, base.states, base.drive,
                            base.window_x0, base.x_eq)
