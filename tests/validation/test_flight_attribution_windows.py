"""Flight-test data through the attribution, a long record: 40 s of a host flight (the CH-47 flown by
``conex-jsb fly``), the load's IMU lagging, replayed in windows (multiple shooting). Apart from the 20 s records
(test_flight_attribution.py) so the two run on two workers at once."""

from __future__ import annotations

import numpy as np

from flight_attribution import IMU, LAG_S, RECORD_S, START_S, attribute_flight, within
from conex_jsb.validation.synthetic import flight_run


def test_a_40_s_flight_with_the_load_imu_lagging_is_replayed_in_windows_and_attributed_to_that_delay(tmp_path):
    """A 40 s record of the swinging load (its roll-yaw swing at 4.4 rad/s: two windows of 12 periods, each
    replayed from its own fitted start) with the load's IMU lagging 0.1 s: that delay is ranked first and the only
    effect added, its 95 % interval holds 0.1 s. (Replayed in one piece from one start, the candidates fitted
    from the declared model's start, the same record had the load cells' delay 0.233 s added.)"""
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in IMU else v for k, v in ch.items()}
    path = flight_run(tmp_path / "flight40.csv", duration_s=2 * RECORD_S, start_s=START_S, sensor=lag)
    ranked, added, rep = attribute_flight(path, f"40 s, load IMU lag {LAG_S} s", windows_count=2)
    assert ranked[0][0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    within(rep, LAG_S)
