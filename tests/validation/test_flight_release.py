"""A flight released from an attitude perturbation replays: ``conex-jsb fly --perturb psi_deg=6 --perturb
phi_deg=3`` releases the load yawed and rolled about its c.g. in the sling, which snaps the cables (one of them
slack a quarter second in) faster than the record's 20 Hz resolves at its first instant; the replay's start,
refined by output error over the record's first second, reproduces the flight, clean or noisy, and the
attribution adds nothing."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.runfile import read_run
from conex_jsb.units import deg_to_rad
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import NOISE, flight_run

AIRSPEED_KT = 60.0
FLIGHT_S = 10.0   # the defect showed on this length (first-instant start: NRMS 0.9-1.6 on every channel)
PERTURB = {"psi_rad": deg_to_rad(6.0), "phi_rad": deg_to_rad(3.0)}


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The flight as ``fly`` writes it (every column, no noise) and the load's true state at release."""
    from conex_jsb.host.flight_job import fly, prepare_flight
    loop = prepare_flight(AIRSPEED_KT, perturb=PERTURB)
    x_release = loop.load.x.copy()
    path = fly(AIRSPEED_KT, FLIGHT_S, tmp_path_factory.mktemp("release") / "flown.csv", perturb=PERTURB, loop=loop)
    return path, x_release


def _nrms(rp, res):
    return {q: float(np.sqrt(np.mean((res.channels[q] - rp.measured[q]) ** 2)) / np.std(rp.measured[q]))
            for q in rp.outputs}


def test_the_replay_starts_where_the_flight_released_the_load(flown):
    """The estimated start is the load's state at release (the cables' snap resolved by the output-error
    refinement): rates within 0.005 rad/s, attitude within 0.05 deg, and every channel replays within 5 % NRMS
    (what is left is the hook motion's interpolation between the 20 Hz aircraft samples)."""
    path, x_release = flown
    run = prepare(path)
    rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    res = rp.run()
    from conex_jsb.load.model import IX
    for name, tol in (("p_radps", 0.005), ("q_radps", 0.005), ("r_radps", 0.005), ("phi_rad", deg_to_rad(0.05)),
                      ("theta_rad", deg_to_rad(0.05)), ("psi_rad", deg_to_rad(0.05))):
        assert abs(res.x0[IX[name]] - x_release[IX[name]]) < tol, (name, res.x0[IX[name]], x_release[IX[name]])
    nrms = _nrms(rp, res)
    print("\nreleased flight, replay NRMS:", {q: round(v, 4) for q, v in nrms.items()})
    assert max(nrms.values()) < 0.05, nrms


@pytest.mark.parametrize("noisy", [False, True], ids=["clean", "noisy"])
def test_a_released_flight_validates_with_nothing_added(flown, tmp_path, noisy):
    """The flight as written (every column, no noise) and its noisy copy (the channels a flight test records,
    the load's instrument noise, GPS/INS-grade aircraft errors): nothing added, and the baseline's residual is
    at the record's floor (the clean record's numerical residue; the noisy one's added noise)."""
    path, _ = flown
    if noisy:
        flight = read_run(path)
        path = flight_run(tmp_path / "noisy.csv", duration_s=FLIGHT_S, start_s=0.0, flight=flight)
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    rep = build_report(run, att)
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nreleased flight ({'noisy' if noisy else 'clean'}): added {added}; {rep['verdict']}")
    assert added == [], added
    for q, b in rep["baseline"].items():
        floor = 0.05
        if noisy:   # the noise's own NRMS: its rms over the channel's spread
            quantity = q.rpartition("_")[0]
            floor = max(floor, 2.0 * NOISE.get(quantity, 0.0) / float(np.std(run.channels[quantity])))
        assert b["nrms"] < floor, (q, b["nrms"], floor)


def test_a_flight_in_a_steady_wind_replays_in_its_declared_wind(tmp_path):
    """A released flight in a 20 kt wind from 240 deg: its sidecar's [air] puts the replay in that wind (every
    channel within 5 % NRMS); the same record declared in still air does not replay (the load's air data
    would be the ground speed's)."""
    from conex_jsb.config import load_config
    from conex_jsb.host.flight_job import fly
    from conex_jsb.runfile import write_run, columns_from_internal
    cfg = load_config("conex-2k", overrides={"air.wind_speed_kt": 20.0, "air.wind_from_deg": 240.0})
    path = fly(AIRSPEED_KT, 5.0, tmp_path / "wind.csv", cfg=cfg, perturb=PERTURB)
    run = prepare(path)
    rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    nrms = _nrms(rp, rp.run())
    assert max(nrms.values()) < 0.05, nrms
    flown = read_run(path)
    side = {**flown.sidecar, "air": {**flown.sidecar["air"], "wind_speed_kt": 0.0}}
    still = prepare(write_run(tmp_path / "declared_still.csv", {"t_s": flown.t_s, **columns_from_internal(flown.channels)},
                              side).with_suffix(".csv"))
    rs = Replayer(still.t_s, still.channels, still.cfg, still.hook_stations_b_ft)
    assert max(_nrms(rs, rs.run()).values()) > 0.2
