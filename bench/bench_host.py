"""Benchmark: one coupled step (SlungLoad.step + fdm.run) beside one bare JSBSim step of the same CH-47 host,
measured side by side in one run (interleaved blocks, best block of each), for n_sub = 1, 2, 4, 8; then the
sub-step convergence of a free coupled flight at 78 kt (the load swinging in its roll-yaw LCO).

    .venv/bin/python bench/bench_host.py [--steps 1000] [--repeat 5] [--duration 20]

Bare step: the trimmed aircraft on its autopilot with constant hook forces (what the hooks carry in trim).
Target: coupled <= 3x bare, with halving the sub-step changing the result by < 0.1 %.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.host.flight import FlightLoop, fly_with_load
from conex_jsb.load.model import OUTPUT_NAMES

AIRSPEED_KT = 78.0
N_SUBS = (1, 2, 4, 8)


def _time_block(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def step_cost(steps: int, repeat: int) -> dict:
    cfg = load_config("conex-2k")
    bare_fdm, _, _ = fly_with_load(AIRSPEED_KT, cfg=cfg)        # hooks keep the trim forces written at attach
    coupled = {n: fly_with_load(AIRSPEED_KT, cfg=cfg, n_sub=n) for n in N_SUBS}
    for n, (fdm, _, sl) in coupled.items():                      # JIT compile / cache load: excluded
        sl.step()
        fdm.run()
    bare_fdm.run()
    best = {"bare": math.inf, **{n: math.inf for n in N_SUBS}}
    for _ in range(repeat):
        best["bare"] = min(best["bare"], _time_block(bare_fdm.run, steps))
        for n, (fdm, _, sl) in coupled.items():
            # the bare coupled step, not FlightLoop.run: its per-step callback and controller checks would be timed
            def one(fdm=fdm, sl=sl):
                sl.step()
                fdm.run()
            best[n] = min(best[n], _time_block(one, steps))
    return best


CHANNELS = ("tau_fwd_g", "tau_rear_g", "psi_rad", "phi_rad", "theta_fwd_rad", "phi_fwd_rad")


def free_flight(n_sub: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The coupled flight (FlightLoop, open loop) from a 3 deg yaw perturbation: the load's CHANNELS and the
    aircraft's phi_rad after each step."""
    fdm, _, sl = fly_with_load(AIRSPEED_KT, n_sub=n_sub)
    sl.perturb({"psi_rad": math.radians(3.0)})
    steps = int(round(duration_s / fdm.dt_s))
    rec, ac = np.empty((steps, len(CHANNELS))), np.empty(steps)

    def record(k: int) -> None:
        if k > 0:
            o = sl.outputs()
            rec[k - 1] = [o[c] for c in CHANNELS]
            ac[k - 1] = fdm.get("phi_rad")
    stopped = FlightLoop(fdm, sl, sl.cfg).run(steps, record)
    if stopped is not None:
        raise stopped.error
    return rec, ac


def convergence(duration_s: float) -> dict:
    """Free coupled flight from a 3 deg yaw perturbation; each n_sub against twice as many sub-steps."""
    runs = {n: free_flight(n, duration_s) for n in N_SUBS + (16,)}
    out = {}
    for n in N_SUBS:
        a, b = runs[n][0], runs[2 * n if 2 * n in runs else 16][0]
        scale = np.maximum(np.abs(b).max(axis=0), 1e-12)
        rel = np.abs(a - b).max(axis=0) / scale
        ac_rel = np.abs(runs[n][1] - runs[2 * n if 2 * n in runs else 16][1]).max() / \
            max(np.abs(runs[16][1]).max(), 1e-12)
        out[n] = ({c: float(r) for c, r in zip(CHANNELS, rel)}, float(ac_rel))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1000, help="steps per timed block")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved blocks; the best of each is kept")
    ap.add_argument("--duration", type=float, default=20.0, help="s of free flight for the convergence check")
    a = ap.parse_args()
    best = step_cost(a.steps, a.repeat)
    bare = best["bare"]
    print(f"CH-47 host, 2K CONEX, {AIRSPEED_KT:g} kt, JSBSim dt = 1/120 s; best of {a.repeat} interleaved blocks "
          f"of {a.steps} steps")
    print(f"  bare JSBSim step (fdm.run)              : {1e6 * bare:8.1f} us")
    for n in N_SUBS:
        print(f"  coupled step, n_sub = {n} (h = {1000 / 120 / n:5.3f} ms) : {1e6 * best[n]:8.1f} us  -> "
              f"{best[n] / bare:5.2f}x bare")
    print(f"  the coupling's share at n_sub = 1       : {1e6 * (best[1] - bare):8.1f} us (coupled - bare)")
    print(f"\nsub-step convergence, free flight {a.duration:g} s from psi + 3 deg: max |x(n) - x(2n)| / max |x|")
    conv = convergence(a.duration)
    for n, (rel, ac_rel) in conv.items():
        worst = max(rel, key=rel.get)
        print(f"  n_sub {n} vs {2 * n}: worst {worst} {100 * rel[worst]:.4f} %  (" + ", ".join(
            f"{c} {100 * v:.4f} %" for c, v in rel.items()) + f"; aircraft phi {100 * ac_rel:.4f} %)")
    ok_n = [n for n, (rel, _) in conv.items() if max(rel.values()) < 1e-3]
    if ok_n:
        n = ok_n[0]
        print(f"\n  smallest n_sub meeting < 0.1 %: {n}; its step costs {best[n] / bare:.2f}x bare "
              f"(target <= 3x: {'met' if best[n] / bare <= 3.0 else 'NOT met'})")
    else:
        print("\n  no n_sub of", N_SUBS, "meets < 0.1 %")


if __name__ == "__main__":
    main()
