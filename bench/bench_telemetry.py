"""Benchmark: the telemetry's cost. The same 2K tunnel run at 78 kt, fed to
the telemetry the way ``conex-jsb tunnel`` does it (``simulate_tunnel(...,
on_rows=feeder.chunk)``: a chunk of rows every 5 s of simulation), with the
telemetry off, MAVLink 50 Hz only, MCAP only, and both, measured side by side
in one run (interleaved, best of --repeat), for each --durations. The four
main cases open the telemetry exactly as ``conex-jsb tunnel`` does
(``telemetry_session``: its defaults, the writer thread). Each time is end to end:
opening the outputs (starting the writer thread), the run, and closing them (the writer's last chunks, the MCAP
file's index and footer, the MAVLink sender stopped, the writer ended). The load average before and after
each table says how busy the machine was (the writer needs the second core).

    .venv/bin/python bench/bench_telemetry.py [--durations 60 600] [--repeat 3] [--rates]
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
import time
from pathlib import Path

from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.telemetry.cli import telemetry_session
from conex_jsb.telemetry.feed import Feeder
from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.settings import load_settings
from conex_jsb.units import kt_to_fps

DISCARD = "udpout:127.0.0.1:9"          # nobody listens: the sends still happen


def run(cfg, duration_s: float, make) -> tuple[float, int, float]:
    """``make()`` gives the telemetry session (a context manager yielding a
    Feeder or None); timed from before it opens to after it closed. Also the
    writer thread's CPU time (NaN without one)."""
    sched = AirspeedSchedule(kt_to_fps(78.0), None, 0.0, duration_s)
    t0 = time.perf_counter()
    with make() as feeder:
        r = simulate_tunnel(cfg, sched, duration_s, on_rows=feeder.chunk if feeder else None)
    dt = time.perf_counter() - t0
    if feeder:
        assert not feeder.errors, feeder.errors
    cpu = getattr(feeder.sink, "cpu_s", None) if feeder else None
    return dt, len(r.t_s), float("nan") if cpu is None else cpu


def session(cfg, mavlink: str | None = None, mcap: Path | None = None):
    """What ``conex-jsb tunnel [--mavlink URL] [--mcap FILE]`` opens (telemetry.cli.telemetry_session)."""
    args = argparse.Namespace(mavlink=mavlink, mcap=str(mcap) if mcap else None, realtime=None,
                              mavlink_signing_key=None)
    return lambda: telemetry_session(args, cfg, {"config": cfg.to_dict()})


@contextlib.contextmanager
def feeding(sinks):
    feeder = Feeder(sinks)
    feeder.open({})
    try:
        yield feeder
    finally:
        feeder.close()


TARGET = "MAVLink 50 Hz + MCAP (the target)"


def cases(cfg, with_rates: bool) -> dict:
    """name -> (tmp dir -> session factory). The first four are ``conex-jsb
    tunnel`` with its defaults (the writer thread)."""
    c = {
        "off": lambda d: session(cfg),
        "MAVLink 50 Hz only": lambda d: session(cfg, mavlink=DISCARD),
        "MCAP only (every sample)": lambda d: session(cfg, mcap=d / "a.mcap"),
        TARGET: lambda d: session(cfg, mavlink=DISCARD, mcap=d / "b.mcap"),
    }
    if with_rates:
        mav_unthrottled = load_settings(overrides={"mavlink": {"throttle_wall_clock": False}}).mavlink
        c["MAVLink 50 Hz of sim time, unthrottled"] = lambda d: lambda: feeding(
            [MavlinkSink(DISCARD, mav_unthrottled)])
        for hz in (50.0, 20.0, 10.0):
            st = load_settings(overrides={"mcap": {"rate_hz": hz}}).mcap
            c[f"MCAP only, rate_hz = {hz:g}"] = lambda d, st=st, hz=hz: lambda: feeding(
                [McapSink(d / f"r{hz:g}.mcap", st)])
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rates", action="store_true", help="also MAVLink unthrottled and MCAP at 50/20/10 Hz")
    args = ap.parse_args()
    cfg = load_config("conex-2k")
    with tempfile.TemporaryDirectory() as tmp:          # compile / warm caches
        for make in cases(cfg, args.rates).values():
            run(cfg, 2.0, make(Path(tmp)))
    verdicts = []
    for duration in args.durations:
        cs = cases(cfg, args.rates)
        best = {k: float("inf") for k in cs}
        cpu = {k: float("nan") for k in cs}
        ratios = []                                     # the target / off, repeat by repeat
        n = 0
        load0 = os.getloadavg()[0]
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.repeat):
                this = {}
                for name, make in cs.items():
                    dt, n, c = run(cfg, duration, make(Path(tmp)))
                    best[name] = min(best[name], dt)
                    cpu[name] = c if not cpu[name] <= c else cpu[name]
                    this[name] = dt
                ratios.append(this[TARGET] / this["off"])
        base = best["off"]
        print(f"{duration:g} s of simulation, {n} samples at 100 Hz, best of {args.repeat}, end to end "
              f"(load average {load0:.2f} -> {os.getloadavg()[0]:.2f})")
        print(f"  {'case':44s} {'wall s':>8s} {'vs off':>7s} {'us/sample':>10s} {'x real time':>12s}"
              f" {'writer CPU us/sample':>21s}")
        for name, dt in best.items():
            writer = "no writer" if math.isnan(cpu[name]) else f"{cpu[name] / n * 1e6:.1f}"
            print(f"  {name:44s} {dt:8.3f} {dt / base:7.3f} {(dt - base) / n * 1e6:10.1f} {duration / dt:12.0f}"
                  f" {writer:>21s}")
        ratio = best[TARGET] / base
        print(f"  target / off in each repeat: {', '.join(f'{r:.3f}' for r in ratios)}")
        verdicts.append(f"{duration:g} s: {ratio:.3f} ({'met' if ratio <= 1.15 else 'missed'})")
    print("target: MAVLink 50 Hz + MCAP on / off <= 1.15; measured " + "; ".join(verdicts))


if __name__ == "__main__":
    main()
