"""The air in flight (conex_jsb.host.air) on the real JSBSim host: JSBSim's own turbulence and 1-cosine gust,
seeded, flown by the aircraft and, delayed by the transport time along the flight path, by the load; a steady
wind trimmed into the flight; what the record and its sidecar carry of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.host.air import AirSettings
from conex_jsb.load.model import IX
from conex_jsb.runfile import read_run
from conex_jsb.units import deg_to_rad, kt_to_fps

AIRSPEED_KT = 60.0
FLIGHT_S = 3.0
TURBULENT = {"air.turbulence": "dryden", "air.turbulence_wind_at_20ft_kt": 45.0, "air.seed": 7,
             "air.gust_speed_kt": 15.0, "air.gust_from_deg": 90.0, "air.gust_from_above_deg": 30.0,
             "air.gust_start_s": 0.5, "air.gust_rise_s": 0.5, "air.gust_hold_s": 0.5}


def _fly(path, **over):
    from conex_jsb.host.flight_job import fly
    cfg = load_config("conex-2k", overrides={**TURBULENT, **over})
    return fly(AIRSPEED_KT, FLIGHT_S, path, cfg=cfg, perturb={"psi_rad": deg_to_rad(2.0)})


@pytest.fixture(scope="module")
def twice(tmp_path_factory):
    d = tmp_path_factory.mktemp("air")
    return _fly(d / "a.csv"), _fly(d / "b.csv"), _fly(d / "other_seed.csv", **{"air.seed": 8})


def test_a_turbulent_flight_repeats_bit_for_bit_with_its_seed(twice):
    """The same seed flies the same turbulence and the same load, to the last digit written; another seed
    other turbulence (and so another load motion). The record carries the aircraft's air data and, named as
    truth, the gusts; the sidecar the air it flew in."""
    a, b, other = twice
    assert a.read_bytes() == b.read_bytes()
    ra, ro = read_run(a), read_run(other)
    assert not np.array_equal(ra.extra["truth_gust_north"], ro.extra["truth_gust_north"])
    assert not np.array_equal(ra.channels["phi"], ro.channels["phi"])
    assert np.std(ra.extra["truth_gust_north"]) > 0.0 and np.ptp(ra.extra["truth_load_gust_down"]) > 0.0
    for col in ("ac_alpha", "ac_beta", "truth_load_gust_delay"):   # read back by quantity, internal units
        assert np.all(np.isfinite(ra.extra[col])), col
    air = ra.sidecar["air"]
    assert (air["turbulence"], air["seed"], air["gust_speed_kt"]) == ("dryden", 7, 15.0)
    assert read_run(other).sidecar["air"]["seed"] == 8


@pytest.fixture(scope="module")
def stepped():
    """A turbulent flight with a gust, step by step: the aircraft's gust, the load's, its delay, the aircraft's
    c.g. and velocity over the ground (E), the load's c.g. (E) and the load's wind as the coupled step got it."""
    from conex_jsb.host.flight_job import prepare_flight
    cfg = load_config("conex-2k", overrides=TURBULENT)
    loop = prepare_flight(AIRSPEED_KT, cfg, perturb={"psi_rad": deg_to_rad(2.0)})
    air, fdm, load = loop.air, loop.fdm, loop.load
    rows = []

    def sample(k):
        air.update(loop.t_s)
        ac = fdm.airframe_state()
        rows.append((loop.t_s, air.gust_ned_fps.copy(), air.load_gust_ned_fps.copy(), air.delay_s, ac.r_e_ft,
                     ac.v_e_fps, load.x[IX["x_ft"]:IX["z_ft"] + 1].copy(), load.wind_e_fps.copy()))
    assert loop.run(int(round(FLIGHT_S / fdm.dt_s)), sample) is None
    return air.air, rows


def test_the_load_meets_the_air_that_passed_the_aircraft(stepped):
    """Frozen turbulence: the air the load meets at t passed the aircraft's c.g. tau earlier, tau the distance
    from the c.g. to the load along the path through the air over the airspeed (recomputed here from the flown
    positions and velocities). The load's gust is the aircraft's at t - tau (interpolated between JSBSim's
    steps), the load's wind is the steady wind plus it, and the delay puts the same air at the same place:
    the aircraft's c.g. at t - tau and the load at t sit at one point of the air mass along the path."""
    settings, rows = stepped
    t = np.array([r[0] for r in rows])
    gust_ac = np.array([r[1] for r in rows])
    wind = settings.wind_ned_fps()
    checked = 0
    for i, (ti, _, load_gust, tau, r_ac, v_ac, r_load, load_wind_e) in enumerate(rows):
        v_air = v_ac - wind                 # through the air mass (E is the local NED frame within 1e-5 rad here)
        expect_tau = min(max(float((r_ac - r_load) @ v_air / (v_air @ v_air)), 0.0), ti)
        assert tau == pytest.approx(expect_tau, abs=1e-6)
        expected = [np.interp(ti - tau, t[:i + 1], gust_ac[:i + 1, j]) for j in range(3)]
        assert np.allclose(load_gust, expected, atol=1e-9), (ti, load_gust, expected)
        assert np.allclose(load_wind_e, wind + load_gust, atol=1e-3)
        if 0.0 < tau < ti:
            # the c.g. tau earlier, in the air mass (the steady wind carries the frozen field): where the load is now
            r_then = np.array([np.interp(ti - tau, t, [r[4][c] for r in rows]) for c in range(3)])
            gap = (r_then - wind * (ti - tau)) - (r_load - wind * ti)
            assert abs(gap @ v_air) / np.linalg.norm(v_air) < 0.01, (ti, gap)
            checked += 1
    assert checked > len(rows) // 2
    peak = np.max(np.abs(gust_ac), axis=0)
    assert np.all(peak > 0.5), peak     # the air moved in every axis (turbulence and the gust)


