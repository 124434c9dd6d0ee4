"""Run kinds: what one case of a study computes. :func:`run_task` is the unit of work a worker executes
(a local process or a Dask worker): a list of cases in, one result row per case out. It never raises for
a case: a bad parameter combination, a divergence or any other error becomes a row with its status and
message."""

from __future__ import annotations

import math
import time
import traceback
from collections import defaultdict
from typing import Any

import numpy as np

from ..config import ConfigError
from ..control.ach import flight_schedule_settings
from ..control.registry import BY_KEY, ControllerSet
from ..units import kt_to_fps
from .metrics import CHANNELS, modal_metrics, static_slack_onset_kt, time_metrics
from .spec import CONTROL_MODES, Case, Study


def _row(study: Study, case: Case, status: str, error: str = "", t_fail_s: float = math.nan,
         elapsed_s: float = math.nan, cfg=None, run: dict | None = None, metrics: dict | None = None) -> dict:
    row: dict[str, Any] = {"case_id": case.case_id, "status": status, "error": error, "t_fail_s": t_fail_s,
                           "elapsed_s": elapsed_s}
    row.update(case.params)
    row["weight_lb"] = float(cfg.load.weight_lb) if cfg is not None else math.nan
    row["cable_length_ft"] = float(cfg.rig.cable_length_ft) if cfg is not None else math.nan
    row["airspeed_kt"] = float(run["airspeed_kt"]) if run is not None else math.nan
    for m in study.metric_names():
        row[m] = (metrics or {}).get(m, "" if m == "min_damping_mode" else math.nan)
    return row


def _with_static_slack(study: Study, cfg, m: dict) -> dict:
    """``m`` with ``static_slack_onset_kt`` when the study keeps it (NaN where it cannot be computed)."""
    if "static_slack_onset_kt" in study.metric_names():
        m["static_slack_onset_kt"] = _safe(static_slack_onset_kt, cfg, study.metrics["slack_scan_max_kt"])
    return m


def flown_kt(run: dict, key: str = "airspeed_kt") -> float:
    """The airspeed the load flies at, kt: the run's (indicated) ``key`` plus its ``airspeed_error_kt``."""
    v = run[key] + run.get("airspeed_error_kt", 0.0)
    if v < 0.0:
        raise ValueError(f"run.{key} + run.airspeed_error_kt = {v:g} kt is below zero; allowed: at least 0 kt")
    return v


def controllers_for(study: Study, cfg, run: dict):
    """The controllers ``run.control`` puts in the loop (a control.registry.ControllerSet), or None (open loop):
    the ACH is the tunnel's lagged-roll ACH or, in flight, the schedule designed on the coupled aircraft."""
    mode = run.get("control", CONTROL_MODES[0])
    if mode == CONTROL_MODES[0]:
        return None
    ach = flight_schedule_settings(cfg) if study.kind == "flight" else BY_KEY["ach"].settings(cfg)
    clc = BY_KEY["cable_length"].settings(cfg) if mode == "ach+cable-length" else None
    return ControllerSet(ach=ach, cable_length=clc)


def _perturbations(run: dict) -> dict[str, float]:
    from ..sim.run import perturbation_states    # on use: the run module loads numba's kernels
    return perturbation_states(run.get("perturb", {}))


# ----------------------------------------------------------------------------------------------------------
def _tunnel_histories(cfg, run: dict):
    from ..sim.inputs import AirspeedSchedule, HookInput
    dt = cfg.sim.dt_s
    n_steps = int(round(run["duration_s"] / dt))
    record_every = int(round(1.0 / (run["sample_rate_hz"] * dt)))
    if record_every < 1 or abs(record_every * dt * run["sample_rate_hz"] - 1.0) > 1e-6:
        raise ValueError(f"run.sample_rate_hz = {run['sample_rate_hz']:g} is not a whole fraction of the step "
                         f"rate {1 / dt:g} Hz (sim.dt_s = {dt}); allowed: {1 / dt:g}/n Hz")
    t = np.arange(n_steps + 1) * dt
    end = None if run["airspeed_end_kt"] is None else kt_to_fps(flown_kt(run, "airspeed_end_kt"))
    v = AirspeedSchedule(kt_to_fps(flown_kt(run)), end, run["ramp_start_s"], run["ramp_end_s"])(t)
    y = HookInput(kind=run["input"], **cfg.section("inputs"))(t)
    return dt, n_steps, record_every, v, y


