"""Benchmark: what a flight's start refinement costs inside an attribution. The 10 s flight of ``conex-jsb fly
--airspeed 60 --duration 10 --perturb psi_deg=6 --perturb phi_deg=3`` (every column, no noise) through the whole
library on one worker: the start refinements made (``Replayer._refine_start``'s output-error fits), the candidate
starts that reused the frame's refinement instead, the load replays (``Replayer._fly_steps``: the one-second
horizon replays of the refinements and the whole-record replays) and the CPU seconds.

``--refine-every-start``: every candidate refines its own start, as before the refinement was held per frame.

Measured (docs/validation.md, the replay on a flight), load 9-12 on 2 cores: held, 12 refinements, 409 starts
held, 1483 replays, 75 CPU-s, nothing added. Refining every start: 434 refinements and ~98,000 one-second
replays, 200-700 CPU-s by earlier measurements.

    .venv/bin/python bench/bench_flight_start.py [--refine-every-start] [--out flight.csv]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from conex_jsb.host.flight_job import fly
from conex_jsb.units import deg_to_rad
from conex_jsb.validation import replay
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report

PERTURB = {"psi_rad": deg_to_rad(6.0), "phi_rad": deg_to_rad(3.0)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--refine-every-start", action="store_true")
    ap.add_argument("--out", type=Path, help="the flight's CSV (flown when missing; default a temporary file)")
    args = ap.parse_args()
    counts = {"refinements": 0, "held": 0, "replays": 0}
    refine, fly_steps = replay.Replayer._refine_start, replay.Replayer._fly_steps

    def counted_refine(self, x0, cfg, applied, f, i0=0):
        if args.refine_every_start:
            self.hold_refinement = False
        counts["held" if self.hold_refinement and i0 in self._held else "refinements"] += 1
        return refine(self, x0, cfg, applied, f, i0)

    def counted_fly(self, *a, **k):
        counts["replays"] += 1
        return fly_steps(self, *a, **k)

    replay.Replayer._refine_start, replay.Replayer._fly_steps = counted_refine, counted_fly
    with tempfile.TemporaryDirectory() as tmp:
        path = args.out or Path(tmp) / "flight.csv"
        if not path.exists():
            fly(60.0, 10.0, path, perturb=PERTURB)
        run = prepare(path)
        settings = dataclasses.replace(Settings.from_config(run.cfg), workers_count=1)
        t0 = time.process_time()
        att = attribute(run.t_s, run.channels, run.cfg, settings, instruments=run.instruments,
                        hook_stations_b_ft=run.hook_stations_b_ft)
        rep = build_report(run, att)
    print(f"{'every start refined' if args.refine_every_start else 'refinement held per frame'}: {counts}, "
          f"{time.process_time() - t0:.1f} CPU-s, added {[e['name'] for e in rep['effects_added']]}, "
          f"worst baseline NRMS {max(b['nrms'] for b in rep['baseline'].values()):.4f}")


if __name__ == "__main__":
    main()
