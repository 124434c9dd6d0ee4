"""Flight-test data through the attribution: a host flight (the CH-47 flown by ``conex-jsb fly`` with its
effective configuration) recorded from mid-swing with sensor noise, clean or with one undeclared effect (an
instrument's lag). The flight is flown once; each test cuts it. The rear hook's station
(test_flight_attribution_rear_hook.py) and the 40 s record replayed in windows (test_flight_attribution_windows.py)
are files of their own: each costs minutes, and a file runs on one worker."""

from __future__ import annotations

import numpy as np
import pytest

from flight_attribution import IMU, LAG_S, RECORD_S, START_S, attribute_flight, clean_flight, within
from conex_jsb.runfile import read_run
from conex_jsb.validation.synthetic import flight_run


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_flight(tmp_path_factory)


def test_a_clean_flight_adds_nothing(clean):
    """The same flight with nothing undeclared (load noise, GPS/INS-grade aircraft errors): no effect added."""
    _, added, rep = attribute_flight(clean, "clean")
    assert added == [], added


def test_a_flight_with_the_load_imu_lagging_is_attributed_to_that_delay(clean, tmp_path):
    """The load's IMU (attitude and rates) lags by 0.1 s on a flight recorded from 3 s into the load's swing
    (its aerodynamic filter states not at rest), coloured noise on the load's channels and GPS/INS-grade errors
    on the aircraft's: that instrument's delay is ranked first and the only effect added, its 95 % interval
    holds the truth, and the verdict says that terms outside the library were not searched."""
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in IMU else v for k, v in ch.items()}
    flown = read_run(clean.with_name("clean-flown.csv"))
    path = flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=START_S, sensor=lag, flight=flown)
    ranked, added, rep = attribute_flight(path, f"load IMU lag {LAG_S} s")
    assert ranked[0][0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    within(rep, LAG_S)
