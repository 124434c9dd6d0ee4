"""Closed-loop runs on the nonlinear model: the issue's acceptance (paper Figs. 16, 19-21), the CSV and
sidecar of a controlled tunnel job, switching mid-run, and the open-loop path left as it was."""

import tomllib

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.control.ach import ach_settings
from conex_jsb.control.cable_length import cable_length_settings
from conex_jsb.runfile import read_run
from conex_jsb.control.registry import ControllerSet
from conex_jsb.sim.closed_loop import simulate_closed_loop
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.job import TunnelJob, run_tunnel_job
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps
from conex_jsb.analysis.heldout import ACH_MIN_LCO_DEG, ach_cut
from helpers import DATA_DIR, ROOT

PERTURB = {"psi_rad": 0.05}   # seed the LCO
ON_S = 90.0                   # the open-loop LCO has settled by then at every speed below (checked)


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def _amplitude(result, name, t0, t1):
    m = (result.t_s >= t0) & (result.t_s < t1)
    return 0.5 * np.ptp(result.output(name)[m])


# The acceptance is a held-out check of the calibration (calibration_split_revised.toml, ach_acceptance_kt): measured on
# the calibrated default, never fitted. A miss is a strict xfail carrying the measured number.
SPLIT_ACH = tomllib.loads((DATA_DIR / "calibration_split_revised.toml").read_text())["held_out"]["ach_acceptance_kt"]
ACH_MISSES: dict[float, str] = {
    65.0: "measured: at 65 kt, the calibrated default's roll-yaw onset, the open-loop cycle is only psi 0.32, phi "
          "0.14 deg at switch-on, below the 2 deg a cut is judged on (the paper's gains then cut it by 98 %)",
    78.0: "measured: the paper's gains, unscheduled, cut psi 16.4 -> 11.8 deg (28 %) and let phi grow 13.5 -> 14.9 deg "
          "(-11 %), the hook on its 3 ft stop",
    91.0: "measured: psi 14.3 -> 9.9 deg (31 %), phi 13.7 -> 14.9 deg (-9 %), the hook on its 3 ft stop",
    105.0: "measured: psi 44.0 -> 42.6 deg (3 %), phi 38.8 -> 45.9 deg (-18 %), the hook on its 3 ft stop",
}


def _check_paper_gains_kill_the_lco(cfg, airspeed_kt):
    """Switched on after the LCO has developed, the paper's gains cut psi and phi amplitude by at least the
    split file's fraction (80 %) in 30 s (analysis/heldout.py, ach_cut)."""
    c = ach_cut(cfg, airspeed_kt, on_s=ON_S)
    assert c["gains"] == (23.3, 0.64, 3.35)
    for q in ("psi", "phi"):
        d = c[q]
        assert d["before_deg"] > ACH_MIN_LCO_DEG and abs(d["before_deg"] / d["earlier_deg"] - 1) < 0.05, (
            f"{q}: the open-loop LCO has not settled ({d['earlier_deg']:.2f} -> {d['before_deg']:.2f} deg)")
        assert d["cut"] >= SPLIT_ACH["min_cut_fraction"], (
            f"{airspeed_kt} kt {q}: amplitude {d['before_deg']:.2f} -> {d['after_deg']:.2f} deg, a drop of "
            f"{100 * d['cut']:.1f} % (< {100 * SPLIT_ACH['min_cut_fraction']:.0f} %)")
    assert c["y_cmd_before_on_ft"] == 0.0 and c["y_cmd_max_ft"] <= c["travel_limit_ft"]


def _ach_param(v):
    return pytest.param(v, marks=pytest.mark.xfail(strict=True, reason=ACH_MISSES[v])) if v in ACH_MISSES else v


@pytest.mark.parametrize("airspeed_kt", [_ach_param(float(v)) for v in SPLIT_ACH["speeds"]])
def test_lagged_roll_ach_with_paper_gains_kills_the_lco(cfg, airspeed_kt):
    """The controller acceptance on the calibrated default 2K preset (a held-out check of the calibration)."""
    _check_paper_gains_kill_the_lco(cfg, airspeed_kt)


@pytest.fixture(scope="module")
def side_force_cfg():
    return load_config("conex-2k-reference", config_file=ROOT / "configs" / "side-force-fit.toml")


@pytest.mark.parametrize("airspeed_kt", [65.0, 78.0, 91.0, 105.0])
def test_with_the_side_force_slope_the_paper_gains_kill_the_lco_at_every_speed(side_force_cfg, airspeed_kt):
    """The same acceptance on the reference preset with the side-force slope alone (configs/side-force-fit.toml:
    fitted to the paper's 91 kt margins, not to these runs): the paper's result at all four speeds."""
    _check_paper_gains_kill_the_lco(side_force_cfg, airspeed_kt)


def test_scheduled_ach_kills_the_lco_where_the_paper_gains_do_not():
    """The gain schedule (beyond the paper) meets the acceptance at 105 kt on the reference preset, where the
    fixed gains fail (-21 %, measured)."""
    from conex_jsb.control.ach import ScheduledAchSettings
    from conex_jsb.control.schedule import design_schedule
    cfg = load_config("conex-2k-reference")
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
