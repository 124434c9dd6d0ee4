"""The calibrated defaults against calibration_split_revised.toml, the split they are fitted on
(configs/calibration-revised-physical.toml): every target and every held-out number is a test with the file's aim; a
miss is a strict xfail whose reason carries the measured number (docs/calibration.md and docs/paper-comparison.md,
"Calibration", explain each). The calibration's final stage is reproducible from the shipped values."""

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

SPLIT_FILE = DATA_DIR / "calibration_split_revised.toml"
SPLIT = tomllib.loads(SPLIT_FILE.read_text())
HELD = SPLIT["held_out"]
TARGETS = {t.name: t for t in load_targets(SPLIT_FILE).targets}
SPEC = read_spec(ROOT / "configs" / "calibration-revised-physical.toml")
SHIPPED = json.loads((ROOT / "docs" / "calibration-revised-physical.json").read_text())
# the choices the fit was run with: its spec's [fixed] and its --config (the model-scale time base)
SHIPPED_CHOICES = {**SPEC.fixed, **{"aero.unsteady_yaw.time_base": "model-scale"}}


@pytest.mark.parametrize("name", ["calibration_split.toml", "calibration_split_revised.toml"])
def test_the_split_copy_is_the_reference_file_unchanged(name):
    """Each copy (the 2026-12-25 revision, which the shipped presets are fitted on, and the 2026-12-17 split that
    configs/calibration.toml, the first calibration, fitted) carries the reference file's sha256 in its header; the
    part below the header still has it (and so does the team's reference file, where a checkout has it beside it)."""
    *header, body = (DATA_DIR / name).read_bytes().split(b"\n", 3)
    recorded = header[2].decode().lstrip("# ").strip()
    assert re.fullmatch(r"[0-9a-f]{64}", recorded), header
    assert hashlib.sha256(body).hexdigest() == recorded
    shared = ROOT.parent / "shared" / "reference" / name
    assert not shared.exists() or hashlib.sha256(shared.read_bytes()).hexdigest() == recorded


def test_held_out_numbers_are_not_targets():
    assert not set(HELD) & {n.rsplit("_real", 1)[0].rsplit("_imag", 1)[0] for n in TARGETS}
    assert set(SPEC.targets) == {ROOT / "configs" / ".." / "tests" / "data" / "calibration_split_revised.toml"}


# ------------------------------------------------------------------------------------------------ targets
@pytest.fixture(scope="module")
def after():
    return measure(load_config("conex-2k"), list(TARGETS.values()))