def test_a_steady_crosswind_is_trimmed_into_the_flight(tmp_path):
    """A 20 kt wind from the left is no disturbance: the aircraft trims through the air (its sideslip and
    airspeed held), its velocity over the ground is that through the air plus the wind, and the load starts in
    its equilibrium in that air (it stays at rest: rates below 0.01 deg/s)."""
    from conex_jsb.host.flight_job import fly
    cfg = load_config("conex-2k", overrides={"air.wind_speed_kt": 20.0, "air.wind_from_deg": 270.0})
    run = read_run(fly(AIRSPEED_KT, FLIGHT_S, tmp_path / "wind.csv", cfg=cfg))
    beta = run.extra["ac_beta"]
    assert np.max(np.abs(beta)) < deg_to_rad(0.1), beta
    assert np.allclose(run.extra["ac_airspeed"], kt_to_fps(AIRSPEED_KT), atol=kt_to_fps(0.1))
    assert np.allclose(run.channels["ac_vy"], kt_to_fps(20.0), atol=0.2)     # blowing east
    assert np.allclose(run.channels["ac_vx"], kt_to_fps(AIRSPEED_KT), atol=0.2)
    for q in ("p", "q", "r"):
        assert np.max(np.abs(run.channels[q])) < deg_to_rad(0.01), q


def test_the_settings_check_the_gust_against_the_flight():
    air = AirSettings.from_config(load_config("conex-2k", overrides=TURBULENT))
    assert air.gust_end_s == pytest.approx(2.0)
    air.check_flight(2.0)
    from conex_jsb.errors import ConfigError
    with pytest.raises(ConfigError, match="ends at 2 s, after the flight's 1.5 s"):
        air.check_flight(1.5)
    assert math.isclose(np.linalg.norm(air.gust_ned_fps()), kt_to_fps(15.0))
    assert air.gust_ned_fps()[2] > 0.0 and air.gust_ned_fps()[1] < 0.0   # from the east, from above: west, down


def test_a_flight_study_sweeps_the_turbulence_seed():
    """A study file sets the air like ``fly``: the configuration's ``air.*`` keys, here the turbulence in
    [base] and its seed on the grid; each seed flies its own turbulence, the same seed the same flight, and a
    gust that would outlast the flight is the case's error row naming it."""
    from conex_jsb.study.kinds import run_task
    from conex_jsb.study.spec import parse_study
    metrics = {"keep": ["peak_hook_force_g", "min_tension_lb"], "window_s": 0.5}
    s = parse_study({"study": {"kind": "flight"}, "run": {"duration_s": 1.0, "airspeed_kt": AIRSPEED_KT},
                     "base": {"air.turbulence": "dryden", "air.turbulence_wind_at_20ft_kt": 45.0},
                     "grid": {"air.seed": [1, 2, 1]}, "metrics": metrics})
    rows = run_task(s, s.cases())
    assert [r["status"] for r in rows] == ["ok"] * 3, [r["error"] for r in rows]
    force = [r["peak_hook_force_g"] for r in rows]
    assert force[0] == force[2] and force[0] != force[1], force
    late = parse_study({"study": {"kind": "flight"}, "run": {"duration_s": 1.0, "airspeed_kt": AIRSPEED_KT},
                        "base": {"air.gust_speed_kt": 10.0, "air.gust_start_s": 0.5}, "metrics": metrics})
    (row,) = run_task(late, late.cases())
    assert row["status"] == "error" and "ends at 2.5 s, after the flight's 1 s" in row["error"], row["error"]
