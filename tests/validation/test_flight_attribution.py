"""Flight-test data through the attribution: a host flight (the CH-47 flown by ``conex-jsb fly`` with its
effective configuration) with an undeclared instrument effect and sensor noise, recorded from mid-swing."""

from __future__ import annotations

import numpy as np

from conex_jsb.effects.instruments import DEFAULT_GROUPS
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import flight_run

IMU = DEFAULT_GROUPS["load_imu"]
LAG_S = 0.1
RECORD_S = 20.0   # 42 s for the whole test at load average 1.5 on 2 cores (356 s at 5-8, beside a benchmark)


def test_a_flight_with_the_load_imu_lagging_is_attributed_to_that_delay(tmp_path):
    """The load's IMU (attitude and rates) lags by 0.1 s on a flight recorded from 3 s into the load's swing
    (its aerodynamic filter states not at rest), coloured noise on the load's channels and GPS/INS-grade errors
    on the aircraft's: that instrument's delay is ranked first and the only effect added, its 95 % interval
    holds the truth, and nothing outside the library is proposed."""
    lag = lambda t, ch: {k: np.interp(t - LAG_S, t, v) if k in IMU else v for k, v in ch.items()}
    run = prepare(flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=3.0, sensor=lag))
    assert run.hook_stations_b_ft is not None
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    rep = build_report(run, att)
    ranked = [(c.name, round(c.aic, 1)) for c in att.steps[0].candidates[:4]]
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nflight, load IMU lag {LAG_S} s: ranked {ranked}; added {added}; {rep['verdict']}")
    for q, before in rep["baseline"].items():
        print(f"  {q:14s} nrms before {100 * before['nrms']:7.2f} %  after {100 * rep['final'][q]['nrms']:7.2f} %")
    assert ranked[0][0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= LAG_S <= hi, \
        f"delay {par['value']:.5g} +- {par['std']:.2g}: truth {LAG_S} outside [{lo:.5g}, {hi:.5g}]"
    assert rep["proposed_terms"] == [], [t["expression"] for t in rep["proposed_terms"]]
