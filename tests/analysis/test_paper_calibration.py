"""The calibrated defaults against calibration_split.toml: every target and every held-out number is a test
with the file's aim; a miss is a strict xfail whose reason carries the measured number (docs/paper-comparison.md,
"Calibration", explains each). The calibration itself is reproducible from the shipped values."""

import hashlib
import json
import re
import tomllib

import numpy as np
import pytest

from conex_jsb.analysis import heldout
from conex_jsb.analysis.calibrate import _get, calibrate, load_targets, measure, read_spec
from conex_jsb.config import load_config
from helpers import DATA_DIR, ROOT

SPLIT_FILE = DATA_DIR / "calibration_split.toml"
SPLIT = tomllib.loads(SPLIT_FILE.read_text())
HELD = SPLIT["held_out"]
TARGETS = {t.name: t for t in load_targets(SPLIT_FILE).targets}
SPEC = read_spec(ROOT / "configs" / "calibration.toml")
SHIPPED = json.loads((ROOT / "docs" / "calibration.json").read_text())


@pytest.mark.parametrize("name", ["calibration_split.toml", "calibration_split_revised.toml"])
def test_the_split_copy_is_the_reference_file_unchanged(name):
    """Each copy (the split the shipped presets were fitted on, and the 2026-12-25 revision that the revised
    calibration specs fit on) carries the reference file's sha256 in its header; the part below the header still
    has it (and so does the team's reference file, where a checkout has it beside it)."""
    *header, body = (DATA_DIR / name).read_bytes().split(b"\n", 3)
    recorded = header[2].decode().lstrip("# ").strip()
    assert re.fullmatch(r"[0-9a-f]{64}", recorded), header
    assert hashlib.sha256(body).hexdigest() == recorded
    shared = ROOT.parent / "shared" / "reference" / name
    assert not shared.exists() or hashlib.sha256(shared.read_bytes()).hexdigest() == recorded


def test_held_out_numbers_are_not_targets():
    assert not set(HELD) & {n.rsplit("_real", 1)[0].rsplit("_imag", 1)[0] for n in TARGETS}
    assert set(SPEC.targets) == {ROOT / "configs" / ".." / "tests" / "data" / "calibration_split.toml"}


# ------------------------------------------------------------------------------------------------ targets
@pytest.fixture(scope="module")
def after():
    return measure(load_config("conex-2k"), list(TARGETS.values()))


# Measured on the calibrated default (docs/paper-comparison.md, "Calibration", says why each misses).
TARGET_MISSES: dict[str, str] = {
    "roll_yaw_91kt_real_rad_s": "measured 0.026 1/s (paper 0.342, aim 0.10): the best bounded fit trades it for "
                                "the cable-stretching damping and the roll-yaw frequency (the front reaches 0.34 "
                                "with zero cable damping, stretching modes undamped and roll-yaw at 6.1 rad/s)",
    "lateral_pendulum_91kt_real_rad_s": "measured -0.0305 1/s (paper 0.003, aim 0.03): the side-force slope that "
                                        "the ACH margins need damps the lateral pendulum",
    "2nd_longitudinal_cable_stretching_91kt_real_rad_s": "measured -0.660 1/s (paper -1.49, aim 0.7)",
    "2nd_longitudinal_cable_stretching_91kt_imag_rad_s": "measured 12.05 rad/s (paper 9.88, aim 1.98)",
    "rear_cable_slack_kt": "measured 121.0 kt (paper 105, aim 15): cd_x is pulled down by the cable curve's "
                           "stiffness (correlated) and the ACH margins",
}


def _target_param(name):
    reason = TARGET_MISSES.get(name)
    return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=reason)) if reason else name


def test_each_target_on_the_defaults_is_within_its_aim_or_listed(after):
    """The list of misses is the measured one: nothing in it passes, nothing outside it fails."""
    misses = {n for n, t in TARGETS.items() if not abs(after[n] - t.value) <= t.tolerance}
    assert misses == set(TARGET_MISSES), {n: after[n] for n in misses ^ set(TARGET_MISSES)}


@pytest.mark.parametrize("name", [_target_param(n) for n in TARGETS])
def test_target(after, name):
    t = TARGETS[name]
    assert abs(after[name] - t.value) <= t.tolerance, f"{name}: {after[name]:.4g} (paper {t.value}, aim {t.tolerance:.3g})"


# ------------------------------------------------------------------------------------------ reproducible
def test_presets_hold_the_shipped_calibration_rounded():
    cfg = load_config("conex-2k")
    for key, p in SHIPPED["parameters"].items():
        assert _get(cfg, key) == pytest.approx(p["fitted"], rel=5e-3), key
    # the shared values are the 4K's too; its own inertia is its own estimate
    c4 = load_config("conex-4k")
    for key in SHIPPED["parameters"]:
        if not key.startswith("load."):
            assert _get(c4, key) == _get(cfg, key), key


