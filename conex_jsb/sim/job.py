"""The tunnel job behind ``conex-jsb tunnel``: run, then write the measured-run file (CSV or Parquet) and its
sidecar."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .. import __version__
from ..config import Config
from ..load.model import OUTPUT_NAMES, STATE_NAMES
from ..runfile import QUANTITIES, columns_from_internal, run_format, write_run
from ..units import fps_to_kt, kt_to_fps
from .inputs import AirspeedSchedule, HookInput
from .run import RunResult, SimulationDiverged, simulate_tunnel


def _closed_loop():
    from . import closed_loop  # imported on use: the open-loop path does not need the control package
    return closed_loop


@dataclass
class TunnelJob:
    cfg: Config
    airspeed_kt: float
    duration_s: float
    airspeed_end_kt: float | None = None
    hook_input: HookInput = field(default_factory=HookInput)
    perturb: dict[str, float] = field(default_factory=dict)
    description: str = ""
    controllers: object | None = None   # a control.registry.ControllerSet: run with controllers in the loop
    declared: Config | None = None      # what the sidecar declares (None: cfg); less than cfg for a synthetic
                                        # measured run with a hidden effect (``tunnel --hidden``)

    def schedule(self) -> AirspeedSchedule:
        end = None if self.airspeed_end_kt is None else kt_to_fps(self.airspeed_end_kt)
        return AirspeedSchedule(kt_to_fps(self.airspeed_kt), end, 0.0, self.duration_s)


# (output index, docs/model.md quantity) of every output that is a measured quantity, in OUTPUT_NAMES order
_QUANTITY_OUTPUTS = tuple((i, name.rpartition("_")[0]) for i, name in enumerate(OUTPUT_NAMES)
                          if name.rpartition("_")[0] in QUANTITIES)


def channels_by_quantity(result: RunResult) -> dict:
    """The run's channels keyed by docs/model.md quantity, internal units."""
    out = {"t": result.t_s}
    for i, quantity in _QUANTITY_OUTPUTS:
        out[quantity] = result.outputs[:, i]
    return out


def csv_columns(result: RunResult) -> dict:
    """The CSV columns of a run: the docs/model.md quantities, then any controller signals (already unit-suffixed)."""
    columns = columns_from_internal(channels_by_quantity(result))
    columns.update(getattr(result, "signals", {}) or {})
    return columns


def sidecar_for(job: TunnelJob, result: RunResult, extra_run: dict | None = None) -> dict:
    run = {
        "description": job.description or f"conex-jsb tunnel run, {job.cfg.load_name} at {job.airspeed_kt:g} kt",
        "load": job.cfg.load_name, "scale": 1, "airspeed_kt": float(job.airspeed_kt),
        "duration_s": float(job.duration_s), "input": job.hook_input.kind,
        "cable_model": list(job.cfg.cable.model), "aero_model": job.cfg.aero.model,
        "generator": f"conex-jsb {__version__}", "status": result.meta.get("status", "ok"),
    }
    if run["status"] == "tumbled":            # a result, with its time (conex_jsb.sim.run.tumbled)
        run.update(t_tumble_s=result.meta["t_tumble_s"], verdict=result.meta["verdict"])
    if job.airspeed_end_kt is not None:
        run["airspeed_end_kt"] = float(job.airspeed_end_kt)
    if job.perturb:
        run["perturb"] = dict(job.perturb)
    if job.controllers:
        run["controllers"] = job.controllers.describe()
    run.update(extra_run or {})
    return {"run": run, **(job.declared or job.cfg).to_dict()}


def run_tunnel_job(job: TunnelJob, out_csv: str | Path, progress: Callable[[float], None] | None = None,
                   on_rows: Callable | None = None, on_control_step: Callable | None = None) -> RunResult:
    """Simulate and write ``out_csv`` (``.csv`` or ``.parquet``) plus ``<stem>.toml``. On divergence the recorded
    part is still written (sidecar ``run.status = "diverged"``, with the time and state) and the exception is
    re-raised. A run whose load tumbled is written as far as it ran (sidecar ``run.status = "tumbled"``,
    ``t_tumble_s``, ``verdict``). A file name of another kind is a ValueError before anything runs.
    ``on_control_step``: see :func:`~.closed_loop.simulate_closed_loop` (runs with controllers only)."""
    run_format(out_csv)
    try:
        if job.controllers:
            result = _closed_loop().simulate_closed_loop(job.cfg, job.schedule(), job.duration_s, job.controllers,
                                                         job.hook_input, job.perturb, progress=progress,
                                                         on_rows=on_rows, on_control_step=on_control_step)
        else:
            result = simulate_tunnel(job.cfg, job.schedule(), job.duration_s, job.hook_input, job.perturb,
                                     progress=progress, on_rows=on_rows)
    except SimulationDiverged as err:
        extra = {"status": "diverged", "t_fail_s": err.t_s, "fail_reason": err.reason,
                 "fail_state": dict(zip(STATE_NAMES, map(float, err.state)))}
        write_run(out_csv, csv_columns(err.partial), sidecar_for(job, err.partial, extra))
        raise
    write_run(out_csv, csv_columns(result), sidecar_for(job, result))
    return result


__all__ = ["TunnelJob", "run_tunnel_job", "channels_by_quantity", "fps_to_kt"]
