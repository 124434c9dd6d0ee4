"""The flight attribution tests' shared parts (test_flight_attribution.py, test_flight_attribution_windows.py): the
recorded flight's constants and one record through the attribution, its ranking and report printed."""

from __future__ import annotations

from conex_jsb.effects.instruments import DEFAULT_GROUPS
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import flight_run

IMU = DEFAULT_GROUPS["load_imu"]
LAG_S = 0.1
RECORD_S = 20.0   # the 20 s records: clean 199 s, IMU lag 372 s, rear hook 729 s of CPU at load average 3-5 on 2 cores
START_S = 3.0


def clean_flight(tmp_path_factory):
    """The clean flight's measured run (its flown record beside it, ``clean-flown.csv``): nothing undeclared,
    load noise, GPS/INS-grade aircraft errors. About a second to fly: each file flies its own."""
    return flight_run(tmp_path_factory.mktemp("flight") / "clean.csv", duration_s=RECORD_S, start_s=START_S)


def attribute_flight(path, label, windows_count=1):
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


def within(rep, truth):
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= truth <= hi, f"{par['value']:.5g} +- {par['std']:.2g}: truth {truth} outside [{lo:.5g}, {hi:.5g}]"
