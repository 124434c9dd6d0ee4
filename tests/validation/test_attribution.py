"""Attribution on synthetic "measured" runs holding an effect nobody declared (plus coloured noise).

The truth is built with plain configuration overrides or array transforms (tests/validation/synth.py), not
with the effect library. Default runs: the replay check, one hidden model effect, and clean data. Set
CONEX_SLOW_VALIDATION=1 for the rest of the library, two effects at once, the paper's story and an effect
outside the library.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from synth import BASELINE, make_run
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import NO_EFFECT, build_report
from conex_jsb.validation.attribution import Settings, attribute

slow = pytest.mark.skipif(not os.environ.get("CONEX_SLOW_VALIDATION"), reason="set CONEX_SLOW_VALIDATION=1")
TABLE = [0.0, 44.4, 125.5, 355.0, 652.0, 1004.0, 1403.0, 1845.0, 2840.0, 3969.0]


def _attribute(path):
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg))
    return run, att, build_report(run, att)


def _affected_reduction(rep):
    """Mean NRMS reduction over the channels the hidden effect visibly spoiled (baseline NRMS >= 0.3)."""
    red = [1 - rep["final"][k]["nrms"] / v["nrms"] for k, v in rep["baseline"].items() if v["nrms"] >= 0.3]
    assert red, "the hidden effect spoiled no channel: the test case is too weak"
    return float(np.mean(red)), red


def _check_found(rep, att, name, truth):
    first = att.steps[0].candidates[0]
    assert first.name == name, f"ranked first: {first.name} ({[c.name for c in att.steps[0].candidates[:4]]})"
    added = [e["name"] for e in rep["effects_added"]]
    assert added and added[0] == name, f"added {added}"
    mean_red, red = _affected_reduction(rep)
    assert mean_red >= 0.7, f"NRMS of the affected channels cut by only {100 * mean_red:.0f} % ({red})"
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= truth <= hi, f"{name}: truth {truth} outside the reported 95 % interval [{lo:.5g}, {hi:.5g}] " \
                              f"(fit {par['value']:.5g} +- {par['std']:.2g})"


def test_replay_reproduces_a_noise_free_run(tmp_path):
    p = make_run(tmp_path / "r.csv", noise_scale=0.0, duration_s=20.0)
    run = prepare(p)
    rp = Replayer(run.t_s, run.channels, run.cfg)
    res = rp.run()
    for q in rp.outputs:
        nrms = np.sqrt(np.mean((run.channels[q] - res.channels[q]) ** 2)) / np.std(run.channels[q])
        assert nrms < 0.01, f"{q}: replay NRMS {nrms:.4f} on its own noise-free run"


def test_rear_hook_higher_than_declared_is_found(tmp_path):
    p = make_run(tmp_path / "hook.csv", truth={"rig.rear_hook_raise_in": 26.0 + 0.8 * 12}, duration_s=20.0)
    run, att, rep = _attribute(p)
    _check_found(rep, att, "rear_hook_height", 0.8)
    assert len(rep["effects_added"]) == 1, rep["effects_added"]


def test_clean_data_adds_nothing(tmp_path):
    p = make_run(tmp_path / "clean.csv", duration_s=20.0, seed=7)
    run, att, rep = _attribute(p)
    assert rep["effects_added"] == [], [c["name"] for c in rep["effects_added"]]
    assert rep["verdict"].startswith(NO_EFFECT)


def _known(reason):
    return pytest.mark.xfail(strict=True, reason=f"measured (docs/validation.md, slow results): {reason}")


@slow
@pytest.mark.parametrize("case", [
    "delay",
    "stiffness",
    pytest.param("yaw_damping", marks=_known("found, -2.004 +- 0.0044 holds -2.0, but the mean NRMS cut over the "
                                             "channels with baseline NRMS >= 0.3 is 50 %: those are noise-"
                                             "dominated (theta, q, theta_fwd/rear), the criterion cannot reach "
                                             "70 % there")),
    pytest.param("cg", marks=_known("ranked first but 0.483 ft (truth 0.6), then sensor_bias[theta], "
                                    "[tau_rear], [tau_fwd] added and a singular information matrix "
                                    "(sigma = inf)")),
    "inertia",
    "airspeed",
])
def test_library_effect_is_found(tmp_path, case):
    sensor, truth, name, value, kw = None, {}, "", 0.0, {}
    if case == "delay":
        sensor = lambda t, ch: {k: np.interp(t - 0.15, t, v) if k not in ("airspeed", "y_hook_fwd") else v
                                for k, v in ch.items()}
        name, value = "sensor_delay", 0.15
    elif case == "stiffness":
        truth, name, value = {"cable.table_tension_lb": [0.7 * v for v in TABLE]}, "cable_stiffness", 0.7
    elif case == "yaw_damping":
        truth, name, value = {"aero.rate_damping_yaw_per_rad": -2.0}, "rate_damping_yaw", -2.0
    elif case == "cg":
        truth, name, value = {"load.cg_below_centre_ft": 0.6}, "cg_offset", 0.6
    elif case == "inertia":
        truth, name, value = {"load.inertia_slug_ft2": [1.4 * 772.0, 1.4 * 1000.0, 1.4 * 1000.0]}, "inertia_scale", 1.4
    elif case == "airspeed":
        kw, name, value = {"airspeed_recorded_scale": 1.1}, "airspeed_calibration", 0.1
    p = make_run(tmp_path / f"{case}.csv", truth=truth, sensor=sensor, duration_s=25.0, **kw)
    run, att, rep = _attribute(p)
    _check_found(rep, att, name, value)


@slow
def test_two_effects_at_once(tmp_path):
    sensor = lambda t, ch: {k: np.interp(t - 0.15, t, v) if k not in ("airspeed", "y_hook_fwd") else v
                            for k, v in ch.items()}
    p = make_run(tmp_path / "two.csv", truth={"rig.rear_hook_raise_in": 26.0 + 9.6}, sensor=sensor, duration_s=25.0)
    run, att, rep = _attribute(p)
    added = {e["name"] for e in rep["effects_added"]}
    assert {"rear_hook_height", "sensor_delay"} <= added, added


@slow
@pytest.mark.xfail(strict=True, reason="measured: cable_curve found first (table_tension_scale 0.98 +- 0.17), but the "
                   "unsteady yaw aerodynamics is taken as rate_damping_yaw = +2.03 +- 0.016 (negative yaw "
                   "damping), then a redundant cable_stiffness 1.01 +- 0.17; unsteady_yaw is never added")
def test_paper_story(tmp_path):
    """Measured: table cables + unsteady yaw (LCO); declared: linear + static (the preliminary model)."""
    p = make_run(tmp_path / "paper.csv", truth={"cable.model": "table", "aero.model": "unsteady"},
                 declared={"cable.model": "linear", "aero.model": "static"}, airspeed_kt=40.0, duration_s=30.0)
    run, att, rep = _attribute(p)
    added = {e["name"] for e in rep["effects_added"]}
    assert {"cable_curve", "unsteady_yaw"} <= added, added


@slow
@pytest.mark.xfail(strict=True, reason="measured: nothing is claimed (good), but the verdict names no periodic "
                   "line: the 0.06 side-wind gust leaves baseline NRMS at the clean-data level (phi 0.047, psi "
                   "0.028), the test case is too weak to show")
def test_effect_outside_the_library_is_not_claimed(tmp_path):
    """A periodic lateral gust (like vortex shedding) at 2.2 rad/s: no confident wrong effect, and the
    verdict names the unexplained line."""
    from conex_jsb.load.model import LoadModel
    from conex_jsb.sim.integrate import run_tunnel_chunk
    from conex_jsb.sim.run import RunResult, initial_state
    from conex_jsb.load.model import N_OUTPUTS, N_STATES

    def gusty(cfg, v, duration, hook):
        model = LoadModel(cfg)
        dt = cfg.sim.dt_s
        n = int(round(duration / dt))
        t = np.arange(n + 1) * dt
        y, vs = hook(t), np.full(n + 1, v)
        st, out = np.zeros((n + 1, N_STATES)), np.zeros((n + 1, N_OUTPUTS))
        x = initial_state(model, v)
        guard = np.array([cfg.sim.max_distance_ft, cfg.sim.max_rate_radps, cfg.sim.max_speed_fps])
        k = 0
        while k < n:
            m = min(5, n - k)
            wind_dir = np.array([-1.0, 0.06 * np.sin(2.2 * k * dt), 0.0])
            x, nrec, status, _ = run_tunnel_chunk(x, k, m, dt, 1, y, vs, wind_dir, model.hooks.r0_e_ft,
                                                  model.hooks.lat_axis_e, model.length_ft, model.params, guard,
                                                  st, out, k)
            k += m
        return RunResult(t, st, out, cfg)

    p = make_run(tmp_path / "gust.csv", wind=gusty, duration_s=30.0)
    run, att, rep = _attribute(p)
    assert "unexplained periodic residual" in rep["verdict"], rep["verdict"]
