"""Calibration: target parsing (errors name the entry), recovery of a known value, the CLI contract."""

import json
import re
import subprocess
import sys

import pytest

from conex_jsb.analysis.calibrate import Target, calibrate, load_targets, measure, parse_targets
from conex_jsb.config import load_config
from conex_jsb.errors import ConfigError
from helpers import DATA_DIR, ROOT


def test_targets_file_parses_and_skips_what_is_not_a_target():
    import tomllib
    tset = parse_targets(tomllib.loads((DATA_DIR / "paper_targets.toml").read_text()))
    names = {t.name: t for t in tset.targets}
    assert set(names) == {"roll_yaw_91kt_imag_rad_s", "lateral_pendulum_91kt_imag_rad_s",
                          "longitudinal_pendulum_91kt_imag_rad_s", "rear_cable_slack_kt"}
    t = names["roll_yaw_91kt_imag_rad_s"]
    assert (t.mode, t.airspeed_kt, t.part) == ("roll_yaw", 91.0, "imag")
    assert t.tolerance == pytest.approx(0.15 * 4.40)
    assert names["rear_cable_slack_kt"].tolerance == 15.0
    assert set(tset.skipped) == {"roll_yaw_onset_kt", "lco_frequency_rad_s"}


K = "lateral_pendulum_91kt_imag_rad_s"


@pytest.mark.parametrize("entry, says", [
    ({"paper": 4.4}, f"key '{K}' = {{'paper': 4.4}} has no 'tolerance' or 'rel_tolerance'; "
                     "allowed: tolerance (0, inf) or rel_tolerance (0, inf)"),
    ({"paper": 4.4, "tolerance": -1.0}, f"key '{K}.tolerance' = -1.0 is out of range; allowed: (0, inf)"),
    ({"paper": float("nan"), "tolerance": 1.0}, f"key '{K}.paper' = nan must be a finite number"),
    ({"paper": 0.0, "rel_tolerance": 0.1}, f"key '{K}.rel_tolerance' = 0.1 times |paper| = 0.0 is no tolerance; "
                                           "allowed: a 'tolerance' in (0, inf) when paper = 0"),
    ({"paper": 4.4, "tolerence": 0.1}, f"key '{K}.tolerence' = 0.1 is unknown (did you mean '{K}.tolerance'"),
])
def test_bad_target_is_named(entry, says):
    with pytest.raises(ConfigError) as e:
        parse_targets({K: entry}, "t.toml")
    assert str(e.value).startswith(f"t.toml: {says}"), str(e.value)


def test_split_file_entries_are_checked_with_their_own_keys(tmp_path):
    bad = tmp_path / "split.toml"
    bad.write_text("[targets]\nroll_yaw_91kt = { real = 0.3, imag = 4.4, aim_real = 0.1 }\n")
    with pytest.raises(ConfigError, match=re.escape(
            "split.toml: key 'targets.roll_yaw_91kt' = {'real': 0.3, 'imag': 4.4, 'aim_real': 0.1} has no "
            "'aim_imag_fraction'; allowed: a mode target has real, imag, aim_real, aim_imag_fraction")):
        load_targets(bad)
    bad.write_text("[targets]\nrear_cable_slack_kt = { value = 105, aim = 0 }\n")
    with pytest.raises(ConfigError, match=re.escape(
            "split.toml: key 'targets.rear_cable_slack_kt.aim' = 0 is out of range; allowed: (0, inf)")):
        load_targets(bad)


def test_calibration_recovers_a_known_drag_coefficient():
    """Targets measured on the model at cd_x = 1.5: fitting from the default value finds 1.5 again."""
    truth = load_config("conex-2k", overrides={"aero.cd_x": 1.5})
    shape = [Target("longitudinal_pendulum_91kt_imag_rad_s", 0.0, 0.05, "longitudinal_pendulum", 91.0, "imag"),
             Target("rear_cable_slack_kt", 0.0, 2.0)]
    got = measure(truth, shape)
    targets = [Target(t.name, got[t.name], t.tolerance, t.mode, t.airspeed_kt, t.part) for t in shape]
    cfg = load_config("conex-2k")
    assert cfg.value("aero.cd_x") != pytest.approx(1.5, abs=0.05)
    cal = calibrate(cfg, ["aero.cd_x"], [(1.05, 2.5)], targets)
    assert cal.fitted[0] == pytest.approx(1.5, abs=0.005), cal.as_dict()
    assert cal.as_dict()["cost_after"] < 1e-3 < cal.as_dict()["cost_before"]


