"""Closed-loop runs on the nonlinear model: the issue's acceptance (paper Figs. 16, 19-21), the CSV and
sidecar of a controlled tunnel job, switching mid-run, and the open-loop path left as it was."""

import tomllib

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.control.settings import ach_settings, cable_length_settings
from conex_jsb.runfile import read_run
from conex_jsb.sim.closed_loop import ControllerSet, simulate_closed_loop
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.job import TunnelJob, run_tunnel_job
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps
from helpers import ROOT

PERTURB = {"psi_rad": 0.05}   # seed the LCO
ON_S = 90.0                   # the open-loop LCO has settled by then at every speed below (checked)


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def _amplitude(result, name, t0, t1):
    m = (result.t_s >= t0) & (result.t_s < t1)
    return 0.5 * np.ptp(result.output(name)[m])


# Measured on the calibrated model (cd_x = 1.88, rear cables slack at 114 kt); docs/paper-comparison.md explains.
XFAIL_105 = pytest.mark.xfail(strict=True, reason=(
    "measured: psi 2.51 -> 3.04 deg (-21 %), phi 3.21 -> 1.90 deg (41 %) 20-30 s after switch-on; on our linear "
    "model the paper's gains leave the lateral pendulum unstable at 105 kt (min damping -0.064, paper: stable); "
    "MODEL.md's cross-flow drag has no side force to first order in sideslip; with the side-force slope of "
    "configs/side-force-fit.toml the paper's gains pass (test below), and so does the gain schedule"))


def _check_paper_gains_kill_the_lco(cfg, airspeed_kt):
    """Switched on after the LCO has developed, the paper's gains cut psi and phi amplitude >= 80 % in 30 s."""
    ach = ach_settings(cfg, "lagged-roll", on_s=ON_S)
    assert (ach.k_ft_per_rad, ach.zeta, ach.omega_rad_s) == (23.3, 0.64, 3.35)
    r = simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(airspeed_kt)), ON_S + 30.0, ControllerSet(ach=ach),
                             perturb=PERTURB)
    for name in ("psi_rad", "phi_rad"):
        before = _amplitude(r, name, ON_S - 10, ON_S)
        earlier = _amplitude(r, name, ON_S - 20, ON_S - 10)
        assert np.degrees(before) > 2.0 and abs(before / earlier - 1) < 0.05, (
            f"{name}: the open-loop LCO has not settled ({np.degrees(earlier):.2f} -> {np.degrees(before):.2f} deg)")
        after = _amplitude(r, name, ON_S + 20, ON_S + 30)
        drop = 1 - after / before
        assert drop >= 0.80, (f"{airspeed_kt} kt {name}: amplitude {np.degrees(before):.2f} -> "
                              f"{np.degrees(after):.2f} deg, a drop of {100 * drop:.1f} % (< 80 %)")
    y = r.output("y_cmd_ft")
    assert np.all(y[r.t_s < ON_S] == 0.0) and np.max(np.abs(y)) <= ach.travel_limit_ft


@pytest.mark.parametrize("airspeed_kt", [65.0, 78.0, 91.0, pytest.param(105.0, marks=XFAIL_105)])
def test_lagged_roll_ach_with_paper_gains_kills_the_lco(cfg, airspeed_kt):
    """The issue's acceptance on the default 2K preset (MODEL.md's aerodynamics)."""
    _check_paper_gains_kill_the_lco(cfg, airspeed_kt)


@pytest.fixture(scope="module")
def side_force_cfg():
    return load_config("conex-2k", config_file=ROOT / "configs" / "side-force-fit.toml")


@pytest.mark.parametrize("airspeed_kt", [65.0, 78.0, 91.0, 105.0])
def test_with_the_side_force_slope_the_paper_gains_kill_the_lco_at_every_speed(side_force_cfg, airspeed_kt):
    """The same acceptance with the one term MODEL.md's cross-flow drag lacks (configs/side-force-fit.toml: a
    side-force slope, fitted to the paper's 91 kt margins, not to these runs): the paper's result at all four
    speeds, 105 kt included (docs/paper-comparison.md, "Controllers")."""
    _check_paper_gains_kill_the_lco(side_force_cfg, airspeed_kt)


