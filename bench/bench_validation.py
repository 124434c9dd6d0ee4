"""Benchmark: validating a 120 s measured run against the whole effect library, the per-instrument sensor
effects and the search for terms outside the library included (target: at most 3 minutes on
2 cores) next to the cost of one replay of that run, measured side by side in one run.

The run is synthetic (conex_jsb.validation.synthetic): the 2K CONEX at 40 kt under a 0.8-8 rad/s hook sweep,
with one undeclared effect (the rear hook 0.8 ft higher than declared) and coloured sensor noise.

    .venv/bin/python bench/bench_validation.py [--duration 120] [--workers 0] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import tempfile
import time
from pathlib import Path

from bench_analysis import best_of   # bench/ is on the path when run as a script
from conex_jsb.validation.attribution import Settings, _worker_count, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import make_run

LIMIT_S = 180.0   # target: a 120 s run against the whole library in at most 3 minutes on 2 cores


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=None, help="override validation.workers_count (0 = all cores)")
    ap.add_argument("--profile", action="store_true", help="profile the attribution (parent process)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        syn = make_run(Path(tmp) / "run.csv", truth={"rig.rear_hook_raise_in": 26.0 + 0.8 * 12},
                       duration_s=args.duration, seed=3)
        t_make = time.perf_counter() - t0
        run = prepare(syn)
        rp = Replayer(run.t_s, run.channels, run.cfg)
        rp.run()   # compile / load caches, the declared equilibrium
        t_replay = best_of(lambda: rp.run(), 3)
        x0 = rp.run().x0
        t_replay_x0 = best_of(lambda: rp.run(x0=x0), 3)
        settings = Settings.from_config(run.cfg)
        if args.workers is not None:
            settings = Settings(**{**settings.__dict__, "workers_count": args.workers})
        counts = {}

        def progress(step):
            counts.setdefault("steps", 0)
            counts["steps"] += 1
            counts["replays"] = counts.get("replays", 0) + sum(f.evaluations for f in step.candidates)
            counts["candidates"] = counts.get("candidates", 0) + len(step.candidates)

        prof = cProfile.Profile() if args.profile else None
        t0 = time.perf_counter()
        if prof:
            prof.enable()
        att = attribute(run.t_s, run.channels, run.cfg, settings, progress=progress)
        rep = build_report(run, att)
        if prof:
            prof.disable()
        t_val = time.perf_counter() - t0
    n_workers = _worker_count(settings)
    print(f"2K CONEX at 40 kt, {args.duration:g} s hook sweep, rear hook 0.8 ft higher than declared, "
          f"{run.t_s.size} samples, {len(rp.outputs)} channels; {n_workers} worker process(es), "
          f"{os.cpu_count()} cores")
    print(f"  synthetic run written (truth + declared, noise-free)    : {t_make:8.2f} s")
    print(f"  one replay (incl. the initial-state estimate)           : {t_replay * 1e3:8.1f} ms")
    print(f"  one replay from a given initial state                   : {t_replay_x0 * 1e3:8.1f} ms")
    print(f"  validation against the whole library (attribute+report) : {t_val:8.2f} s"
          f"  ({counts.get('steps', 0)} steps, {counts.get('candidates', 0)} candidate fits, "
          f"{counts.get('replays', 0)} candidate evaluations)")
    print(f"  ratio validation / one replay                           : {t_val / t_replay:8.0f}")
    print(f"  added: {[e['name'] for e in rep['effects_added']]}; proposed outside the library: "
          f"{[t['expression'] for t in rep['proposed_terms']]}; verdict: {rep['verdict']}")
    print(f"  target <= {LIMIT_S:.0f} s on 2 cores: {'met' if t_val <= LIMIT_S else 'NOT met'} ({t_val:.1f} s)")
    if prof:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(25)


if __name__ == "__main__":
    main()