def run_tunnel_cases(study: Study, cases: list[Case], threads: int | None = 1) -> list[dict]:
    """Tunnel runs through the batch kernel, grouped by (dt, steps, recording interval); runs with controllers
    one by one (the closed loop steps the controllers between RK4 steps)."""
    from ..sim.batch import NO_EQUILIBRIUM, BatchRun, run_batch
    rows: dict[int, dict] = {}
    groups: dict[tuple, list] = defaultdict(list)
    for case in cases:
        try:
            cfg, run = study.case_config(case), study.case_run(case)
        except (ConfigError, ValueError) as err:
            rows[case.case_id] = _row(study, case, "error", str(err))
            continue
        if run["control"] != CONTROL_MODES[0]:     # controllers in the loop: the batch kernel runs none
            rows[case.case_id] = run_tunnel_one_by_one(study, case)
            continue
        try:
            dt, n_steps, rec_every, v, y = _tunnel_histories(cfg, run)
            perturb = _perturbations(run)
        except (ConfigError, ValueError) as err:
            rows[case.case_id] = _row(study, case, "error", str(err), cfg=cfg, run=run)
            continue
        groups[(dt, n_steps, rec_every)].append((case, cfg, run, BatchRun(cfg, v, y, perturb)))
    for (dt, n_steps, rec_every), items in groups.items():
        t0 = time.perf_counter()
        try:
            results = [run_batch([it[3] for it in items], dt, n_steps * dt, rec_every, CHANNELS, threads)]
            index = [list(range(len(items)))]
        except Exception:  # isolate the culprit: one by one
            results, index = [], []
            for k, it in enumerate(items):
                try:
                    results.append(run_batch([it[3]], dt, n_steps * dt, rec_every, CHANNELS, threads))
                    index.append([k])
                except Exception as err:  # noqa: BLE001 - recorded, not fatal
                    case = it[0]
                    rows[case.case_id] = _row(study, case, "error", _describe(err), cfg=it[1], run=it[2])
        per_run = (time.perf_counter() - t0) / max(1, len(items))
        for res, idx in zip(results, index):
            for j, k in enumerate(idx):
                case, cfg, run, _ = items[k]
                st = int(res.status[j])
                if st == NO_EQUILIBRIUM:
                    rows[case.case_id] = _row(study, case, "no_equilibrium", res.errors[j], cfg=cfg, run=run,
                                              elapsed_s=per_run)
                    continue
                if st != 0:
                    rows[case.case_id] = _row(study, case, "diverged", res.errors[j], float(res.t_fail_s[j]),
                                              per_run, cfg, run)
                    continue
                if np.isfinite(res.t_tumble_s[j]):   # a tumble is a result, with its time; never an amplitude
                    rows[case.case_id] = _row(study, case, "tumbled", res.errors[j], float(res.t_tumble_s[j]),
                                              per_run, cfg, run)
                    continue
                m = time_metrics(res.t_s, res.outputs[j], study.metrics)
                t1 = time.perf_counter()            # the run's share of the batch, plus its static slack scan
                m = _with_static_slack(study, cfg, m)
                rows[case.case_id] = _row(study, case, "ok", "", math.nan, per_run + time.perf_counter() - t1, cfg,
                                          run, m)
    return [rows[c.case_id] for c in cases]


def _safe(fn, *args) -> float:
    try:
        return fn(*args)
    except Exception:  # noqa: BLE001 - a metric that cannot be computed is NaN
        return math.nan


def _describe(err: BaseException) -> str:
    tb = traceback.extract_tb(err.__traceback__)
    where = f" (at {tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
    return f"{type(err).__name__}: {err}{where}"


def run_tunnel_one_by_one(study: Study, case: Case) -> dict:
    """One case through :func:`conex_jsb.sim.run.simulate_tunnel` (the batch kernel's reference, for tests and
    bench) or, with controllers in the loop (``run.control``), :func:`conex_jsb.sim.closed_loop.simulate_closed_loop`."""
    from ..load.model import OUTPUT_NAMES
    from ..sim.inputs import AirspeedSchedule, HookInput
    from ..sim.integrate import tumble_verdict
    from ..sim.run import SimulationDiverged, simulate_tunnel
    t0 = time.perf_counter()
    try:
        cfg, run = study.case_config(case), study.case_run(case)
        cfg = cfg.replace({"sim.sample_rate_hz": run["sample_rate_hz"]})
        end = None if run["airspeed_end_kt"] is None else kt_to_fps(flown_kt(run, "airspeed_end_kt"))
        sched = AirspeedSchedule(kt_to_fps(flown_kt(run)), end, run["ramp_start_s"], run["ramp_end_s"])
        hook = HookInput(kind=run["input"], **cfg.section("inputs"))
        controllers = controllers_for(study, cfg, run)
        if controllers:
            from ..sim.closed_loop import simulate_closed_loop
            res = simulate_closed_loop(cfg, sched, run["duration_s"], controllers, hook, _perturbations(run))
        else:
            res = simulate_tunnel(cfg, sched, run["duration_s"], hook, _perturbations(run))
    except SimulationDiverged as err:
        return _row(study, case, "diverged", str(err).split(";")[0], err.t_s, time.perf_counter() - t0, cfg, run)
    except (ConfigError, ValueError) as err:
        return _row(study, case, "error", str(err))
    if res.meta["status"] == "tumbled":
        t = res.meta["t_tumble_s"]
        return _row(study, case, "tumbled", tumble_verdict(t), t, time.perf_counter() - t0, cfg, run)
    rec = res.outputs[:, [OUTPUT_NAMES.index(c) for c in CHANNELS]]
    m = _with_static_slack(study, cfg, time_metrics(res.t_s, rec, study.metrics))
    return _row(study, case, "ok", "", math.nan, time.perf_counter() - t0, cfg, run, m)


