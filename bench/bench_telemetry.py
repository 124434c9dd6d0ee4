"""Benchmark: the telemetry's cost. The same 2K tunnel run at 78 kt, fed to
the telemetry the way ``conex-jsb tunnel`` does it (``simulate_tunnel(...,
on_rows=feeder.chunk)``: a chunk of rows every 0.5 s of simulation), with the
telemetry off, MAVLink 50 Hz only, MCAP only, and both, measured side by side
in one run (interleaved, best of --repeat), for each --durations. Each time is
end to end: opening the outputs, the run, and closing them (the MCAP file's
final chunk, index and footer; the MAVLink sender stopped).

    .venv/bin/python bench/bench_telemetry.py [--durations 60 600] [--repeat 3] [--rates]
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

DISCARD = "udpout:127.0.0.1:9"          # nobody listens: the sends still happen


def run(cfg, duration_s: float, sinks) -> tuple[float, int]:
    t0 = time.perf_counter()
    feeder = Feeder(sinks) if sinks else None
    if feeder:
        feeder.open({"config": cfg.to_dict()})
    sched = AirspeedSchedule(kt_to_fps(78.0), None, 0.0, duration_s)
    r = simulate_tunnel(cfg, sched, duration_s, on_rows=feeder.chunk if feeder else None)
    if feeder:
        feeder.close()
        assert not feeder.errors, feeder.errors
    return time.perf_counter() - t0, len(r.t_s)


def cases(with_rates: bool) -> dict:
    mav = load_settings().mavlink                      # 50 Hz, wall-clock throttled (the default)
    mav_unthrottled = load_settings(overrides={"mavlink": {"throttle_wall_clock": False}}).mavlink
    c = {
        "off": lambda d: [],
        "MAVLink 50 Hz only": lambda d: [MavlinkSink(DISCARD, mav)],
        "MCAP only (every sample)": lambda d: [McapSink(d / "a.mcap")],
        "MAVLink 50 Hz + MCAP (the target)": lambda d: [MavlinkSink(DISCARD, mav), McapSink(d / "b.mcap")],
    }
    if with_rates:
        c["MAVLink 50 Hz of sim time, unthrottled"] = lambda d: [MavlinkSink(DISCARD, mav_unthrottled)]
        for hz in (50.0, 20.0, 10.0):
            st = load_settings(overrides={"mcap": {"rate_hz": hz}}).mcap
            c[f"MCAP only, rate_hz = {hz:g}"] = lambda d, st=st, hz=hz: [McapSink(d / f"r{hz:g}.mcap", st)]
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rates", action="store_true", help="also MAVLink unthrottled and MCAP at 50/20/10 Hz")
    args = ap.parse_args()
    cfg = load_config("conex-2k")
    run(cfg, 2.0, [])                                   # compile / warm caches
    with tempfile.TemporaryDirectory() as tmp:
        run(cfg, 2.0, cases(False)["MAVLink 50 Hz + MCAP (the target)"](Path(tmp)))
    verdicts = []
    for duration in args.durations:
        cs = cases(args.rates)
        best = {k: float("inf") for k in cs}
        n = 0
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.repeat):
                for name, make in cs.items():
                    dt, n = run(cfg, duration, make(Path(tmp)))
                    best[name] = min(best[name], dt)
        base = best["off"]
        print(f"{duration:g} s of simulation, {n} samples at 100 Hz, best of {args.repeat}, end to end")
        print(f"  {'case':40s} {'wall s':>8s} {'vs off':>7s} {'us/sample':>10s} {'x real time':>12s}")
        for name, dt in best.items():
            print(f"  {name:40s} {dt:8.3f} {dt / base:7.3f} {(dt - base) / n * 1e6:10.1f} {duration / dt:12.0f}")
        ratio = best["MAVLink 50 Hz + MCAP (the target)"] / base
        verdicts.append(f"{duration:g} s: {ratio:.3f} ({'met' if ratio <= 1.10 else 'missed'})")
    print("target: MAVLink 50 Hz + MCAP on / off <= 1.10; measured " + "; ".join(verdicts))


if __name__ == "__main__":
    main()
