"""A ground station's gains on a gain-scheduled ACH (the flight ACH) hold against the schedule: the airspeed
moving by more than the schedule's 1 kt resolution no longer overwrites them, until ACH_SCHED is set to 1."""
import pytest

from conex_jsb.config import load_config
from conex_jsb.control.ach import LaggedFeedbackACH, ach_settings, flight_schedule_settings
from conex_jsb.control.params import ControllerParameters
from conex_jsb.units import kt_to_fps


def test_ground_station_gains_hold_until_the_schedule_is_followed_again():
    cfg = load_config("conex-2k")
    ach = flight_schedule_settings(cfg, on_s=0.0).make_block(0.01, cfg)
    p = ControllerParameters(ach)
    gains_at = ach.scheduled.schedule.gains_at

    def step(t_s, v_kt):
        ach.step(0.01, {"t_s": t_s, "airspeed_fps": float(kt_to_fps(v_kt)), ach.settings.measurement: 0.01})

    step(0.0, 60.0)
    assert p.get("ACH_SCHED") == 1.0 and p.get("ACH_K") == pytest.approx(gains_at(60.0)[0])
    p.set("ACH_K", 5.0)
    p.set("ACH_ZETA", 0.4)
    assert p.get("ACH_SCHED") == 0.0
    for i, v_kt in enumerate((61.5, 65.0, 80.0)):
        step(0.01 * (i + 1), v_kt)
        assert (p.get("ACH_K"), p.get("ACH_ZETA")) == (5.0, 0.4), v_kt
    assert gains_at(80.0)[:2] != (5.0, 0.4)
    p.set("ACH_SCHED", 1)
    step(0.05, 80.0)
    assert (p.get("ACH_K"), p.get("ACH_ZETA"), p.get("ACH_OMEGA")) == pytest.approx(gains_at(80.0))


def test_a_fixed_gain_ach_has_no_schedule_switch():
    cfg = load_config("conex-2k")
    names = ControllerParameters(LaggedFeedbackACH(ach_settings(cfg, "lagged-roll"), 0.01)).names()
    assert "ACH_K" in names and "ACH_SCHED" not in names
