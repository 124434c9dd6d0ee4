"""The flight ACH's design pieces: the direct closed loop of the schedule search against python-control's, the
reachable-mode objective, the stored flight schedule's checks, and design-ach --flight on the coupled model."""

import json
import re

import numpy as np
import pytest

from conex_jsb.load.linearize import linearize
from conex_jsb.config import ConfigError, load_config
from conex_jsb.cli import main as control_main
from conex_jsb.control.design import ach_plant, closed_loop
from conex_jsb.control.ach import ach_settings, flight_schedule, flight_schedule_settings
from conex_jsb.control.schedule import DesignProblem
from conex_jsb.control.settings import design_settings


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def test_design_problem_poles_equal_python_control_feedback(cfg):
    base = ach_settings(cfg)
    plant = ach_plant(linearize(cfg, 80.0).sys, base.measurement)
    problem = DesignProblem(plant, base, design_settings(cfg))
    for k, zeta, omega in ((23.3, 0.64, 3.35), (55.0, 1.74, 3.4), (5.0, 0.3, 8.0)):
        ours = np.sort_complex(problem.closed_loop_poles(k, zeta, omega))
        ref = np.sort_complex(closed_loop(base.with_gains(k, zeta, omega), plant).poles())
        assert np.max(np.abs(ours - ref)) <= 1e-8 * np.max(np.abs(ref))


def test_reachable_only_drops_exactly_the_modes_the_hook_cannot_move(cfg):
    """On the isolated load (symmetric rig) the longitudinal modes have no residue in y_cmd -> phi: they are
    the excluded ones, and they do not move when the loop closes."""
    base = ach_settings(cfg)
    plant = ach_plant(linearize(cfg, 80.0).sys, base.measurement)
    problem = DesignProblem(plant, base, design_settings(cfg), reachable_only=True)
    assert problem.unreachable.size > 0
    cl = problem.closed_loop_poles(base.k_ft_per_rad, base.zeta, base.omega_rad_s)
    for lam in problem.unreachable:
        assert np.min(np.abs(cl - lam)) <= 1e-4 * (1 + abs(lam))
    kept = problem._objective_poles(cl)
    assert kept.size == cl.size - problem.unreachable.size


def test_flight_schedule_is_read_and_checked(cfg):
    s = flight_schedule_settings(cfg, on_s=5.0)
    sched = flight_schedule(cfg)
    assert s.base.on_s == 5.0 and s.base.measurement == "phi_rad"
    assert len(sched.airspeeds_kt) == len(sched.designs) >= 2
    k0 = sched.designs[0].k_ft_per_rad
    assert sched.gains_at(0.0)[0] == k0                            # held below the first breakpoint
    bad = cfg.replace({"controllers.ach_flight.zeta": [0.0] * len(sched.airspeeds_kt)})
    with pytest.raises(ConfigError, match=re.escape("key 'controllers.ach_flight.zeta[0]' = 0.0 is out of range; "
                                                    "allowed: (0, 10]")):
        flight_schedule(bad)
    slow = [50.0] + sched.airspeeds_kt[1:]                         # 50, 50, ...: not strictly increasing
    with pytest.raises(ConfigError, match=re.escape(f"key 'controllers.ach_flight.airspeeds_kt' = {slow!r} must be "
                                                    "at least 2 strictly increasing airspeeds; allowed: a list of "
                                                    "numbers, each [0, 250]")):
        flight_schedule(cfg.replace({"controllers.ach_flight.airspeeds_kt": slow}))
    with pytest.raises(ConfigError, match="controllers.ach_flight.k_ft_per_rad"):   # the config layer: list length
        flight_schedule(cfg.replace({"controllers.ach_flight.k_ft_per_rad": [1.0]}))


def test_design_ach_flight_cli_reports_the_coupled_loop(capsys, tmp_path):
    assert control_main(["design-ach", "--flight", "--airspeed", "80", "--json", "--plots", str(tmp_path)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["stable"] is True
    owners = {m["owner"] for m in d["open_loop_modes"]}
    assert owners == {"aircraft", "load"}
    # the coupled loop is open-loop unstable (the load's roll-yaw mode) and the schedule's gains stabilise it
    assert any(m["real_rad_s"] > 0 and "roll-yaw" in m["name"] for m in d["open_loop_modes"])
    assert all(re < 0 for re, _ in d["closed_loop_poles"])
    assert (tmp_path / "ach_flight_root_locus_80kt.png").stat().st_size > 10_000
    assert (tmp_path / "ach_flight_bode_80kt.png").stat().st_size > 10_000


def test_design_ach_schedule_needs_flight(capsys):
    assert control_main(["design-ach", "--schedule"]) == 2
    assert "--schedule needs --flight" in capsys.readouterr().err
