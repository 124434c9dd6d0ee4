"""Benchmark: tunnel runs per second on one core, the batch path beside the one-by-one path, side by side
in one run (interleaved, best of ``--repeat``), and how far apart their trajectories are.

    .venv/bin/python bench/bench_batch.py [--runs 16] [--duration 60] [--repeat 2]

Both paths run the same cases (2K/4K CONEX, 12-20 ft sling, 40-130 kt, psi + 3 deg) from the same static
equilibrium through the same stepping loop: ``run_batch`` (all runs at once, the run on the last axis of every
array, 20 Hz records of the metric channels) against ``simulate_tunnel`` per run (a batch of one, every output at
20 Hz). Their trajectories agree bit for bit. Where batching pays: the derivative's stages of plain arithmetic
run over the runs in SIMD registers, the Python per call is shared; the stages with library calls (sin, cos,
asin, atan2; numba has no vector versions without Intel's SVML) and the cable table's scan run one run after
the other. bench/bench_study.py measures the rates per core by batch size, with and without the vectorisers.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from conex_jsb.config import load_config
from conex_jsb.load.model import OUTPUT_NAMES
from conex_jsb.sim.batch import BatchRun, run_batch
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps

CHANNELS = ("psi_rad", "phi_rad", "tau_fwd_g", "tau_rear_g", "T1_lb", "T2_lb")


def _cases(n: int):
    rng = np.random.default_rng(5)
    out = []
    for _ in range(n):
        cfg = load_config(str(rng.choice(["conex-2k", "conex-4k"])),
                          overrides={"rig.cable_length_ft": float(rng.choice([12.0, 16.0, 20.0])),
                                     "sim.sample_rate_hz": 20.0})
        out.append((cfg, kt_to_fps(float(rng.uniform(40.0, 130.0)))))
    return out


def one_by_one(cases, duration_s):
    idx = [OUTPUT_NAMES.index(c) for c in CHANNELS]
    recs = []
    for cfg, v in cases:
        recs.append(simulate_tunnel(cfg, AirspeedSchedule(v), duration_s, perturb={"psi_rad": 0.05236}).outputs[:, idx])
    return recs


def batch(cases, duration_s):
    dt = cases[0][0].sim.dt_s
    n = int(round(duration_s / dt))
    record_every = int(round(1.0 / (20.0 * dt)))
    runs = [BatchRun(cfg, np.full(n + 1, v), np.zeros(n + 1), {"psi_rad": 0.05236}) for cfg, v in cases]
    return run_batch(runs, dt, duration_s, record_every, CHANNELS, threads=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    numba.set_num_threads(1)
    cases = _cases(a.runs)
    one_by_one(cases[:1], 1.0)           # JIT compile / cache load: excluded
    batch(cases[:1], 1.0)
    t_one = t_batch = c_one = c_batch = float("inf")
    for _ in range(a.repeat):            # interleaved: the machine may be shared
        t0, c0 = time.perf_counter(), time.process_time()
        ref = one_by_one(cases, a.duration)
        t_one, c_one = min(t_one, time.perf_counter() - t0), min(c_one, time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        res = batch(cases, a.duration)
        t_batch, c_batch = min(t_batch, time.perf_counter() - t0), min(c_batch, time.process_time() - c0)
    ok = [i for i in range(a.runs) if res.status[i] == 0]
    dev = max((float(np.max(np.abs(res.outputs[i] - ref[i]) / np.maximum(1.0, np.abs(ref[i])))) for i in ok),
              default=float("nan"))
    print(f"{a.runs} tunnel runs of {a.duration:g} s, one core, best of {a.repeat} interleaved; {len(ok)} ok")
    print(f"  one by one (simulate_tunnel) : {t_one:7.2f} s -> {a.runs / t_one:7.2f} runs/s")
    print(f"  batch (run_batch)            : {t_batch:7.2f} s -> {a.runs / t_batch:7.2f} runs/s")
    print(f"  ratio batch / one-by-one     : {t_one / t_batch:7.2f}x wall, {c_one / c_batch:.2f}x CPU time "
          f"({c_one:.2f} s / {c_batch:.2f} s; goal >= 3x: {'met' if t_one / t_batch >= 3.0 else 'NOT met'})")
    print(f"  worst trajectory difference  : {dev:.2e} (|a - b| / max(1, |b|), {len(CHANNELS)} channels, 20 Hz)")


if __name__ == "__main__":
    main()
