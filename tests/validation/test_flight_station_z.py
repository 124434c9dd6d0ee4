"""Flight-test data through the attribution: the rear hook's station declared lower than where it was flown
(body z), the flight otherwise clean (load noise, GPS/INS-grade aircraft errors). Slow (CONEX_SLOW_VALIDATION=1):
the flight flown by JSBSim and one attribution took 421 s at load average 1.2-7.5 on 2 cores."""

from __future__ import annotations

import os
import time

import pytest

from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import flight_run

RECORD_S = 20.0
START_S = 3.0
LOWER_FT = 0.5    # the sidecar declares the rear hook this far below (body z down) where it was flown

slow = pytest.mark.skipif(not os.environ.get("CONEX_SLOW_VALIDATION"), reason="set CONEX_SLOW_VALIDATION=1")


@slow
def test_a_flight_whose_rear_hook_sits_above_its_declared_station_is_attributed_to_that_offset(tmp_path):
    """The sidecar declares the rear hook 0.5 ft lower than where it was flown: the station offset along body
    z is ranked first and the only effect added, its 95 % interval holds -0.5 ft, nothing proposed. Measured
    (seed 1, 20 s from 3 s): ranked first at AIC -2046 (next cable_length_rear_minus_front -1433),
    -0.4993 +- 0.0021 ft."""
    t0 = time.perf_counter()
    path = flight_run(tmp_path / "flight.csv", duration_s=RECORD_S, start_s=START_S,
                      rear_hook_declared_offset_b_ft=(0.0, 0.0, LOWER_FT))
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    rep = build_report(run, att)
    ranked = [(c.name, round(c.aic, 1)) for c in att.steps[0].candidates[:4]]
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nflight, rear hook {LOWER_FT} ft above its declared station: ranked {ranked}; added {added}; "
          f"{rep['verdict']}")
    for e in rep["effects_added"]:
        for name, par in e["parameters"].items():
            print(f"  {e['name']} {name} = {par['value']:.5g} +- {par['std']:.2g}, 95 % {par['ci95']}")
    for q, before in rep["baseline"].items():
        print(f"  {q:14s} nrms before {100 * before['nrms']:7.2f} %  after {100 * rep['final'][q]['nrms']:7.2f} %")
    print(f"  proposed: {[t['expression'] for t in rep['proposed_terms']]}; {time.perf_counter() - t0:.0f} s")
    assert ranked[0][0] == "rear_hook_station[z]", ranked
    assert added == ["rear_hook_station[z]"], added
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= -LOWER_FT <= hi, f"{par['value']:.5g} +- {par['std']:.2g}: truth {-LOWER_FT} outside [{lo:.5g}, {hi:.5g}]"
    assert rep["proposed_terms"] == [], [t["expression"] for t in rep["proposed_terms"]]
