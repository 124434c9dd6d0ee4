"""Benchmark: validating a 120 s measured run against the whole effect library, the per-instrument sensor
effects and the search for terms outside the library included (targets on 2 cores: a tunnel run within 3
minutes, a flight run within 5) next to the cost of one replay of that run, measured side by side in one run.

The runs are synthetic (conex_jsb.validation.synthetic). Tunnel: the 2K CONEX at 40 kt under a 0.8-8 rad/s
hook sweep, with one undeclared effect (the rear hook 0.8 ft higher than declared) and coloured sensor noise.
Flight: the CH-47 host at 60 kt with the load swinging (``synthetic.flight_run``: recorded from 3 s on, the
aircraft's motion driving the hooks), the load's IMU lagging 0.1 s, coloured sensor noise.

Flight, 120 s, 2 workers, measured once each (docs/validation.md, "Attribution on a flight"): replayed in one
piece, 1933 s at load average 6.8 -> 3.1, wrong (inertia_scale 2.30 and two gimbal biases added). In six 20 s
windows each from its own start, candidates screened on two: sensor_delay[load_imu] added first (step 1 done
at 324 s, load 5.7), then sensor_bias[theta] (step 2 at 1016 s, load 6.4). With the hook motion
compiled: 338.8 s at load 0.2 -> 1.5 (3 steps, 144 candidate fits, 2339 evaluations; one replay 203 ms, ratio 1668),
sensor_delay[load_imu] 0.09915 +- 0.00087 s and sensor_bias[theta] 0.00055 rad (the aircraft's pitch wander):
target missed by 13 %. With the start fit stopped when its next correction explains only noise, the start
basis's SVD per window and ``_settle`` keeping a frame the refit barely moved: 107.1 s at load 1.4 (3 steps, 147
fits, 2524 evaluations; the previous main 208.1 s beside it on the quiet machine), the same two effects added
(0.09859 +- 0.0012 s). Tunnel, same session: 68.8 s at load 0.2 -> 1.4 (99 fits, 1789 evaluations; 186.2 s
once at load 1.4 -> 2.4 on the shared machine).

    .venv/bin/python bench/bench_validation.py [--case both|tunnel|flight] [--duration 120] [--workers 0] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_analysis import best_of   # bench/ is on the path when run as a script
from conex_jsb.effects.instruments import DEFAULT_GROUPS
from conex_jsb.validation.attribution import Settings, _worker_count, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import flight_run, make_run

LIMIT_S = {"tunnel": 180.0, "flight": 300.0}   # targets: a 120 s run, whole library, 2 cores: 3 / 5 minutes
LAG_S = 0.1


def make_case(case: str, tmp: Path, duration_s: float):
    """(prepared run, description) of the benchmark's tunnel or flight case."""
    if case == "tunnel":
        syn = make_run(tmp / "run.csv", truth={"rig.rear_hook_raise_in": 26.0 + 0.8 * 12}, duration_s=duration_s,
                       seed=3)
        return prepare(syn), "2K CONEX at 40 kt, hook sweep, rear hook 0.8 ft higher than declared"
    imu = DEFAULT_GROUPS["load_imu"]
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in imu else v for k, v in ch.items()}
    path = flight_run(tmp / "flight.csv", duration_s=duration_s, sensor=lag, seed=3)
    return prepare(path), f"CH-47 flight at 60 kt, load swinging, load IMU lagging {LAG_S:g} s"


def measure(case: str, duration_s: float, workers: int | None, profile: bool) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run, what = make_case(case, Path(tmp), duration_s)
        t_make = time.perf_counter() - t0
        rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
        rp.run()   # compile / load caches, the declared equilibrium
        # a fresh replayer each time: a replayer returns a replay it has already made from its cache
        t_replay = best_of(lambda: Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft).run(), 3)
        x0 = rp.run().x0
        t_replay_x0 = best_of(lambda: rp.run(x0=x0), 3)
        settings = Settings.from_config(run.cfg)
        if workers is not None:
            settings = Settings(**{**settings.__dict__, "workers_count": workers})
        counts = {}

        def progress(step):
            counts.setdefault("steps", 0)
            counts["steps"] += 1
            counts["replays"] = counts.get("replays", 0) + sum(f.evaluations for f in step.candidates)
            counts["candidates"] = counts.get("candidates", 0) + len(step.candidates)
            print(f"  step {counts['steps']} done at {time.perf_counter() - t0:7.1f} s (load {os.getloadavg()[0]:.1f}): "
                  f"{step.accepted.name if step.accepted else 'nothing'} added", flush=True)

        prof = cProfile.Profile() if profile else None
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        if prof:
            prof.enable()
        att = attribute(run.t_s, run.channels, run.cfg, settings, progress=progress, instruments=run.instruments,
                        hook_stations_b_ft=run.hook_stations_b_ft)
        rep = build_report(run, att)
        if prof:
            prof.disable()
        t_val = time.perf_counter() - t0
        load1 = os.getloadavg()
    n_workers = _worker_count(settings)
    limit = LIMIT_S[case]
    print(f"{case}: {what}, {duration_s:g} s, {run.t_s.size} samples, {len(rp.outputs)} channels; "
          f"{n_workers} worker process(es), {os.cpu_count()} cores; load average {load0[0]:.1f} before, "
          f"{load1[0]:.1f} after (1 min)")
    print(f"  measured run written                                    : {t_make:8.2f} s")
    print(f"  one replay (a new replayer, the initial-state estimate) : {t_replay * 1e3:8.1f} ms")
    print(f"  one replay from a given initial state                   : {t_replay_x0 * 1e3:8.1f} ms")
    print(f"  validation against the whole library (attribute+report) : {t_val:8.2f} s"
          f"  ({counts.get('steps', 0)} steps, {counts.get('candidates', 0)} candidate fits, "
          f"{counts.get('replays', 0)} candidate evaluations)")
    print(f"  ratio validation / one replay                           : {t_val / t_replay:8.0f}")
    print(f"  added: {[e['name'] for e in rep['effects_added']]}; proposed outside the library: "
          f"{[t['expression'] for t in rep['proposed_terms']]}; verdict: {rep['verdict']}")
    print(f"  target <= {limit:.0f} s on 2 cores: {'met' if t_val <= limit else 'NOT met'} ({t_val:.1f} s)")
    if prof:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--case", choices=("tunnel", "flight", "both"), default="both")
    ap.add_argument("--workers", type=int, default=None, help="override validation.workers_count (0 = all cores)")
    ap.add_argument("--profile", action="store_true", help="profile the attribution (parent process)")
    args = ap.parse_args()
    for case in (("tunnel", "flight") if args.case == "both" else (args.case,)):
        measure(case, args.duration, args.workers, args.profile)


if __name__ == "__main__":
    main()
