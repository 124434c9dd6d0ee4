"""Measurement: the tunnel's limit cycle under docs/model.md's two rulings on the unsteady yaw moment (Table 1's time base,
a bounded large-amplitude law), on the default 2K model. For each variant: the roll-yaw eigenvalue at 91 kt, its
onset airspeed (the linear model: the bounded laws equal eqs. 4-5 to first order), and the nonlinear tunnel runs
from psi + 2 deg (150 s, the last 30 s analysed) at 60, 80 and 100 kt: psi / phi amplitude, frequency and rear-cable
slack, or the time the load tumbled. One batch (conex_jsb.sim.batch) runs every variant and speed.

    PYTHONPATH=. .venv/bin/python bench/bench_yaw_laws.py                  # the variants below, 60/80/100 kt
    PYTHONPATH=. .venv/bin/python bench/bench_yaw_laws.py --speeds 80 --duration 100 --threads 2
    PYTHONPATH=. .venv/bin/python bench/bench_yaw_laws.py --fraction 0.7528 --only fitted --speeds 50,60,70,80,90,100
    PYTHONPATH=. .venv/bin/python bench/bench_yaw_laws.py --fraction 0.7528 --only fitted --load conex-4k --speeds 80,100
    PYTHONPATH=. .venv/bin/python bench/bench_yaw_laws.py --calibration docs/calibration-revised-model-scale.json \
        --config configs/unsteady-yaw-model-scale-seconds.toml --only fit --speeds 50,60,70,80,90,100
                                             # a joint fit's held-out picture (its spec: --spec)

With ``--calibration``, the variant is the spec's start with its fixed choices and the fitted values; on another
``--load`` (the 4K) only the aerodynamic and cable values are taken (the paper's comparison: the same aerodynamic and
cable values), the load's own inertia stays.

docs/calibration.md ("Measured") holds its output.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from conex_jsb.analysis.lco import lco_analysis
from conex_jsb.analysis.lco_speed import fitted_config
from conex_jsb.analysis.modes import find_mode, modes
from conex_jsb.analysis.sweep import modal_sweep, onset_airspeed_kt
from conex_jsb.config import load_config
from conex_jsb.load.linearize import linearize
from conex_jsb.sim.batch import BatchRun, run_batch
from conex_jsb.units import deg_to_rad, kt_to_fps

MODEL_SCALE = {"aero.unsteady_yaw.time_base": "model-scale"}
VARIANTS = {
    "default (full-scale, linear)": {},
    "model-scale, linear": MODEL_SCALE,
    **{f"model-scale, saturated {f:g}": {**MODEL_SCALE, "aero.unsteady_yaw.law": "saturated",
                                         "aero.unsteady_yaw.increment_max_fraction": f} for f in (0.1, 0.25, 0.5, 1.0)},
    **{f"model-scale, static-shape, saturated {f:g}": {**MODEL_SCALE, "aero.unsteady_yaw.law": "saturated",
                                                       "aero.unsteady_yaw.filter_input": "static-shape",
                                                       "aero.unsteady_yaw.increment_max_fraction": f}
       for f in (0.25, 1.0)},
}
CHANNELS = ("psi_rad", "theta_rad", "phi_rad", "T1_lb", "T2_lb", "T3_lb", "T4_lb")
ROLL_YAW = "roll-yaw coupled"


def linear_numbers(cfg) -> dict:
    m = find_mode(modes(linearize(cfg, 91.0)), ROLL_YAW)
    onset = onset_airspeed_kt(cfg, ROLL_YAW, modal_sweep(cfg, np.arange(20.0, 111.0, 5.0)))
    return {"roll_yaw_91kt": (m.real_rad_s, m.imag_rad_s), "onset_kt": onset}


def tunnel_numbers(cfgs: dict, speeds, duration_s: float, window_s: float, threads: int) -> dict:
    dt = next(iter(cfgs.values())).sim.dt_s
    n = int(round(duration_s / dt))
    keys, runs = [], []
    for name, cfg in cfgs.items():
        for v in speeds:
            keys.append((name, v))
            runs.append(BatchRun(cfg, np.full(n + 1, kt_to_fps(v)), np.zeros(n + 1), {"psi_rad": deg_to_rad(2.0)}))
    res = run_batch(runs, dt, duration_s, 10, CHANNELS, threads=threads)
    out = {}
    for j, key in enumerate(keys):
        if res.status[j] != 0:
            out[key] = {"verdict": res.errors[j]}
        elif np.isfinite(res.t_tumble_s[j]):
            out[key] = {"verdict": f"tumbled at t = {res.t_tumble_s[j]:.1f} s"}
        else:
            ch = {q.rpartition("_")[0]: res.outputs[j][:, i] for i, q in enumerate(CHANNELS)}
            lco = lco_analysis(res.t_s, ch, window_s)
            out[key] = {"psi": lco.amplitude_deg["psi"], "phi": lco.amplitude_deg["phi"],
                        "w": lco.lco_frequency_rad_s, "slack": lco.slack_fraction}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speeds", default="60,80,100", help="kt, comma-separated")
    ap.add_argument("--duration", type=float, default=150.0, help="s")
    ap.add_argument("--window", type=float, default=30.0, help="s")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--only", default=None, help="run only variants whose name contains this")
    ap.add_argument("--fraction", type=float, default=None,
                    help="add the variant 'model-scale, saturated F (fitted)' with increment_max_fraction F")
    ap.add_argument("--load", default="conex-2k", help="load preset")
    ap.add_argument("--calibration", default=None, help="add the variant 'joint fit': a calibrate --out JSON")
    ap.add_argument("--spec", default="configs/calibration-revised.toml", help="that calibration's spec")
    ap.add_argument("--config", default=None, help="the --config file that calibration was run with")
    args = ap.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    variants = dict(VARIANTS)
    if args.fraction is not None:
        variants[f"model-scale, saturated {args.fraction:g} (fitted)"] = {
            **MODEL_SCALE, "aero.unsteady_yaw.law": "saturated", "aero.unsteady_yaw.increment_max_fraction": args.fraction}
    cfgs = {k: load_config(args.load, overrides=v) for k, v in variants.items() if not args.only or args.only in k}
    if args.calibration is not None:
        cfgs["joint fit"] = fitted_config(args.spec, args.calibration, None if args.load == "conex-2k" else args.load,
                                          args.config)
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    tun = tunnel_numbers(cfgs, speeds, args.duration, args.window, args.threads)
    print(f"| variant | roll-yaw 91 kt | onset kt | " + " | ".join(f"{v:g} kt psi / phi deg (w rad/s, slack)"
                                                             for v in speeds) + " |")
    print("|---|---|---|" + "---|" * len(speeds))
    for name, cfg in cfgs.items():
        lin = linear_numbers(cfg)
        re, im = lin["roll_yaw_91kt"]
        cells = []
        for v in speeds:
            r = tun[(name, v)]
            cells.append(r["verdict"] if "verdict" in r else
                         f"{r['psi']:.1f} / {r['phi']:.1f} ({r['w']:.2f}, {100 * r['slack']:.0f} %)")
        onset = "-" if lin["onset_kt"] is None else f"{lin['onset_kt']:.1f}"
        print(f"| {name} | {re:.3f} +- {im:.2f}i | {onset} | " + " | ".join(cells) + " |")
    print(f"\n{args.load}: {len(cfgs) * len(speeds)} tunnel runs of {args.duration:g} s; {time.perf_counter() - t0:.0f} s wall, "
          f"load average {load0:.1f} -> {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
