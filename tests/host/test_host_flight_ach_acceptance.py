"""Acceptance of the flight ACH schedule (designed on the coupled aircraft + load) in the full-aircraft loop:
real JSBSim CH-47 on its autopilot, the core's load, the sweep's own flight and LCO measure (host.sweep.fly_one).

Each speed flies 60 s from a 2 deg load-yaw perturbation: the open loop's LCO grows over it; with the ACH it
switches on at 15 s into the swinging load and is measured, as the open loop, over the last 15 s (30 s after
switch-on: the switch-on transient into a developed LCO takes ~20-25 s to settle at 80 kt, measured).
~50-70 s for the four speeds (8 flights)."""

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.control.schedule import flight_schedule_settings
from conex_jsb.host.sweep import fly_one
from conex_jsb.control.settings import ControllerSet

DURATION_S, WINDOW_S, ACH_ON_S = 60.0, 15.0, 15.0
RATIO, FLOOR_DEG = 0.20, 1.0     # the requirement: psi LCO <= 20 % of the open loop's, or below 1 deg


class _Rows:
    """Collects the flight's 20 Hz telemetry rows (fly_one writes them to ``.sink``)."""

    def __init__(self):
        self.rows = []
        self.sink = self

    def write(self, sample):
        self.rows.append(dict(sample))


@pytest.mark.parametrize("airspeed_kt", [40.0, 60.0, 80.0, 100.0])
def test_flight_schedule_removes_the_lco_in_the_full_aircraft_loop(airspeed_kt):
    cfg = load_config("conex-2k")
    ach = flight_schedule_settings(cfg, on_s=ACH_ON_S)
    open_loop = fly_one(airspeed_kt, DURATION_S, cfg, None, WINDOW_S)
    rows = _Rows()
    closed = fly_one(airspeed_kt, DURATION_S, cfg, ControllerSet(ach=ach), WINDOW_S, telemetry=rows)
    assert open_loop.ok and closed.ok
    t = np.array([r["t_s"] for r in rows.rows])
    y = np.array([r["y_hook_fwd_ft"] for r in rows.rows])
    rate = np.max(np.abs(np.diff(y) / np.diff(t)))
    travel = np.max(np.abs(y))
    print(f"{airspeed_kt:g} kt: psi LCO open loop {open_loop.psi_amp_deg:.3f} deg, ACH {closed.psi_amp_deg:.3f} deg "
          f"({closed.psi_amp_deg / open_loop.psi_amp_deg:.1%}); load phi {open_loop.phi_amp_deg:.3f} -> "
          f"{closed.phi_amp_deg:.3f} deg; aircraft phi {open_loop.aircraft_phi_amp_deg:.4f} -> "
          f"{closed.aircraft_phi_amp_deg:.4f} deg, psi {open_loop.aircraft_psi_amp_deg:.4f} -> "
          f"{closed.aircraft_psi_amp_deg:.4f} deg; hook travel {travel:.3f} of {ach.base.travel_limit_ft:g} ft, "
          f"rate {rate:.3f} of {ach.base.rate_limit_ft_s:g} ft/s")
    # the open loop really oscillates (else the comparison shows nothing)
    assert open_loop.psi_amp_deg > 0.5
    assert closed.psi_amp_deg <= RATIO * open_loop.psi_amp_deg or closed.psi_amp_deg < FLOOR_DEG
    # the hook stays inside the actuator's limits (a limited command is clipped: it must not sit on them)
    assert travel < ach.base.travel_limit_ft and rate < ach.base.rate_limit_ft_s
    # the aircraft is not shaken harder than in the open loop
    assert closed.aircraft_phi_amp_deg <= open_loop.aircraft_phi_amp_deg + 0.01
