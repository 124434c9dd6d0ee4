"""A tunnel run of the isolated load: from rest at the static equilibrium, with hook inputs and perturbations.

The library entry point is :func:`simulate_tunnel`; it does no I/O. A diverging run raises
:class:`SimulationDiverged`, which carries the time, the offending state and everything recorded so far; a run in
which the load tumbles (yaws beyond ``sim.tumble_yaw_deg`` from trim) says so, with the time, in its ``meta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..config import Config
from ..load.equilibrium import static_equilibrium
from ..load.model import IX, N_OUTPUTS, N_STATES, OUTPUT_NAMES, STATE_NAMES, STATE_TABLE, LoadModel
from ..units import to_internal, unit_kind
from .inputs import AirspeedSchedule, HookInput
from .integrate import OK, REASONS, guard_bounds, run_tunnel_chunk, tumble_time_s, tumble_verdict

TUNNEL_WIND_DIR_E = np.array([-1.0, 0.0, 0.0])  # the air moves along -x_E


@dataclass
class RunResult:
    """What a run recorded: time [s], states (STATE_TABLE order) and outputs (OUTPUT_NAMES order), internal units."""

    t_s: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    cfg: Config
    meta: dict = field(default_factory=dict)

    def output(self, name: str) -> np.ndarray:
        return self.outputs[:, OUTPUT_NAMES.index(name)]

    def state(self, name: str) -> np.ndarray:
        return self.states[:, STATE_NAMES.index(name)]


class SimulationDiverged(RuntimeError):
    """The run left the sane state space. ``t_s`` and ``state`` say where; ``partial`` holds what was recorded."""

    def __init__(self, t_s: float, state: np.ndarray, reason: str, partial: RunResult):
        self.t_s, self.state, self.reason, self.partial = t_s, state, reason, partial
        worst = ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, state))
        super().__init__(f"simulation diverged at t = {t_s:.4f} s ({reason}); state: {worst}")


def tumbled(t_s: float) -> dict:
    """The run metadata of a run whose load tumbled at ``t_s`` (status "tumbled", a result: no limit-cycle amplitude
    is read from it)."""
    return {"status": "tumbled", "t_tumble_s": float(t_s), "verdict": tumble_verdict(t_s)}


def parse_perturbation(text: str) -> tuple[str, float]:
    """``'psi_deg=3'`` -> (``'psi_rad'``, 0.05236): a state quantity, any allowed unit of its kind."""
    return perturbation(*_split(text), text)


def _split(text: str) -> tuple[str, str]:
    if "=" not in text:
        raise ValueError(f"perturbation '{text}' must read NAME_UNIT=VALUE, e.g. psi_deg=3")
    key, _, value = text.partition("=")
    return key.strip(), value


def perturbation(key: str, value, text: str | None = None) -> tuple[str, float]:
    """(``'psi_deg'``, 3) -> (``'psi_rad'``, 0.05236): one perturbation, ``value`` a number or its text, in the
    unit ``key`` names; ``text`` (default ``key=value``) is what an error message quotes."""
    text = f"{key}={value}" if text is None else text
    value = _finite(text, value)
    unitless = {s.name: s for s in STATE_TABLE if s.unit == "1"}
    if key in unitless:
        return key, value
    quantity, sep, unit = key.rpartition("_")
    if not sep:
        raise ValueError(f"perturbation '{text}': '{key}' has no unit; write NAME_UNIT=VALUE, e.g. psi_deg=3")
    states = {s.name.rpartition("_")[0]: s for s in STATE_TABLE if s.unit != "1"}
    if quantity not in states:
        raise ValueError(f"perturbation '{text}': state '{quantity}' is unknown; allowed: "
                         f"{', '.join(s.name for s in STATE_TABLE)}")
    spec = states[quantity]
    try:
        kind = unit_kind(unit)
    except ValueError as err:
        raise ValueError(f"perturbation '{text}': {err}") from None
    if kind != unit_kind(spec.unit):
        raise ValueError(f"perturbation '{text}': unit '{unit}' is a {kind}, state '{spec.name}' needs a "
                         f"{unit_kind(spec.unit)}")
    return spec.name, float(to_internal(value, unit))


def perturbation_states(pairs) -> dict[str, float]:
    """Perturbations summed by state, internal units: a mapping ``{NAME_UNIT: value}`` (a study's ``run.perturb``)
    or ``NAME_UNIT=VALUE`` texts (the command line's ``--perturb``)."""
    out: dict[str, float] = {}
    for item in (pairs.items() if isinstance(pairs, Mapping) else pairs):
        key, value = _split(item) if isinstance(item, str) else item
        name, v = perturbation(key, value, item if isinstance(item, str) else None)
        out[name] = out.get(name, 0.0) + v
    return out


def _finite(text: str, value) -> float:
    if isinstance(value, bool):
        raise ValueError(f"perturbation '{text}': value {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"perturbation '{text}': value '{value}' is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"perturbation '{text}': value {value} must be finite")
    return v


def initial_state(model: LoadModel, airspeed_fps: float, perturb: Mapping[str, float] | None = None) -> np.ndarray:
    """Rest at the static equilibrium for ``airspeed_fps``, plus additive perturbations by state name."""
    return perturbed(static_equilibrium(model, airspeed_fps), perturb)


def perturbed(x_trim: np.ndarray, perturb: Mapping[str, float] | None) -> np.ndarray:
    """A copy of ``x_trim`` plus additive perturbations by state name."""
    x = np.array(x_trim, dtype=float)
    for name, value in (perturb or {}).items():
        if name not in IX:
            raise ValueError(f"perturbation of unknown state '{name}'; allowed: {', '.join(STATE_NAMES)}")
        x[IX[name]] += value
    return x


def step_and_record_every(cfg: Config, duration_s: float) -> tuple[float, int]:
    """(dt_s, steps per recorded sample); ValueError when the duration or sample rate cannot be honoured."""
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ValueError(f"duration_s = {duration_s!r} must be a finite number > 0")
    dt = cfg.sim.dt_s
    record_every = max(1, int(round(1.0 / (cfg.sim.sample_rate_hz * dt))))
    if abs(record_every * dt * cfg.sim.sample_rate_hz - 1.0) > 1e-6:
        raise ValueError(f"sample rate {cfg.sim.sample_rate_hz} Hz is not a whole fraction of the step rate "
                         f"{1 / dt:g} Hz (dt_s = {dt}); allowed: {1 / dt:g}/n Hz")
    return dt, record_every


@dataclass
class RunGrid:
    """What every fixed-step run sets up: the model, the step grid, the inputs on it, the start and the records."""

    model: LoadModel
    dt_s: float
    record_every: int
    n_steps: int
    y_cmd_steps: np.ndarray
    airspeed_steps: np.ndarray
    x0: np.ndarray
    states: np.ndarray
    outputs: np.ndarray
    psi_trim_rad: float         # the start's yaw before any perturbation: the tumble check's reference

    def tumble_meta(self, cfg: Config, t_s: np.ndarray, states: np.ndarray) -> dict:
        """:func:`tumbled` of the recorded ``states`` (STATE_TABLE order) when the load tumbled, else {}."""
        t = tumble_time_s(t_s, states[:, IX["psi_rad"]], states[:, IX["theta_rad"]], states[:, IX["phi_rad"]],
                          self.psi_trim_rad, cfg.sim.tumble_yaw_deg)
        return {} if t is None else tumbled(t)

    @staticmethod
    def build(cfg: Config, airspeed: AirspeedSchedule, duration_s: float, hook_input: HookInput | None,
              perturb: Mapping[str, float] | None, x0: np.ndarray | None) -> "RunGrid":
        dt, record_every = step_and_record_every(cfg, duration_s)
        model = LoadModel(cfg)
        n_steps = int(round(duration_s / dt))
        t_steps = np.arange(n_steps + 1) * dt
        y_cmd = (hook_input or HookInput())(t_steps)
        v_steps = airspeed(t_steps)
        x_trim = static_equilibrium(model, float(v_steps[0])) if x0 is None else np.array(x0, dtype=float)
        x_start = perturbed(x_trim, perturb) if x0 is None else x_trim
        n_rec = n_steps // record_every + 1
        return RunGrid(model, dt, record_every, n_steps, y_cmd, v_steps, x_start,
                       np.full((n_rec, N_STATES), np.nan), np.full((n_rec, N_OUTPUTS), np.nan),
                       float(x_trim[IX["psi_rad"]]))


def simulate_tunnel(cfg: Config, airspeed: AirspeedSchedule, duration_s: float, hook_input: HookInput | None = None,
                    perturb: Mapping[str, float] | None = None, x0: np.ndarray | None = None,
                    progress: Callable[[float], None] | None = None, chunk_s: float = 5.0,
                    on_rows: Callable[[np.ndarray, np.ndarray], None] | None = None) -> RunResult:
    """Simulate the isolated load in the tunnel rig of ``cfg`` for ``duration_s``.

    Step ``cfg.sim.dt_s``; records at ``cfg.sim.sample_rate_hz`` (which must divide the step rate).
    ``progress(t_s)`` is called between chunks of ``chunk_s`` of simulated time; ``on_rows(t_s, outputs)``
    (telemetry) gets each chunk's new records (OUTPUT_NAMES order, internal units). A chunk of 5 s takes a
    few ms of wall time unpaced, and a paced feeder spreads its rows over wall time itself, so telemetry
    needs no smaller chunks (0.5 s chunks cost about 6 % of the run in kernel calls).
    A load that yaws beyond ``cfg.sim.tumble_yaw_deg`` from trim (upright) tumbled: the run goes on, and its
    ``meta`` says status "tumbled" and ``t_tumble_s`` (:func:`tumbled`).
    """
    g = RunGrid.build(cfg, airspeed, duration_s, hook_input, perturb, x0)
    model, dt, record_every, n_steps = g.model, g.dt_s, g.record_every, g.n_steps
    y_cmd, v_steps, x0, states, outputs = g.y_cmd_steps, g.airspeed_steps, g.x0, g.states, g.outputs
    guard = guard_bounds(cfg.sim)
    chunk = max(record_every, int(round(chunk_s / dt)) // record_every * record_every)
    x, k, rec = np.asarray(x0, dtype=float), 0, 0
    meta = {"dt_s": dt, "record_every": record_every, "status": "ok"}
    while k < n_steps:
        n = min(chunk, n_steps - k)
        x, n_new, status, failed = run_tunnel_chunk(
            x, k, n, dt, record_every, y_cmd, v_steps, TUNNEL_WIND_DIR_E, model.hooks.r0_e_ft,
            model.hooks.lat_axis_e, model.length_ft, model.params, guard, states, outputs, rec)
        if on_rows is not None and n_new:
            on_rows(np.arange(rec, rec + n_new) * record_every * dt, outputs[rec:rec + n_new])
        rec += n_new
        if status != OK:
            t_fail = failed * dt
            meta.update(status="diverged", t_fail_s=t_fail)
            partial = RunResult(np.arange(rec) * record_every * dt, states[:rec], outputs[:rec], cfg, meta)
            raise SimulationDiverged(t_fail, x, REASONS[status], partial)
        k += n
        if progress is not None:
            progress(k * dt)
    t_rec = np.arange(rec) * record_every * dt
    meta.update(g.tumble_meta(cfg, t_rec, states[:rec]))
    return RunResult(t_rec, states[:rec], outputs[:rec], cfg, meta)