def test_calibrate_cli_rejects_a_bad_parameter_spec():
    r = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "calibrate", "--param", "aero.cd_x=1.05",
                        "--targets", str(DATA_DIR / "paper_targets.toml")], capture_output=True, text=True)
    assert r.returncode != 0 and "KEY=LOW:HIGH" in r.stderr, r.stderr


def test_calibrate_cli_json_on_the_paper_targets():
    r = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "calibrate", "--load", "conex-2k-reference",
                        "--param", "aero.cd_x=1.05:2.5", "--targets", str(DATA_DIR / "paper_targets.toml"), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["cost_after"] <= out["cost_before"]
    fitted = out["parameters"]["aero.cd_x"]["fitted"]
    # the reference preset's cd_x is this fit, rounded (conex_jsb/presets/conex-reference-model.toml says so)
    assert fitted == pytest.approx(load_config("conex-2k-reference").value("aero.cd_x"), abs=0.01)


def test_list_elements_can_be_calibrated_and_bad_keys_are_named():
    from conex_jsb.analysis.calibrate import _get, _overrides
    cfg = load_config("conex-2k")
    assert _get(cfg, "load.inertia_slug_ft2[2]") == cfg.load.inertia_slug_ft2[2]
    over = _overrides(cfg, ["load.inertia_slug_ft2[2]", "load.inertia_slug_ft2[0]"], [700.0, 600.0])
    assert over == {"load.inertia_slug_ft2": [600.0, cfg.load.inertia_slug_ft2[1], 700.0]}
    assert cfg.replace(over).load.inertia_slug_ft2[2] == 700.0
    with pytest.raises(ValueError, match=re.escape(
            f"key 'load.inertia_slug_ft2' = {cfg.value('load.inertia_slug_ft2')!r} has no element 7")):
        _get(cfg, "load.inertia_slug_ft2[7]")
    with pytest.raises(ValueError, match=r"key 'cable.model' = 'table' must be a number; .*only numbers can be calibrated"):
        _get(cfg, "cable.model")


def test_ach_margin_targets_parse_and_a_wrong_unit_is_named(tmp_path):
    from conex_jsb.analysis.calibrate import load_targets
    tset = load_targets(DATA_DIR / "paper_ach_targets.toml", DATA_DIR / "paper_targets.toml")
    names = {t.name: t for t in tset.targets}
    gm = names["ach_gain_margin_91kt_db"]
    assert (gm.mode, gm.airspeed_kt, gm.part, gm.value) == ("ach", 91.0, "gain_margin", 6.71)
    assert names["ach_phase_margin_91kt_deg"].tolerance == pytest.approx(0.15 * 29.7)
    assert "roll_yaw_91kt_imag_rad_s" in names                      # both files are read
    with pytest.raises(ValueError, match=r"ach_gain_margin_91kt_deg.*in db"):
        parse_targets({"ach_gain_margin_91kt_deg": {"paper": 6.0, "tolerance": 1.0}}, "t.toml")
    dup = tmp_path / "dup.toml"
    dup.write_text("[rear_cable_slack_kt]\npaper = 100.0\ntolerance = 5.0\n")
    with pytest.raises(ValueError, match=r"dup.toml: \[rear_cable_slack_kt\] is already a target in .*paper_targets"):
        load_targets(DATA_DIR / "paper_targets.toml", dup)


def test_margins_measured_are_design_ach_s():
    from conex_jsb.control.design import design_ach
    cfg = load_config("conex-2k")
    got = measure(cfg, [Target("ach_gain_margin_91kt_db", 0.0, 1.0, "ach", 91.0, "gain_margin"),
                        Target("ach_phase_margin_91kt_deg", 0.0, 1.0, "ach", 91.0, "phase_margin")])
    a = design_ach(cfg, 91.0)
    assert got == {"ach_gain_margin_91kt_db": a.gain_margin_db, "ach_phase_margin_91kt_deg": a.phase_margin_deg}


