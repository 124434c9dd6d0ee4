"""Flight-test data through the attribution: a host flight (the CH-47 flown by ``conex-jsb fly`` with its
effective configuration) recorded from mid-swing with sensor noise, clean or with one undeclared effect (an
instrument's lag; the rear hook's station on the aircraft). The flight is flown once; each test cuts it."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.effects.instruments import DEFAULT_GROUPS
from conex_jsb.runfile import read_run
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import flight_run

IMU = DEFAULT_GROUPS["load_imu"]
LAG_S = 0.1
RECORD_S = 20.0   # the three tests: 481 s together at load average 9 on 2 cores (the IMU test alone was 42 s at 1.5)
START_S = 3.0
AFT_FT = 0.5      # the rear hook flown this far aft of its declared station


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The clean flight's measured run (its flown record beside it, ``clean-flown.csv``)."""
    return flight_run(tmp_path_factory.mktemp("flight") / "clean.csv", duration_s=RECORD_S, start_s=START_S)


def _attribute(path, label, windows_count=1):
    run = prepare(path)
    assert run.hook_stations_b_ft is not None
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    assert len(att.windows_s) == windows_count, att.windows_s
    rep = build_report(run, att)
    ranked = [(c.name, round(c.aic, 1)) for c in att.steps[0].candidates[:4]]
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nflight, {label}: ranked {ranked}; added {added}; {rep['verdict']}")
    for q, before in rep["baseline"].items():
        print(f"  {q:14s} nrms before {100 * before['nrms']:7.2f} %  after {100 * rep['final'][q]['nrms']:7.2f} %")
    assert rep["proposed_terms"] == [], [t["expression"] for t in rep["proposed_terms"]]
    return ranked, added, rep


def _within(rep, truth):
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= truth <= hi, f"{par['value']:.5g} +- {par['std']:.2g}: truth {truth} outside [{lo:.5g}, {hi:.5g}]"


def test_a_clean_flight_adds_nothing(clean):
    """The same flight with nothing undeclared (load noise, GPS/INS-grade aircraft errors): no effect added."""
    _, added, rep = _attribute(clean, "clean")
    assert added == [], added


def test_a_flight_with_the_load_imu_lagging_is_attributed_to_that_delay(clean, tmp_path):
    """The load's IMU (attitude and rates) lags by 0.1 s on a flight recorded from 3 s into the load's swing
    (its aerodynamic filter states not at rest), coloured noise on the load's channels and GPS/INS-grade errors
    on the aircraft's: that instrument's delay is ranked first and the only effect added, its 95 % interval
    holds the truth, and the verdict says that terms outside the library were not searched."""
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in IMU else v for k, v in ch.items()}
    flown = read_run(clean.with_name("clean-flown.csv"))
    ranked, added, rep = _attribute(flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=START_S,
                                               sensor=lag, flight=flown), f"load IMU lag {LAG_S} s")
    assert ranked[0][0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    _within(rep, LAG_S)



def test_a_flight_whose_rear_hook_sits_aft_of_its_declared_station_is_attributed_to_that_offset(clean, tmp_path):
    """The sidecar declares the rear hook 0.5 ft forward of where it was flown: the station offset along body
    x is ranked first and the only effect added, its 95 % interval holds -0.5 ft."""
    flown = read_run(clean.with_name("clean-flown.csv"))
    path = flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                      rear_hook_declared_offset_b_ft=(AFT_FT, 0.0, 0.0))
    ranked, added, rep = _attribute(path, f"rear hook {AFT_FT} ft aft of its declared station")
    assert ranked[0][0] == "rear_hook_station[x]", ranked
    assert added == ["rear_hook_station[x]"], added
    _within(rep, -AFT_FT)


def test_a_40_s_flight_with_the_load_imu_lagging_is_replayed_in_windows_and_attributed_to_that_delay(tmp_path):
    """A 40 s record of the swinging load (its roll-yaw swing at 4.4 rad/s: two windows of 12 periods, each
    replayed from its own fitted start) with the load's IMU lagging 0.1 s: that delay is ranked first and the only
    effect added, its 95 % interval holds 0.1 s. (Replayed in one piece from one start, the candidates fitted
    from the declared model's start, the same record had the load cells' delay 0.233 s added.)"""
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in IMU else v for k, v in ch.items()}
    path = flight_run(tmp_path / "flight40.csv", duration_s=2 * RECORD_S, start_s=START_S, sensor=lag)
    ranked, added, rep = _attribute(path, f"40 s, load IMU lag {LAG_S} s", windows_count=2)
    assert ranked[0][0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    _within(rep, LAG_S)