# ----------------------------------------------------------------------------------------------------------
def run_modal_case(study: Study, case: Case) -> dict:
    t0 = time.perf_counter()
    try:
        cfg, run = study.case_config(case), study.case_run(case)
    except (ConfigError, ValueError) as err:
        return _row(study, case, "error", str(err))
    try:
        m = _with_static_slack(study, cfg, modal_metrics(cfg, run["airspeed_kt"]))
    except Exception as err:  # noqa: BLE001 - e.g. no equilibrium at this speed
        from ..load.equilibrium import EquilibriumError
        status = "no_equilibrium" if isinstance(err, EquilibriumError) else "error"
        return _row(study, case, status, _describe(err), elapsed_s=time.perf_counter() - t0, cfg=cfg, run=run)
    return _row(study, case, "ok", "", math.nan, time.perf_counter() - t0, cfg, run, m)


def run_flight_case(study: Study, case: Case) -> dict:
    """The load under the JSBSim CH-47 host, trimmed and held by the autopilot (conex_jsb.host.flight)."""
    t0 = time.perf_counter()
    try:
        cfg, run = study.case_config(case), study.case_run(case)
        perturb = _perturbations(run)
    except (ConfigError, ValueError) as err:
        return _row(study, case, "error", str(err))
    try:
        from ..host.flight import FlightLoop, fly_with_load
        from ..load.model import OUTPUT_NAMES
        controllers = controllers_for(study, cfg, run)
        fdm, _, sl = fly_with_load(flown_kt(run), cfg=cfg, altitude_ft=run["altitude_ft"], n_sub=run["n_sub"])
        if perturb:
            sl.perturb(perturb)
        every = max(1, int(round(1.0 / (run["sample_rate_hz"] * fdm.dt_s))))
        idx = [OUTPUT_NAMES.index(c) for c in CHANNELS]
        t, rec = [], []

        def record(k: int) -> None:
            if k % every == 0:
                t.append(k * fdm.dt_s)
                values = sl.outputs().values[idx]
                values[hook] = loop.y_cmd_ft      # the ACH's command (the load's y_cmd is the open-loop input)
                rec.append(values)
        loop = FlightLoop(fdm, sl, cfg, controllers)
        hook = CHANNELS.index("y_cmd_ft")
        stopped = loop.run(int(round(run["duration_s"] / fdm.dt_s)), record)
        if stopped is not None and isinstance(stopped.error, FloatingPointError):
            return _row(study, case, "diverged", str(stopped.error)[:300], stopped.t_s,
                        time.perf_counter() - t0, cfg, run)
        if stopped is not None:
            raise stopped.error
        m = time_metrics(np.array(t), np.array(rec), study.metrics)
    except FloatingPointError as err:
        return _row(study, case, "diverged", str(err)[:300], elapsed_s=time.perf_counter() - t0, cfg=cfg, run=run)
    except Exception as err:  # noqa: BLE001 - recorded, not fatal
        return _row(study, case, "error", _describe(err), elapsed_s=time.perf_counter() - t0, cfg=cfg, run=run)
    return _row(study, case, "ok", "", math.nan, time.perf_counter() - t0, cfg, run, m)


def run_task(study: Study, cases: list[Case], threads: int | None = 1) -> list[dict]:
    """Run ``cases`` of ``study``; one row per case, in order. The worker-side entry point."""
    if study.kind == "tunnel":
        return run_tunnel_cases(study, cases, threads)
    fn = run_modal_case if study.kind == "modal" else run_flight_case
    rows = []
    for c in cases:
        try:
            rows.append(fn(study, c))
        except Exception as err:  # noqa: BLE001 - belt and braces: never lose a task
            rows.append(_row(study, c, "error", _describe(err)))
    return rows
