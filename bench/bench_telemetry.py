"""Benchmark: the telemetry's cost. The same 2K tunnel run at 78 kt, simulated
in 1 s chunks and fed chunk by chunk, with telemetry off, and with MAVLink
(50 Hz load messages) plus MCAP on, measured side by side in one run
(interleaved, best of --repeat).

    .venv/bin/python bench/bench_telemetry.py [--duration 60] [--repeat 3]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.telemetry.feed import Feeder
from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.settings import load_settings
from conex_jsb.units import kt_to_fps


def run(cfg, duration_s: float, sinks) -> tuple[float, int]:
    feeder = Feeder(sinks)
    t0 = time.perf_counter()
    feeder.open({"config": cfg.to_dict()})
    sched = AirspeedSchedule(kt_to_fps(78.0), None, 0.0, duration_s)
    x0, t = None, 0.0
    while t < duration_s - 1e-9:
        r = simulate_tunnel(cfg, sched, 1.0, x0=x0)
        keep = slice(1, None) if x0 is not None else slice(None)
        feeder.chunk(r.t_s[keep] + t, r.outputs[keep])
        x0, t = r.states[-1], t + 1.0
    feeder.close()
    return time.perf_counter() - t0, feeder.samples_written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config("conex-2k")
    run(cfg, 2.0, [])                                   # compile / warm caches
    throttled = load_settings().mavlink
    unthrottled = load_settings(overrides={"mavlink": {"throttle_wall_clock": False}}).mavlink
    cases = {
        "off": lambda d: [],
        "mavlink 50 Hz (wall-throttled) + mcap": lambda d: [MavlinkSink("udpout:127.0.0.1:9", throttled),
                                                           McapSink(d / "a.mcap")],
        "mavlink 50 Hz of sim time (unthrottled)": lambda d: [MavlinkSink("udpout:127.0.0.1:9", unthrottled)],
        "mcap only": lambda d: [McapSink(d / "b.mcap")],
    }
    best = {k: float("inf") for k in cases}
    n = 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for name, make in cases.items():
                dt, n = run(cfg, args.duration, make(Path(tmp)))
                best[name] = min(best[name], dt)
    base = best["off"]
    print(f"{args.duration:g} s of simulation, {n} samples at 100 Hz, best of {args.repeat}")
    for name, dt in best.items():
        print(f"  {name:42s} {dt:7.3f} s  x{dt / base:6.2f}  {(dt - base) / n * 1e6:7.1f} us/sample over off"
              f"  real-time factor {args.duration / dt:7.1f}")
    print(f"target: on / off <= 1.10; measured {best['mavlink 50 Hz (wall-throttled) + mcap'] / base:.2f}")


if __name__ == "__main__":
    main()
