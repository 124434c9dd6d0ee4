"""The ``conex-jsb fly`` subcommand (registered by conex_jsb/cli.py through :func:`add_fly_parser`)."""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path


def fly(airspeed_kt: float, duration_s: float, out: Path, load: str = "conex-2k", n_sub: int = 4) -> Path:
    """Fly the CH-47 host trimmed at ``airspeed_kt`` with the load attached, autopilot on; write a CSV."""
    from conex_jsb.config import load_config
    from conex_jsb.host.flight import fly_with_load

    if not (0.0 <= airspeed_kt <= 150.0):
        raise ValueError(f"--airspeed = {airspeed_kt} kt is out of range; allowed: 0 .. 150 kt")
    if not (0.0 < duration_s <= 3600.0):
        raise ValueError(f"--duration = {duration_s} s is out of range; allowed: 0 < duration <= 3600 s")
    fdm, _, sl = fly_with_load(airspeed_kt, cfg=load_config(load), n_sub=n_sub)
    n = int(round(duration_s / fdm.dt_s))
    every = max(1, int(round(0.05 / fdm.dt_s)))
    out = Path(out)
    with out.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "airspeed_kt", "altitude_ft", "theta_ac_deg", "phi_ac_deg", "psi_ac_deg",
                    "phi_deg", "theta_deg", "psi_deg", "tau_fwd_g", "tau_rear_g", "T1_lb", "T2_lb", "T3_lb",
                    "T4_lb", "y_hook_fwd_ft"])
        for k in range(n + 1):
            if k % every == 0:
                o = sl.outputs()
                w.writerow([f"{fdm.get('sim_time_s'):.4f}", f"{fdm.get('vtrue_kt'):.4f}", f"{fdm.get('h_sl_ft'):.3f}",
                            *(f"{math.degrees(fdm.get(a)):.4f}" for a in ("theta_rad", "phi_rad", "psi_rad")),
                            *(f"{math.degrees(o[a]):.4f}" for a in ("phi_rad", "theta_rad", "psi_rad")),
                            f"{o['tau_fwd_g']:.5f}", f"{o['tau_rear_g']:.5f}",
                            *(f"{v:.3f}" for v in o.tension_lb), f"{o['y_hook_fwd_ft']:.4f}"])
            if k < n:
                sl.step()
                fdm.run()
    return out


def _run(args: argparse.Namespace) -> int:
    if args.ach is not None or args.cable_length_control:
        raise SystemExit("fly: --ach and --cable-length-control need the controller blocks, not wired yet")
    path = fly(args.airspeed, args.duration, args.out, args.load, args.n_sub)
    print(f"wrote {path}")
    return 0


def add_fly_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``fly`` on an argparse subparsers object; the handler is ``args.func(args)``."""
    p = subparsers.add_parser("fly", help="fly the CH-47 host with the slung load (JSBSim)")
    p.add_argument("--airspeed", type=float, default=80.0, help="trim true airspeed, kt (0..150)")
    p.add_argument("--duration", type=float, default=60.0, help="flight time, s")
    p.add_argument("--out", type=Path, default=Path("fly.csv"), help="output CSV")
    p.add_argument("--load", default="conex-2k", help="load preset: conex-2k | conex-4k")
    p.add_argument("--n-sub", type=int, default=4, help="load sub-steps per JSBSim step")
    p.add_argument("--ach", default=None, help="ACH controller (not yet wired)")
    p.add_argument("--cable-length-control", action="store_true", help="cable-length controller (not yet wired)")
    p.set_defaults(func=_run)
    return p