def test_calibration_final_stage_reruns_from_the_presets():
    """The final (local) stage from the shipped values stays there and gives the shipped cost."""
    cfg = load_config("conex-2k")
    tset = load_targets(*SPEC.targets)
    cal = calibrate(cfg, SPEC.keys, SPEC.bounds, tset.targets, local_only=True)
    for key, lo_hi, fitted, start in zip(cal.keys, cal.bounds, cal.fitted, cal.start):
        assert abs(fitted - start) <= 0.02 * (lo_hi[1] - lo_hi[0]), (key, start, fitted)
    assert cal.cost(cal.after) <= cal.cost(cal.before) + 1e-9
    assert cal.cost(cal.before) == pytest.approx(SHIPPED["cost_after"], rel=0.05, abs=0.2)


# ------------------------------------------------------------------------------------------ held-out checks
@pytest.fixture(scope="module")
def lco_rows():
    cfg, c4 = load_config("conex-2k"), load_config("conex-4k")
    # the report's runs (conex-jsb report, not --quick): 200 s, the last 40 s analysed
    rows = {v: heldout.lco_run(cfg, v, 200.0, 40.0) for v in heldout.LCO_SPEEDS_KT}
    rows_4k = {v: heldout.lco_run(c4, v, 200.0, 40.0) for v in (80.0, 100.0)}
    return rows, rows_4k


# Measured on the calibrated default; never fitted (docs/paper-comparison.md, "Calibration").
HELD_MISSES: dict[str, str] = {
    "roll_yaw_onset_kt": "measured 32.1 kt (paper 50, aim 10; reference preset 30.3): the roll-yaw mode is "
                         "unstable from low speed but grows slowly (0.026 1/s at 91 kt)",
    "lco_80kt_deg": "measured psi 3.9, phi 2.3 deg (paper 20 / 15 +- 35 %; reference preset 7.3 / 4.7): the "
                    "stiffer calibrated cable curve and the side-force slope shrink the LCO",
    "lco_100kt_deg": "measured psi 2.0, phi 1.6 deg (paper 27 / 20 +- 35 %; reference preset 3.5 / 3.9)",
    "conex_4k_ordering": "measured 80 kt psi 4K 8.4 / 2K 3.9 deg, 100 kt psi 4K 6.4 / 2K 2.0 deg (phi 2.9 / 2.3, "
                         "3.3 / 1.6; 4K inertia from the 2K plus ballast; before, with the earlier 4K estimate: "
                         "psi 6.6 and 4.4): the 4K's LCO is the larger, the paper's the smaller",
    "coherence_phi_ycmd_lateral_pendulum_91kt": "measured 0.42 (paper well above 0.6; reference preset 0.13)",
}


def _held(name):
    reason = HELD_MISSES.get(name)
    return pytest.mark.xfail(strict=True, reason=reason) if reason else (lambda f: f)


@_held("roll_yaw_onset_kt")
def test_held_out_roll_yaw_onset():
    c = heldout.roll_yaw_onset(load_config("conex-2k"), HELD["roll_yaw_onset_kt"])
    assert c.within, c.detail


@_held("lco_80kt_deg")
def test_held_out_lco_80kt(lco_rows):
    c = heldout.lco_amplitude("lco_80kt_deg", lco_rows[0][80.0], HELD["lco_80kt_deg"])
    assert c.within, c.detail


@_held("lco_100kt_deg")
def test_held_out_lco_100kt(lco_rows):
    c = heldout.lco_amplitude("lco_100kt_deg", lco_rows[0][100.0], HELD["lco_100kt_deg"])
    assert c.within, c.detail


@_held("lco_frequency_rad_s")
def test_held_out_lco_frequency_band(lco_rows):
    c = heldout.lco_frequency(list(lco_rows[0].values()), HELD["lco_frequency_rad_s"])
    assert c.within, c.detail


@_held("theta_fwd_change_0_105kt_deg")
def test_held_out_theta_fwd_trend():
    c = heldout.theta_fwd_change(load_config("conex-2k"), HELD["theta_fwd_change_0_105kt_deg"])
    assert c.within, c.detail


@_held("conex_4k_ordering")
def test_held_out_4k_below_2k(lco_rows):
    c = heldout.conex_4k_ordering(*lco_rows)
    assert c.within, c.detail


@_held("coherence_phi_ycmd_lateral_pendulum_91kt")
def test_held_out_coherence_at_the_lateral_pendulum():
    c = heldout.coherence_at_lateral_pendulum(load_config("conex-2k"),
                                              HELD["coherence_phi_ycmd_lateral_pendulum_91kt"], 200.0)
    assert c.within, c.detail


def test_lco_runs_seed_and_settle(lco_rows):
    """The held-out LCO numbers come from runs that really oscillate (the seed took) at the paper's speeds."""
    rows, _ = lco_rows
    assert max(rows[80.0]["amplitude_deg"]["psi"], rows[80.0]["amplitude_deg"]["phi"]) > 1.0
    assert np.isfinite(rows[100.0]["lco_frequency_rad_s"])
