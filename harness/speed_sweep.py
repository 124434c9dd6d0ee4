"""Full-aircraft speed sweep: trim the CH-47 host with the load at each speed, fly it, report.

    python harness/speed_sweep.py --speeds 0 40 80 120 150 --duration 20 --out sweep.csv
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path


def sweep(speeds_kt, duration_s: float, load: str = "conex-2k"):
    from conex_jsb.config import load_config
    from conex_jsb.host.flight import fly_with_load
    rows = []
    for i, v in enumerate(speeds_kt):
        fdm, res, sl = fly_with_load(float(v), cfg=load_config(load))
        tau_f, tau_r, phi = [], [], []
        for _ in range(int(duration_s / fdm.dt_s)):
            sl.step()
            fdm.run()
            o = sl.outputs()
            tau_f.append(o["tau_fwd_g"]); tau_r.append(o["tau_rear_g"]); phi.append(math.degrees(o["phi_rad"]))
        rows.append({"airspeed_kt": v, "theta_trim_deg": res.theta_deg, **res.controls_deg,
                     "long_cyclic_deg": res.long_cyclic_deg, "tau_fwd_g": tau_f[-1], "tau_rear_g": tau_r[-1],
                     "min_tau_rear_g": min(tau_r), "load_roll_amp_deg": (max(phi) - min(phi)) / 2})
        print(f"[{'#' * (i + 1)}{'.' * (len(speeds_kt) - i - 1)}] {v:6.1f} kt  theta {res.theta_deg:6.2f} deg  "
              f"tau_fwd {tau_f[-1]:.3f} g  tau_rear {tau_r[-1]:.3f} g", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--speeds", type=float, nargs="+", default=[0, 30, 60, 90, 120, 150])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--load", default="conex-2k")
    ap.add_argument("--out", type=Path, default=Path("sweep.csv"))
    a = ap.parse_args(argv)
    rows = sweep(a.speeds, a.duration, a.load)
    with a.out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader(); w.writerows(rows)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
