"""Benchmark: a flight in turbulence against the same flight in still air (target: at most 1.2x), measured side by
side in one run: ``fly``'s loop (the trim excluded: it is the same for both) at 60 kt from ``--perturb psi_deg=6
--perturb phi_deg=3``, still air against moderate Dryden turbulence (wind at 20 ft 30 kt, seed 1), interleaved,
CPU seconds, the best and the median of each.

Measured (docs/host.md, the air in flight), 60 s flights, 7 of each, load 10-11 on 2 cores, twice: still 0.82 s
best / 0.88 median, turbulence 0.87 / 0.96 (1.07x best, 1.09x median); still 0.94 / 1.06, turbulence 0.96 /
1.09 (1.03x, 1.03x).

    .venv/bin/python bench/bench_flight_air.py [--duration 60] [--repeat 7]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.host.flight_job import fly, prepare_flight
from conex_jsb.units import deg_to_rad

AIRSPEED_KT = 60.0
PERTURB = {"psi_rad": deg_to_rad(6.0), "phi_rad": deg_to_rad(3.0)}
TURBULENCE = {"air.turbulence": "dryden", "air.turbulence_wind_at_20ft_kt": 30.0, "air.turbulence_severity": 4,
              "air.seed": 1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="s of flight")
    ap.add_argument("--repeat", type=int, default=7, help="flights of each, interleaved")
    args = ap.parse_args()
    cfgs = {"still air": load_config(), "moderate Dryden turbulence": load_config(overrides=TURBULENCE)}
    cpu = {k: [] for k in cfgs}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            for j, (name, cfg) in enumerate(cfgs.items()):
                loop = prepare_flight(AIRSPEED_KT, cfg, perturb=PERTURB)
                t0 = time.process_time()
                fly(AIRSPEED_KT, args.duration, Path(tmp) / f"{i}-{j}.csv", cfg=cfg, perturb=PERTURB, loop=loop)
                cpu[name].append(time.process_time() - t0)
    for name, v in cpu.items():
        print(f"{name:28s} best {min(v):.3f} CPU-s, median {float(np.median(v)):.3f}")
    (still, turb) = cpu.values()
    print(f"turbulence / still: {min(turb) / min(still):.3f}x best, {np.median(turb) / np.median(still):.3f}x median")


if __name__ == "__main__":
    main()
