"""Design tools on the linear model: margins agree with the closed-loop poles, the CLI reports what the
issue asks, and the gain schedule is at least as good as the fixed paper gains."""

import json

import numpy as np
import pytest

from conex_jsb.load.linearize import linearize
from conex_jsb.config import load_config
from conex_jsb.cli import main as control_main
from conex_jsb.control.design import ach_plant, analyse_ach, root_locus
from conex_jsb.control.schedule import design_schedule
from conex_jsb.control.ach import ach_settings


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def test_gain_margins_bound_the_stable_range_of_k(cfg):
    """At 78 kt the paper's gains are stable with both gain margins finite (+8.3 / -14.5 dB on the default; at
    65 kt no gain lowers it into instability); just inside each gain margin the root locus is stable, just outside
    it is not. This ties python-control's margins to the poles."""
    s = ach_settings(cfg)
    plant = ach_plant(linearize(cfg, 78.0).sys, s.measurement)
    a = analyse_ach(s, plant, 78.0)
    assert a.stable and np.isfinite(a.gain_margin_up_db) and np.isfinite(a.gain_margin_down_db)
    k_up = s.k_ft_per_rad * 10 ** (a.gain_margin_up_db / 20)
    k_dn = s.k_ft_per_rad * 10 ** (a.gain_margin_down_db / 20)
    loci = root_locus(s, plant, np.array([0.97 * k_dn, 1.03 * k_dn, 0.97 * k_up, 1.03 * k_up]))
    worst = loci.real.max(axis=1)
    assert worst[0] > 0 and worst[1] < 0 and worst[2] < 0 and worst[3] > 0, worst
    poles = np.array([complex(*p) for p in a.closed_loop_poles])
    zeta = -poles.real / np.abs(poles)
    assert a.min_damping_ratio == pytest.approx(zeta[np.abs(poles.imag) > 1e-6].min())


def test_design_ach_cli_json(cfg, capsys):
    assert control_main(["design-ach", "--load", "conex-2k", "--airspeed", "91", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("gain_margin_db", "phase_margin_deg", "closed_loop_poles", "min_damping_ratio"):
        assert key in out, key
    assert (out["k_ft_per_rad"], out["zeta"], out["omega_rad_s"]) == (23.3, 0.64, 3.35)
    assert out["min_damping_ratio"] == pytest.approx(min(
        -re / abs(complex(re, im)) for re, im in out["closed_loop_poles"] if abs(im) > 1e-6))
    assert out["stable"] == all(re < 0 for re, _ in out["closed_loop_poles"])


def test_design_ach_cli_error_names_the_value(capsys):
    assert control_main(["design-ach", "--airspeed", "-5"]) == 2
    assert "key '--airspeed' = -5.0 is out of range; allowed: [0, 250]" in capsys.readouterr().err


def test_schedule_is_never_worse_than_the_paper_gains():
    """On the reference preset, where the paper's gains leave our 91 kt lateral pendulum unstable (on the
    calibrated default they do not: min damping +0.043 at 91 kt, measured)."""
    cfg = load_config("conex-2k-reference")
    sched = design_schedule(cfg, airspeeds_kt=[65.0, 91.0])
    for row, design in zip(sched.table(), sched.designs):
        assert row["schedule_min_damping"] >= row["paper_min_damping"] - 1e-9, row
        assert design.feasible, row   # margins floors and hook limits met
    # where the paper gains are weak (our 91 kt: the lateral pendulum left unstable) the schedule is better
    assert sched.table()[1]["schedule_min_damping"] > 0 > sched.table()[1]["paper_min_damping"]
    k, z, w = sched.gains_at(78.0)
    assert min(d.k_ft_per_rad for d in sched.designs) <= k <= max(d.k_ft_per_rad for d in sched.designs)