# Measured on the calibrated default (docs/calibration.md says why it misses).
TARGET_MISSES: dict[str, str] = {
    "lateral_pendulum_91kt_real_rad_s": "measured -0.0315 1/s (paper 0.003, aim 0.03): the side-force slope that "
                                        "the ACH margins need damps the lateral pendulum",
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
    for key, choice in SHIPPED_CHOICES.items():
        assert cfg.value(key) == choice, key
    # the shared values are the 4K's too; its own inertia derives from the 2K's and its ballast
    c4 = load_config("conex-4k")
    for key in [*SHIPPED["parameters"], *SHIPPED_CHOICES]:
        if not key.startswith("load."):
            assert c4.value(key.split("[")[0]) == cfg.value(key.split("[")[0]), key


def test_calibration_final_stage_reruns_and_lands_on_the_shipped_presets():
    """The final (local) stage of configs/calibration-revised-physical.toml from the shipped values: its first
    Gauss-Newton step (one Jacobian of the targets, the 80 kt tunnel run in each evaluation) stays within 2 % of
    each range, and the cost there is the shipped fit's."""
    cfg = load_config("conex-2k")
    tset = load_targets(*SPEC.targets)
    cal = calibrate(cfg, SPEC.keys, SPEC.bounds, tset.targets, local_only=True, max_nfev=2)
    for key, lo_hi, fitted, start in zip(cal.keys, cal.bounds, cal.fitted, cal.start):
        assert abs(fitted - start) <= 0.02 * (lo_hi[1] - lo_hi[0]), (key, start, fitted)
    assert cal.cost(cal.after) <= cal.cost(cal.before) + 1e-9
    assert cal.cost(cal.before) == pytest.approx(SHIPPED["cost_after"], rel=0.05, abs=0.2)


# ------------------------------------------------------------------------------------------ held-out checks
@pytest.fixture(scope="module")
def lco_rows():
    cfg, c4 = load_config("conex-2k"), load_config("conex-4k")
    # the report's runs (conex-jsb report, not --quick): 200 s, the last 40 s analysed
    speeds = sorted(set(heldout.LCO_SPEEDS_KT) | set(map(float, HELD["lco_growth_with_speed"]["speeds"])))
    rows = {v: heldout.lco_run(cfg, v, 200.0, 40.0) for v in speeds}
    rows_4k = {v: heldout.lco_run(c4, v, 200.0, 40.0) for v in (80.0, 100.0)}
    return rows, rows_4k


# Measured on the calibrated default; never fitted (docs/calibration.md, docs/paper-comparison.md).
HELD_MISSES: dict[str, str] = {
    "roll_yaw_onset_kt": "measured 65.2 kt (paper 50, aim 10; the first calibration's default 32.1, reference preset "
                         "30.3): with Table 1 in model-scale seconds the roll-yaw mode turns unstable late",
    "lco_100kt_deg": "measured psi 36.1, phi 32.4 deg (paper 27 / 20 +- 35 %): the cycle fitted at 80 kt overshoots "
                     "at 100 kt, with a cable slack most of the time",
    "lco_growth_with_speed": "measured psi 0.0, 0.0, 2.6, 15.9, 14.5, 36.1 deg at 50-100 kt: falls 80 -> 90 kt, and "
                             "no cycle at 50-60 kt (onset 65 kt)",
    "lco_frequency_rad_s": "measured 2.22-4.81 rad/s (paper 2.5-4.5): 4.81 at 70 kt, 2.29 and 2.22 at 100 and 105 kt",
    "coherence_phi_ycmd_lateral_pendulum_91kt": "measured 0.55 (paper well above 0.6; the first calibration's "
                                                "default 0.42, reference preset 0.13)",
}
# The 4K ordering at 100 kt is a near tie on psi (4K 37.2 / 2K 36.1 deg; phi 21.1 / 32.4 ordered as the paper's): which
# side it lands on is not decidable, so that half is reported, not asserted; at 80 kt it is decided (below).
NEAR_TIES: dict[str, str] = {
    "conex_4k_ordering": "measured 80 kt psi 4K 9.5 / 2K 15.9, phi 4.3 / 13.5 deg (the paper's order); 100 kt psi "
                         "4K 37.2 / 2K 36.1 (a near tie, the wrong side), phi 21.1 / 32.4 deg",
}


def _held(name):
    if name in NEAR_TIES:
        return pytest.mark.xfail(strict=False, reason=NEAR_TIES[name])
    reason = HELD_MISSES.get(name)
    return pytest.mark.xfail(strict=True, reason=reason) if reason else (lambda f: f)


@_held("roll_yaw_onset_kt")
def test_held_out_roll_yaw_onset():
    c = heldout.roll_yaw_onset(load_config("conex-2k"), HELD["roll_yaw_onset_kt"])
    assert c.within, c.detail


@_held("lco_100kt_deg")
def test_held_out_lco_100kt(lco_rows):
    c = heldout.lco_amplitude("lco_100kt_deg", lco_rows[0][100.0], HELD["lco_100kt_deg"])
    assert c.within, c.detail


@_held("lco_growth_with_speed")
def test_held_out_lco_growth_with_speed(lco_rows):
    c = heldout.lco_growth(lco_rows[0], HELD["lco_growth_with_speed"])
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


def test_held_out_4k_below_2k_at_80kt(lco_rows):
    """The decided half of the 4K ordering: at 80 kt the heavier load's cycle is the smaller (paper Fig. 3)."""
    rows, rows_4k = lco_rows
    for q in ("psi", "phi"):
        assert rows_4k[80.0]["amplitude_deg"][q] < rows[80.0]["amplitude_deg"][q], (q, heldout.lco_text(rows_4k[80.0]),
                                                                                  heldout.lco_text(rows[80.0]))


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