def test_side_force_fit_ships_what_the_calibration_gives():
    """configs/side-force-fit.toml is the joint fit of the side-force slope and cd_x to the paper's ACH margins
    and mode targets, rounded (the file says so). The margins jump where python-control's pick changes
    crossover; the grid start finds the basin from the docs/model.md value 0."""
    r = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "calibrate", "--load", "conex-2k-reference",
                        "--param", "aero.side_force_slope_per_rad=-2:0", "--param", "aero.cd_x=1.05:2.5",
                        "--targets", str(DATA_DIR / "paper_ach_targets.toml"),
                        "--targets", str(DATA_DIR / "paper_targets.toml"), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    shipped = load_config("conex-2k-reference", config_file=ROOT / "configs" / "side-force-fit.toml")
    for key in ("aero.side_force_slope_per_rad", "aero.cd_x"):
        assert out["parameters"][key]["fitted"] == pytest.approx(shipped.value(key), abs=0.01), out["parameters"]
    within = {row["target"]: row["within_after"] for row in out["targets"]}
    assert within["ach_gain_margin_91kt_db"] and within["ach_phase_margin_91kt_deg"], out["targets"]


def test_split_file_targets_carry_its_aims_and_hold_out_the_rest():
    from conex_jsb.analysis.calibrate import load_targets
    tset = load_targets(DATA_DIR / "calibration_split.toml")
    names = {t.name: t for t in tset.targets}
    ry = names["roll_yaw_91kt_real_rad_s"]
    assert (ry.value, ry.tolerance, ry.mode, ry.airspeed_kt, ry.part) == (0.342, 0.10, "roll_yaw", 91.0, "real")
    assert names["roll_yaw_91kt_imag_rad_s"].tolerance == pytest.approx(0.15 * 4.40)
    assert names["2nd_longitudinal_cable_stretching_91kt_imag_rad_s"].mode == "2nd_longitudinal_cable_stretching"
    assert names["rear_cable_slack_kt"].tolerance == 15 and names["ach_gain_margin_91kt_db"].tolerance == \
        pytest.approx(0.15 * 6.71)
    assert len(names) == 15
    assert all(why.startswith("held out") for why in tset.skipped.values()) and "lco_80kt_deg" in tset.skipped


def test_identifiability_names_pinned_free_and_correlated_parameters():
    """Closed form: residuals r = J u with J's columns (a pinned parameter, a free one, two that only their sum
    moves)."""
    import numpy as np
    from conex_jsb.analysis.calibrate import identifiability
    jac = np.array([[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 2.0, 2.0001], [50.0, 0.0, 0.0, 0.0]])
    out = identifiability(jac, ["a", "b", "c", "d"], [(0.0, 1.0)] * 4, np.array([0.5, 0.5, 0.5, 1.0]))
    p = out["parameters"]
    assert p["a"]["verdict"] == "pinned" and p["a"]["sd_of_range"] == pytest.approx(1 / 50)
    assert p["b"]["verdict"] == "free" and p["d"]["at_bound"] == "high"
    assert [(q["a"], q["b"]) for q in out["correlated_pairs"]] == [("c", "d")]
    assert out["correlated_pairs"][0]["correlation"] < -0.9


def test_spec_runs_a_seeded_global_stage_and_a_bad_spec_is_named(tmp_path):
    from conex_jsb.analysis.calibrate import read_spec, run_spec
    spec = tmp_path / "s.toml"
    spec.write_text(f"""[calibration]
load = "conex-2k-reference"
targets = ["{(DATA_DIR / 'paper_targets.toml').as_posix()}"]
method = "lhs"
starts = 6
local_starts = 2
seed = 3
[parameters]
"aero.cd_x" = [1.05, 2.5]
""")
    a, b = run_spec(read_spec(spec)), run_spec(read_spec(spec))
    assert a.fitted == b.fitted and a.global_points == 6 and len(a.local_fits) == 2
    assert a.fitted[0] == pytest.approx(load_config("conex-2k-reference").aero.cd_x, abs=0.01)
    bad = tmp_path / "bad.toml"
    bad.write_text('[calibration]\ntargets = ["x.toml"]\n[parameters]\n"aero.cd_x" = [2.0, 1.0]\n')
    with pytest.raises(ValueError, match=r"bad.toml: key 'parameters.aero.cd_x' = \[2.0, 1.0\] must have low < high"):
        read_spec(bad)
