"""Flight-test data through the attribution: a host flight (the CH-47 flown by ``conex-jsb fly`` with its
effective configuration) recorded from mid-swing with sensor noise, its sidecar declaring the rear hook's station
off where it was flown. Apart from test_flight_attribution.py (the same clean flight) so the two run on two
workers at once."""

from __future__ import annotations

import pytest

from flight_attribution import RECORD_S, START_S, attribute_flight, clean_flight, within
from conex_jsb.runfile import read_run
from conex_jsb.validation.synthetic import flight_run

AFT_FT = 0.5      # the rear hook flown this far aft of its declared station


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_flight(tmp_path_factory)


def test_a_flight_whose_rear_hook_sits_aft_of_its_declared_station_is_attributed_to_that_offset(clean, tmp_path):
    """The sidecar declares the rear hook 0.5 ft forward of where it was flown: the station offset along body
    x is ranked first and the only effect added, its 95 % interval holds -0.5 ft."""
    flown = read_run(clean.with_name("clean-flown.csv"))
    path = flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                      rear_hook_declared_offset_b_ft=(AFT_FT, 0.0, 0.0))
    ranked, added, rep = attribute_flight(path, f"rear hook {AFT_FT} ft aft of its declared station")
    assert ranked[0][0] == "rear_hook_station[x]", ranked
    assert added == ["rear_hook_station[x]"], added
    within(rep, -AFT_FT)
