#!/usr/bin/env python3
"""Simulate a tunnel run and stream it (MAVLink and/or MCAP) while it runs,
chunk by chunk, paced to a multiple of real time. A stand-in for
`conex-jsb tunnel ... --mavlink URL --mcap FILE` until the CLI carries the flags.

    python harness/stream_run.py --duration 30 --airspeed 60 --mavlink udpout:127.0.0.1:14550 --realtime 1
"""
import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    from conex_jsb.config import load_config
    from conex_jsb.sim.inputs import AirspeedSchedule, HookInput
    from conex_jsb.sim.run import simulate_tunnel
    from conex_jsb.telemetry.cli import TelemetryError, add_telemetry_args, telemetry_session
    from conex_jsb.units import kt_to_fps

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--load", default="conex-2k")
    ap.add_argument("--airspeed", type=float, default=60.0, help="kt")
    ap.add_argument("--duration", type=float, default=30.0, help="s of simulation")
    ap.add_argument("--input", default="doublet")
    ap.add_argument("--chunk", type=float, default=1.0, help="s of simulation per chunk streamed")
    add_telemetry_args(ap)
    args = ap.parse_args(argv)
    cfg = load_config(args.load)
    sched = AirspeedSchedule(kt_to_fps(args.airspeed), None, 0.0, args.duration)
    simulate_tunnel(cfg, sched, 2 * cfg.sim.dt_s)         # compile (or load) the kernel before streaming
    import time

    t_open = time.monotonic()
    hook = HookInput(kind=args.input, **cfg.section("inputs"))
    meta = {"config": cfg.to_dict(), "load_name": cfg.load_name, "mode": "tunnel"}
    try:
        with telemetry_session(args, cfg, meta) as tel:
            if tel is None:
                print("no telemetry option given (--mavlink, --mcap)", file=sys.stderr)
                return 2
            x0, t = None, 0.0
            while t < args.duration - 1e-9:
                span = min(args.chunk, args.duration - t)
                shifted = lambda ts, h=hook, t0=t: h(np.asarray(ts) + t0)  # noqa: E731
                r = simulate_tunnel(cfg, sched, span, hook_input=shifted, x0=x0)
                keep = slice(1, None) if x0 is not None else slice(None)   # the first row repeats the last
                tel.chunk(r.t_s[keep] + t, r.outputs[keep])
                x0 = r.states[-1]
                t += span
            n = tel.samples_written
    except TelemetryError as exc:
        print(f"stream_run: {exc}", file=sys.stderr)
        return 2
    print(f"streamed {n} samples in {time.monotonic() - t_open:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
