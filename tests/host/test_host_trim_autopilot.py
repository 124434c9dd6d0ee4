"""Trim of the CH-47 host hover..150 kt (residuals < 1e-3 g, 1e-3 rad/s^2) and the JSBSim autopilot."""

import math

import numpy as np
import pytest

from conex_jsb.host.flight import trimmed_fdm
from conex_jsb.host.properties import Fdm
from conex_jsb.host.trim import trim


@pytest.fixture(scope="module")
def fdm():
    return Fdm.load()


@pytest.mark.parametrize("airspeed_kt", [0.0, 40.0, 80.0, 120.0, 150.0])
def test_trim_residuals(fdm, airspeed_kt):
    r = trim(fdm, airspeed_kt)
    assert r.max_residual_g < 1e-3 and r.max_residual_radps2 < 1e-3
    # the trimmed state really is at rest: JSBSim's own accelerations, re-evaluated independently
    fdm.run_ic()
    a = fdm.accelerations()
    assert np.max(np.abs(a[:3])) / 32.174 < 1e-3 and np.max(np.abs(a[3:])) < 1e-3
    assert abs(fdm.get("vtrue_kt") - airspeed_kt) < 1e-6
    # the rotors carry the weight
    assert 0.95 < (fdm.get("thrust_fwd_lb") + fdm.get("thrust_aft_lb")) / fdm.get("weight_lb") < 1.1


def test_hover_attitude_near_public_value(fdm):
    r = trim(fdm, 0.0)
    assert abs(r.theta_deg - 4.3) < 0.5   # hover_pitch_deg (public), reached through the cyclic schedule


def test_trim_with_hook_force_and_climb(fdm):
    F_e = np.array([[-500.0, 100.0, 1500.0], [-100.0, 0.0, 900.0]])
    free = trim(fdm, 100.0)
    r = trim(fdm, 100.0, gamma_deg=3.0, heading_deg=30.0, hook_force_e_lb=F_e)
    assert r.max_residual_g < 1e-3 and r.max_residual_radps2 < 1e-3
    assert r.controls_deg["trim_collective_deg"] > free.controls_deg["trim_collective_deg"]  # more lift needed
    assert abs(math.degrees(fdm.get("gamma_rad")) - 3.0) < 1e-6


def test_trim_rejects_bad_input(fdm):
    with pytest.raises(ValueError, match=r"'airspeed_kt' = 250.0 is out of range; allowed: \[0, 190\] \(kt, the bare host's trim envelope\)"):
        trim(fdm, 250.0)
    with pytest.raises(ValueError, match=r"'gamma_deg' = nan must be a finite number; allowed: \[-20, 20\] \(deg\)"):
        trim(fdm, 50.0, gamma_deg=float("nan"))
    with pytest.raises(ValueError, match="hook_force_e_lb"):
        trim(fdm, 50.0, hook_force_e_lb=np.zeros(3))


@pytest.mark.parametrize("airspeed_kt", [0.0, 120.0])
def test_autopilot_holds_through_a_disturbance(airspeed_kt):
    """A 1 s pulse on differential collective and differential lateral cyclic; 20 s later the
    autopilot has brought airspeed, altitude and heading back. Open loop the same pulse diverges."""
    def fly(ap):
        f, r = trimmed_fdm(airspeed_kt, autopilot=ap)
        worst = 0.0
        for k in range(int(20.0 / f.dt_s)):
            t = k * f.dt_s
            pulse = 0.5 if 1.0 < t < 2.0 else 0.0
            f.set_raw("fcs/ch47/pilot/diff-collective-deg", pulse)
            f.set_raw("fcs/ch47/pilot/diff-lat-cyclic-deg", pulse)
            f.run()
            worst = max(worst, abs(f.get("h_sl_ft") - 1000.0))
        return f, worst
    f, worst = fly(True)
    assert abs(f.get("vtrue_kt") - airspeed_kt) < 2.0
    assert abs(f.get("h_sl_ft") - 1000.0) < 10.0 and worst < 50.0
    assert abs(math.degrees(math.atan2(math.sin(f.get("psi_rad")), math.cos(f.get("psi_rad"))))) < 1.0
    f_open, _ = fly(False)
    assert not (abs(f_open.get("h_sl_ft") - 1000.0) < 10.0 and abs(f_open.get("vtrue_kt") - airspeed_kt) < 2.0)
