"""The tunnel run with controllers in the loop: measure, command, step -- at every simulation step.

Each step ``k``: the outputs at ``t_k`` (what a test measures) go to the controllers, stepped in order by the
one closed-loop driver (sim/stages.py Stages): a hook stage's command (the ACH's) is added to the open-loop
hook input, a rear-length stage (the cable-length controller) sets the rear cables' unstretched length; the
commands are held over the RK4 step to ``t_{k+1}``. No I/O: :func:`simulate_closed_loop` returns a
:class:`ClosedLoopResult` (a :class:`RunResult` plus the controllers' internal signals at the recording
rate) or raises :class:`SimulationDiverged` carrying what was recorded. ``on_rows`` also gets the
controllers' signals and on flags (control/signals.py) of the rows it is handed, for the telemetry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from ..config import Config
from ..load.model import N_OUTPUTS, OUTPUT_NAMES, OX, LoadInputs, system_outputs
from .inputs import AirspeedSchedule, HookInput
from .integrate import NO_STATES, OK, REASONS, advance, guard_bounds
from .run import TUNNEL_WIND_DIR_E, RunGrid, RunResult, SimulationDiverged
from .stages import REAR_CABLES, ControllerParameters, StageSource


@dataclass
class ClosedLoopResult(RunResult):
    signals: dict = field(default_factory=dict)   # name (unit-suffixed) -> array at the recording rate

    def signal(self, name: str) -> np.ndarray:
        return self.signals[name]


def simulate_closed_loop(cfg: Config, airspeed: AirspeedSchedule, duration_s: float, controllers: StageSource,
                         hook_input: HookInput | None = None, perturb: Mapping[str, float] | None = None,
                         x0: np.ndarray | None = None, progress: Callable[[float], None] | None = None,
                         progress_every_s: float = 5.0,
                         on_rows: Callable[[np.ndarray, np.ndarray, dict], None] | None = None,
                         on_control_step: Callable[[float, ControllerParameters], None] | None = None
                         ) -> ClosedLoopResult:
    """Simulate the isolated load in the tunnel rig with ``controllers`` in the loop (step ``cfg.sim.dt_s``,
    recording at ``cfg.sim.sample_rate_hz``). Starts, like the open-loop run, at rest in the static
    equilibrium plus ``perturb``. ``on_control_step(t_s, parameters)`` is called before every control step
    (a ground station's parameter changes act from that step on); it must not block."""
    g = RunGrid.build(cfg, airspeed, duration_s, hook_input, perturb, x0)
    model, dt, record_every, n_steps = g.model, g.dt_s, g.record_every, g.n_steps
    y_open, v_steps, x, states, outputs = g.y_cmd_steps, g.airspeed_steps, g.x0, g.states, g.outputs
    stages = controllers.stages(dt, cfg)
    parameters = stages.parameters
    n_rec = states.shape[0]
    rear_names = [f"L{c + 1}_ft" for c in REAR_CABLES] if stages.rear else []
    signals = {n: np.full(n_rec, np.nan) for n in [*stages.signals(), *rear_names]}
    switches = {n: np.zeros(n_rec) for n in stages.switches()}     # telemetry only (no unit: not CSV columns)
    guard = guard_bounds(cfg.sim)
    lengths = model.length_ft.copy()
    stages.rig(lengths, cfg.rig.cable_length_ft)                  # per-cable rigging offsets
    r0, lat, kp = model.hooks.r0_e_ft, model.hooks.lat_axis_e, model.params
    zero_v = np.zeros((2, 3))
    out = np.empty(N_OUTPUTS)
    y_step, no_idx, no_rows = np.empty(1), np.empty(0, dtype=np.int64), np.empty((0, 0))
    meas: dict[str, float] = {}
    meta = {"dt_s": dt, "record_every": record_every, "status": "ok", "controllers": controllers.describe()}
    rec = 0
    emitted = 0
    if on_rows is not None:
        progress_every_s = min(progress_every_s, 0.5)
    next_progress = progress_every_s

    def emit():
        nonlocal emitted
        if on_rows is not None and rec > emitted:
            on_rows(np.arange(emitted, rec) * record_every * dt, outputs[emitted:rec],
                    {n: a[emitted:rec] for d in (signals, switches) for n, a in d.items()})
            emitted = rec

    for k in range(n_steps + 1):
        t = k * dt
        v = float(v_steps[k])
        wind = TUNNEL_WIND_DIR_E * v
        system_outputs(x, LoadInputs(float(y_open[k]), v, wind, r0, zero_v, lat, lengths), kp, out)
        meas = dict(zip(OUTPUT_NAMES, out.tolist()))
        meas["t_s"] = t
        if on_control_step is not None:
            on_control_step(t, parameters)
        y_cmd = float(y_open[k])
        hook = stages.step(dt, meas, lengths)
        if hook is not None:
            y_cmd += hook
        if k % record_every == 0 and rec < n_rec:
            out[OX["y_cmd_ft"]] = y_cmd
            states[rec], outputs[rec] = x, out
            for name, value in stages.signals().items():
                signals[name][rec] = value
            for name, value in stages.switches().items():
                switches[name][rec] = value
            for name, c in zip(rear_names, REAR_CABLES):
                signals[name][rec] = lengths[c]
            rec += 1
        if k == n_steps:
            break
        y_step[0] = y_cmd
        _, status, _ = advance(x, 0, 1, dt, 1, y_step, v_steps[k:k + 1], TUNNEL_WIND_DIR_E, r0, lat, lengths, kp,
                               guard, no_idx, NO_STATES, no_rows, 0)
        if status != OK:
            t_fail = (k + 1) * dt
            meta.update(status="diverged", t_fail_s=t_fail)
            partial = ClosedLoopResult(np.arange(rec) * record_every * dt, states[:rec], outputs[:rec], cfg, meta,
                                       {n: a[:rec] for n, a in signals.items()})
            emit()
            raise SimulationDiverged(t_fail, x, REASONS[status], partial)
        if t + dt >= next_progress - 1e-9:
            emit()
            if progress is not None:
                progress(t + dt)
            next_progress += progress_every_s
    emit()
    t_rec = np.arange(rec) * record_every * dt
    meta.update(g.tumble_meta(cfg, t_rec, states[:rec]))
    return ClosedLoopResult(t_rec, states[:rec], outputs[:rec], cfg, meta, signals)