def test_scheduled_ach_kills_the_lco_where_the_paper_gains_do_not(cfg):
    """The gain schedule (beyond the paper) meets the acceptance at 105 kt, where the fixed gains fail."""
    from conex_jsb.control.schedule import ScheduledAchSettings, design_schedule
    schedule = design_schedule(cfg, airspeeds_kt=[91.0, 105.0])
    ach = ScheduledAchSettings(ach_settings(cfg, "lagged-roll", on_s=ON_S), schedule)
    r = simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(105.0)), ON_S + 30.0, ControllerSet(ach=ach),
                             perturb=PERTURB)
    for name in ("psi_rad", "phi_rad"):
        before, after = _amplitude(r, name, ON_S - 10, ON_S), _amplitude(r, name, ON_S + 20, ON_S + 30)
        assert 1 - after / before >= 0.80, f"{name}: {np.degrees(before):.2f} -> {np.degrees(after):.2f} deg"


@pytest.mark.parametrize("which", ["default", "side-force fit"])
def test_cable_angle_ach_with_the_same_gains_does_not_stabilise(cfg, side_force_cfg, which):
    """Paper section 5.1: in simulation the cable-angle feedback did not stabilise the load. Ours neither,
    with eq. (6)'s gains on phi_F (the single-point study's own gains are not in the paper)."""
    model = cfg if which == "default" else side_force_cfg
    ach = ach_settings(model, "cable-angle", on_s=40.0)
    r = simulate_closed_loop(model, AirspeedSchedule(kt_to_fps(78.0)), 70.0, ControllerSet(ach=ach), perturb=PERTURB)
    assert _amplitude(r, "psi_rad", 60, 70) > 0.8 * _amplitude(r, "psi_rad", 30, 40)


def test_switching_mid_run_and_the_csv_of_a_controlled_job(cfg, tmp_path):
    ach = ach_settings(cfg, "lagged-roll", on_s=20.0, off_s=35.0)
    clc = cable_length_settings(cfg, on_s=25.0, off_s=40.0)
    job = TunnelJob(cfg, 91.0, 50.0, perturb=PERTURB, controllers=ControllerSet(ach=ach, cable_length=clc))
    out = tmp_path / "cl.csv"
    result = run_tunnel_job(job, out)
    y = result.output("y_cmd_ft")
    dt = cfg.sim.dt_s
    assert cfg.sim.sample_rate_hz * dt == 1.0                           # every step is recorded
    assert np.max(np.abs(np.diff(y))) <= ach.rate_limit_ft_s * dt + 1e-12
    assert np.max(np.abs(y[(result.t_s > 20) & (result.t_s < 35)])) > 0.05
    length = result.signal("clc_length_rear_ft")
    assert np.max(np.abs(np.diff(length))) <= clc.length_rate_limit_ft_s * dt + 1e-12
    assert length.min() < clc.reference_length_ft - 0.1 and length[-1] == clc.reference_length_ft
    run = read_run(out)
    for col in ("ach_input_rad", "ach_y_raw_ft", "ach_y_cmd_ft", "clc_force_diff_lb", "clc_length_rear_ft", "L1_ft"):
        assert col.rpartition("_")[0] in run.extra, col
    np.testing.assert_allclose(run.channels["y_cmd"], y, atol=1e-8)
    side = tomllib.loads(out.with_suffix(".toml").read_text())
    assert side["run"]["controllers"]["ach"]["k_ft_per_rad"] == 23.3
    assert side["run"]["controllers"]["cable_length"]["on_s"] == 25.0


def test_no_controller_keeps_the_open_loop_path(cfg):
    """With every controller off the closed loop reproduces the open-loop kernel run to round-off."""
    sched = AirspeedSchedule(kt_to_fps(91.0))
    ach = ach_settings(cfg, "lagged-roll", on_s=1e6)
    a = simulate_closed_loop(cfg, sched, 10.0, ControllerSet(ach=ach), perturb=PERTURB)
    b = simulate_tunnel(cfg, sched, 10.0, perturb=PERTURB)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)
