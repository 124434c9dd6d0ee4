"""Modes: closed-form hover pendulum, paper weights normalisation, names, and the paper's numbers."""

import math
import tomllib

import numpy as np
import pytest

from conex_jsb.load.linearize import OUTPUTS, PAPER_OUTPUTS, linearize
from conex_jsb.analysis.modes import find_mode, l_cg_ft, modes
from conex_jsb.analysis.sweep import modal_sweep, onset_airspeed_kt
from conex_jsb.analysis.trim import slack_airspeed_kt
from conex_jsb.config import load_config
from conex_jsb.load.model import IX
from helpers import DATA_DIR

TARGETS = tomllib.loads((DATA_DIR / "paper_targets.toml").read_text())


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


@pytest.fixture(scope="module")
def modes91(cfg):
    return modes(linearize(cfg, 91.0))


def test_hover_lateral_pendulum_is_the_compound_pendulum():
    cfg = load_config("conex-2k", overrides={"rig.rear_hook_raise_in": 0.0})
    lin = linearize(cfg, 0.0)
    m = find_mode(modes(lin), "lateral pendulum")
    x = lin.x_trim
    l_ft = math.hypot(x[IX["y_ft"]], x[IX["z_ft"]])
    mass = lin.model.params.mass_slug
    w = math.sqrt(mass * 32.174 * l_ft / (cfg.load.inertia_slug_ft2[0] + mass * l_ft ** 2))
    assert m.imag_rad_s == pytest.approx(w, rel=1e-3)


def test_weights_follow_the_paper_normalisation(cfg, modes91):
    lin = linearize(cfg, 91.0)
    m = find_mode(modes91, "lateral pendulum")
    assert sum(m.weights.values()) == pytest.approx(1.0)
    assert set(m.weights) == set(PAPER_OUTPUTS)
    # recompute one ratio by hand: p (rad/s) by sqrt(g/l_cg) against phi (rad) by 1
    vals, vecs = np.linalg.eig(lin.sys.A)
    vec = vecs[:, np.argmin(np.abs(vals - m.eigenvalue))]
    y = lin.sys.C @ vec
    l_cg = l_cg_ft(lin)
    ratio = abs(y[OUTPUTS.index("p_radps")]) / math.sqrt(32.174 / l_cg) / abs(y[OUTPUTS.index("phi_rad")])
    assert m.weights["p_radps"] / m.weights["phi_rad"] == pytest.approx(ratio, rel=1e-9)
    # the paper's lateral pendulum: roll locked to the lateral hook angles. With docs/model.md's signs (phi_h > 0
    # when the load hangs right; phi > 0 right wing down) a swing about the hook axis rolls the box right
    # while it hangs left, so here they are in anti-phase; the paper's "in phase" uses the opposite hook sign.
    assert abs(((m.phases_deg["phi_fwd_rad"] - m.phases_deg["phi_rad"] + 180) % 360) - 180) > 150


def test_paper_mode_names_found_at_91kt(modes91):
    names = {m.name for m in modes91}
    for n in ("lateral cable stretching", "longitudinal cable stretching", "2nd longitudinal cable stretching",
              "roll-yaw coupled", "longitudinal pendulum", "lateral pendulum"):
        assert n in names, names
    ry = find_mode(modes91, "roll-yaw coupled")
    # diagonal cables in phase (1 with 3, 2 with 4), the pairs opposite (paper Fig. 14b)
    ph = ry.phases_deg
    d13 = abs(((ph["T1_lb"] - ph["T3_lb"] + 180) % 360) - 180)
    d12 = abs(((ph["T1_lb"] - ph["T2_lb"] + 180) % 360) - 180)
    assert d13 < 45 and d12 > 135


def _within(name, value):
    t = TARGETS[name]
    if "rel_tolerance" in t:
        return abs(value - t["paper"]) <= t["rel_tolerance"] * abs(t["paper"])
    return abs(value - t["paper"]) <= t["tolerance"]


def test_paper_lateral_pendulum_91kt(modes91):
    v = find_mode(modes91, "lateral pendulum").imag_rad_s
    assert _within("lateral_pendulum_91kt_imag_rad_s", v), v


def test_paper_longitudinal_pendulum_91kt(modes91):
    v = find_mode(modes91, "longitudinal pendulum").imag_rad_s
    assert _within("longitudinal_pendulum_91kt_imag_rad_s", v), v


def test_paper_rear_cable_slack(cfg):
    """115.4 kt on the calibrated default (paper 105, aim 15 kt; the first calibration's 121.0 missed it)."""
    v = slack_airspeed_kt(cfg)
    assert v is not None and _within("rear_cable_slack_kt", v), v


def test_paper_roll_yaw_frequency_91kt(modes91):
    """4.23 rad/s on the calibrated default (the reference preset's 3.71 missed the 15 % aim)."""
    v = find_mode(modes91, "roll-yaw coupled").imag_rad_s
    assert _within("roll_yaw_91kt_imag_rad_s", v), v


@pytest.mark.xfail(strict=True, reason="known gap, measured: our roll-yaw mode turns unstable at 65.2 kt on the "
                   "calibrated default (the first calibration's 32.1, reference preset 30.3; paper 50 kt, aim +-10 kt); a held-out number, "
                   "see docs/paper-comparison.md, Calibration")
def test_paper_roll_yaw_onset(cfg):
    sweep = modal_sweep(cfg, np.arange(0.0, 100.0 + 1e-9, 5.0))
    v = onset_airspeed_kt(cfg, "roll-yaw coupled", sweep)
    assert v is not None and _within("roll_yaw_onset_kt", v), v
