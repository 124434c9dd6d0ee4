"""Hang the 2K CONEX under an aircraft shipped inside the ``jsbsim`` PyPI package (default: the 737 with the 4K CONEX).

    .venv/bin/python examples/attach_to_shipped_aircraft.py [--aircraft 737] [--airspeed 140] [--flaps 1]
        [--duration 20] [--load conex-4k]

The plugin needs only two BODY-frame ``<external_reactions>`` forces on the aircraft. The shipped files
stay in site-packages: conex_jsb.host.shipped writes a wrapper aircraft folder in a temporary directory
(the shipped XML plus two hook forces, links to the rest) and points JSBSim at the package's engine and
systems folders. The aircraft is trimmed by JSBSim's own trim with the load's equilibrium hook forces
applied (iterated: trim -> load equilibrium under the trimmed hooks -> trim), then flown open loop.
At 140 kt (the 737's slowest trim, full flaps) the CONEX is past its rear-cable slack speed: it hangs
56 deg aft and swings into a large limit cycle within ~10 s, as the paper's load does above 104 kt.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from conex_jsb.config import load_config  # noqa: E402
from conex_jsb.host.shipped import trimmed_with_load  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--aircraft", default="737", help="a jsbsim package aircraft (default 737)")
    ap.add_argument("--airspeed", type=float, default=140.0, help="calibrated airspeed, kt")
    ap.add_argument("--altitude", type=float, default=5000.0, help="ft")
    ap.add_argument("--duration", type=float, default=20.0, help="s")
    ap.add_argument("--load", default="conex-4k", help="load preset (the 4K CONEX hangs steadier at 140 kt)")
    ap.add_argument("--flaps", type=float, default=1.0,
                    help="flap command, 0..1 (the 737 trims at 140 kt with full flaps)")
    a = ap.parse_args(argv)
    cfg = load_config(a.load)
    with tempfile.TemporaryDirectory() as tmp:
        fdm, load = trimmed_with_load(a.aircraft, Path(tmp), a.airspeed, a.altitude, cfg, a.flaps)
        load.perturb({"psi_rad": math.radians(3.0)})
        print(f"{a.aircraft}: trimmed at {fdm.get('vtrue_kt'):.1f} kt true, pitch "
              f"{math.degrees(fdm.get('theta_rad')):.2f} deg, weight {fdm.get('weight_lb'):.0f} lb; "
              f"load {cfg.load.weight_lb:.0f} lb")
        for k in range(int(round(a.duration / fdm.dt_s)) + 1):
            if k % int(round(2.0 / fdm.dt_s)) == 0:
                o = load.outputs()
                print(f"  t {load.time_s:5.1f} s  tau_fwd {o['tau_fwd_g']:.3f} g  tau_rear {o['tau_rear_g']:.3f} g  "
                      f"theta_fwd {math.degrees(o['theta_fwd_rad']):5.1f} deg  load psi "
                      f"{math.degrees(o['psi_rad']):6.2f} deg  aircraft: {fdm.get('vtrue_kt'):.1f} kt, "
                      f"{fdm.get('h_sl_ft'):.0f} ft, pitch {math.degrees(fdm.get('theta_rad')):.2f} deg")
            load.step()
            fdm.run()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
