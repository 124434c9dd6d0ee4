"""Configuration: presets with provenance, overrides, and errors that name key, value and allowed range."""

import json
import re
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

from conex_jsb.cli import main
from conex_jsb.config import ConfigError, load_config

PROVENANCE = re.compile(r"#.*\b(paper|public|estimate|choice|calibrated)\b")


def _preset_lines():
    for path in resources.files("conex_jsb.presets").iterdir():
        if path.name.endswith(".toml"):
            for n, line in enumerate(path.read_text().splitlines(), start=1):
                yield path.name, n, line


def test_every_preset_value_has_provenance():
    """Each `key = value` line (or its section header, for a block) says paper / public / estimate / choice."""
    missing = []
    header_ok = False
    for name, n, line in _preset_lines():
        s = line.strip()
        if s.startswith("["):
            header_ok = bool(PROVENANCE.search(s))
            continue
        if "=" in s and not s.startswith("#") and not PROVENANCE.search(s) and not header_ok:
            missing.append(f"{name}:{n}: {s}")
    assert not missing, "values without provenance:\n" + "\n".join(missing)


def test_presets_match_the_reference_values():
    cfg = load_config("conex-2k")
    assert cfg.load.weight_lb == 2400.0 and load_config("conex-4k").load.weight_lb == 4400.0
    assert cfg.rig.hook_separation_in == 160.0 and cfg.rig.rear_hook_raise_in == 26.0
    assert cfg.aero.unsteady_yaw.a0_per_deg == 0.4322e-2
    assert cfg.section("controllers.ach_lagged_roll")["k_ft_per_rad"] == 23.3


def test_partial_file_overrides(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[rig]\ncable_length_ft = 15.0\n[load]\nweight_lb = 3000.0\n")
    cfg = load_config("conex-2k", f)
    assert cfg.rig.cable_length_ft == 15.0 and cfg.load.weight_lb == 3000.0
    assert cfg.rig.hook_separation_in == 160.0  # untouched


@pytest.mark.parametrize("text, expect", [
    ("[rig]\ncable_lenght_ft = 16.0\n", ["'rig.cable_lenght_ft'", "unknown", "did you mean 'rig.cable_length_ft'"]),
    ("[rig]\ncable_length = 16.0\n", ["'rig.cable_length'", "no unit", "'rig.cable_length_ft'"]),
    ("[rig]\ncable_length_ft = -16.0\n", ["'rig.cable_length_ft'", "-16.0", "allowed: (0, inf)"]),
    ("[load]\nweight_lb = -2400.0\n", ["'load.weight_lb'", "-2400.0", "allowed: (0, inf)"]),
    ("[load]\nweight_lb = nan\n", ["'load.weight_lb'", "nan", "finite"]),
    ("[cable]\ndamping_lb_s_ft = inf\n", ["'cable.damping_lb_s_ft'", "inf", "finite"]),
    ("[load]\ninertia_slug_ft2 = [1.0, 2.0]\n", ["'load.inertia_slug_ft2'", "3 elements"]),
    ("[cable]\nmodel = \"steel\"\n", ["'cable.model'", "steel", "linear, table, hysteretic"]),
    ("[cable]\ntable_strain_pct = [0.0, 2.0, 1.0]\ntable_tension_lb = [0.0, 1.0, 2.0]\n",
     ["'cable.table_strain_pct[2]'", "strictly increasing"]),
    ("[wings]\nspan_ft = 3.0\n", ["'[wings]'", "unknown"]),
])
def test_bad_config_errors_name_key_value_and_range(tmp_path, text, expect):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config("conex-2k", f)
    for piece in expect:
        assert piece in str(err.value), str(err.value)


def test_cli_bad_config_leaves_no_output(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[rig]\ncable_length_ft = -1.0\n")
    out = tmp_path / "run.csv"
    code = main(["tunnel", "--config", str(f), "--duration", "1", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert "'rig.cable_length_ft' = -1.0" in err and "allowed" in err
    assert list(tmp_path.iterdir()) == [f]


def test_config_show_json_is_the_effective_schema(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[aero.unsteady_yaw]\nb1_s = 0.2\n")
    res = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "config", "show", "--load", "conex-4k",
                          "--config", str(f), "--json"], capture_output=True, text=True, check=True)
    tree = json.loads(res.stdout)
    assert tree["load"]["weight_lb"] == 4400.0
    assert tree["aero"]["unsteady_yaw"]["b1_s"] == 0.2
    assert tree["rig"]["cable_length_ft"] == 16.0
    assert load_config("conex-4k", overrides={"aero.unsteady_yaw.b1_s": 0.2}).to_dict() == tree


@pytest.mark.parametrize("override, words", [
    ({"aero.side_force_slope_per_rad": 0.1}, ["'aero.side_force_slope_per_rad' = 0.1", "[-2, 0]"]),
    ({"aero.side_force_slope_per_rad": -2.5}, ["'aero.side_force_slope_per_rad' = -2.5", "[-2, 0]"]),
    ({"aero.l_ref_ft": 11.0}, ["'aero.s_ref_ft2 * aero.l_ref_ft' = 396.0", "[216, 384]"]),
    ({"aero.s_ref_ft2": 36.0, "aero.l_ref_ft": 5.0}, ["180", "[216, 384]"]),
    ({"aero.cd_y": 0.5}, ["'aero.cd_y' = 0.5", "[0.8, 2.5]"]),
    ({"cable.curve_exponent": 0.9}, ["'cable.curve_exponent' = 0.9", "[1, 4]"]),
    ({"cable.curve": "spline"}, ["'cable.curve'", "table, power"]),
    ({"aero.unsteady_yaw.scaling": "squared"}, ["'aero.unsteady_yaw.scaling'", "consistent, printed"]),
    ({"cable.curve": "power", "cable.table_tension_lb": [0.0, 1.0]}, ["'cable.table_tension_lb'", "disagrees"]),
])
def test_model_md_bounds_of_the_calibrated_estimates_are_one_line_errors(override, words):
    with pytest.raises(ConfigError) as e:
        load_config("conex-2k", overrides=override)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_power_cable_curve_is_shown_as_its_strain_tension_points():
    """The stiffening family T = T_ref (eps/eps_ref)^n: the effective tree holds the points it gives (what
    `config show --json` prints), monotone and stiffening; the reference table is the family at n = 1.5."""
    ref = load_config("conex-2k-reference")
    fam = load_config("conex-2k-reference", overrides={"cable.curve": "power", "cable.curve_tension_at_ref_lb": 652.2,
                                                       "cable.curve_reference_strain_pct": 3.0,
                                                       "cable.curve_exponent": 1.5})
    np.testing.assert_allclose(fam.cable.table_tension_lb, ref.cable.table_tension_lb, rtol=2e-3)
    stiff = fam.replace({"cable.curve_exponent": 2.0, "cable.curve_tension_at_ref_lb": 900.0})
    t, e = np.array(stiff.to_dict()["cable"]["table_tension_lb"]), np.array(stiff.cable.table_strain_pct)
    np.testing.assert_allclose(t, 900.0 * (e / 3.0) ** 2.0)
    slope = np.diff(t) / np.diff(e)
    assert np.all(np.diff(t) > 0) and np.all(np.diff(slope) > 0)
    # the shown tree runs as a table model with the same numbers (an independent simulator needs only it)
    again = load_config("conex-2k", overrides={"cable.curve": "table",
                                               "cable.table_strain_pct": list(map(float, e)),
                                               "cable.table_tension_lb": list(map(float, t))})
    np.testing.assert_array_equal(again.cable.table_tension_lb, stiff.cable.table_tension_lb)


def test_reference_presets_hold_the_uncalibrated_values():
    for load in ("conex-2k", "conex-4k"):
        ref = load_config(f"{load}-reference")
        assert ref.load_name == f"{load}-reference"
        assert ref.load.weight_lb == load_config(load).load.weight_lb
        assert ref.aero.cd_x == 1.88 and ref.aero.side_force_slope_per_rad == 0.0
        assert ref.aero.s_ref_ft2 * ref.aero.l_ref_ft == 288.0 and ref.cable.curve == "table"
        assert ref.aero.unsteady_yaw.scaling == "consistent" and ref.cable.damping_lb_s_ft == 25.0
        assert list(ref.cable.table_tension_lb) == [0.0, 44.4, 125.5, 355.0, 652.0, 1004.0, 1403.0, 1845.0, 2840.0,
                                                    3969.0]


def test_a_table_given_without_naming_the_curve_is_used_as_given():
    pts = {"cable.table_strain_pct": [0.0, 1.0, 5.0], "cable.table_tension_lb": [0.0, 300.0, 2000.0]}
    cfg = load_config("conex-2k", overrides=pts)
    assert load_config("conex-2k").cable.curve == "power" and cfg.cable.curve == "table"
    assert list(cfg.cable.table_tension_lb) == [0.0, 300.0, 2000.0]


def test_4k_is_the_calibrated_2k_with_a_ballast_slab():
    """The 4K's c.g. and inertia follow the 2K preset: a point cloud of the slab plus the 2K's own inertia,
    summed about the combined c.g. without the parallel-axis formula, gives the same numbers."""
    c2, c4 = load_config("conex-2k"), load_config("conex-4k")
    g, box = c2.environment.g_ft_s2, c2.box
    m0, mb = c2.load.weight_lb / g, (c4.load.weight_lb - c2.load.weight_lb) / g
    h = 0.085                                               # conex-4k.toml's ballast.thickness_ft
    n = 40
    ax = [(np.arange(n) + 0.5) / n - 0.5]
    x, y, z = np.meshgrid(ax[0] * box.length_ft, ax[0] * box.width_ft, box.height_ft / 2 - h + (ax[0] + 0.5) * h)
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    w = mb / len(pts)
    z0 = c2.load.cg_below_centre_ft
    zc = (m0 * z0 + mb * pts[:, 2].mean()) / (m0 + mb)
    assert c4.load.cg_below_centre_ft == pytest.approx(zc, rel=1e-9)
    d = pts - [0.0, 0.0, zc]
    slab = w * np.array([np.sum(d[:, 1] ** 2 + d[:, 2] ** 2), np.sum(d[:, 0] ** 2 + d[:, 2] ** 2),
                         np.sum(d[:, 0] ** 2 + d[:, 1] ** 2)])
    body = c2.load.inertia_slug_ft2 + m0 * (z0 - zc) ** 2 * np.array([1.0, 1.0, 0.0])
    np.testing.assert_allclose(c4.load.inertia_slug_ft2, body + slab, rtol=1e-3)
    assert np.all(c4.load.inertia_slug_ft2 > c2.load.inertia_slug_ft2)   # ballast never lowers an inertia
    assert load_config("conex-4k-reference").load.inertia_slug_ft2.tolist() == [1190.0, 1550.0, 1450.0]


TOE = {"cable.curve": "power-toe", "cable.curve_toe_tension_lb": 100.0, "cable.curve_toe_strain_pct": 2.0}


def test_power_toe_cable_curve_keeps_the_power_curve_above_its_toe():
    """The soft toe: below T_toe a steeper power of strain, above it the default power curve moved by the toe
    strain (same slope at a given tension), slope continuous at the join, monotone and stiffening; `config show`
    holds its strain/tension points, and they run as a table with the same numbers."""
    base = load_config("conex-2k")
    toe = load_config("conex-2k", overrides=TOE)
    c = base.cable
    e, t = np.array(toe.to_dict()["cable"]["table_strain_pct"]), np.array(toe.to_dict()["cable"]["table_tension_lb"])
    np.testing.assert_array_equal(e, toe.cable.table_strain_pct)
    t_ref, e_ref, n = (base.value(f"cable.{k}") for k in ("curve_tension_at_ref_lb", "curve_reference_strain_pct",
                                                        "curve_exponent"))
    upper = t > 100.0 + 1e-9
    np.testing.assert_allclose(t[upper], t_ref * ((e[upper] - 2.0) / e_ref) ** n, rtol=1e-12)
    # the default's points above the toe tension (from 2 %, 117.3 lb: below every trim tension at 80-100 kt)
    # reappear 2 % later
    above = np.asarray(c.table_tension_lb) > TOE["cable.curve_toe_tension_lb"]
    np.testing.assert_allclose(t[-above.sum():], c.table_tension_lb[above], rtol=1e-12)
    np.testing.assert_allclose(e[-above.sum():], c.table_strain_pct[above] + 2.0, rtol=1e-12)
    slope = np.diff(t) / np.diff(e)
    assert np.all(np.diff(t) > 0) and np.all(np.diff(slope) > -1e-9 * slope[1:])
    j = int(np.argmin(np.abs(t - 100.0)))                   # the join: chords on both sides near the power slope
    e_p = e_ref * (100.0 / t_ref) ** (1 / n)
    assert slope[j - 1] == pytest.approx(n * 100.0 / e_p, rel=0.05) and slope[j] >= slope[j - 1]
    assert toe.replace({"aero.cd_x": 1.7}).cable.table_strain_pct.tolist() == e.tolist()   # derived once, stable
    zero = load_config("conex-2k", overrides={**TOE, "cable.curve_toe_strain_pct": 0.0})
    np.testing.assert_allclose(zero.cable.table_tension_lb,
                               t_ref * (zero.cable.table_strain_pct / e_ref) ** n, rtol=1e-12)   # no toe: the power
    again = load_config("conex-2k", overrides={"cable.curve": "table", "cable.table_strain_pct": e.tolist(),
                                               "cable.table_tension_lb": t.tolist()})
    np.testing.assert_array_equal(again.cable.table_tension_lb, toe.cable.table_tension_lb)


@pytest.mark.parametrize("override, words", [
    ({**TOE, "cable.curve_toe_strain_pct": 6.0}, ["'cable.curve_toe_strain_pct' = 6.0", "[0, 5]"]),
    ({**TOE, "cable.curve_toe_tension_lb": 0.0}, ["'cable.curve_toe_tension_lb' = 0.0", "(0, 2000]"]),
    ({**TOE, "cable.table_strain_pct": [0.0, 1.0]}, ["'cable.table_strain_pct'", "power-toe"]),
])
def test_power_toe_bad_values_are_one_line_errors(override, words):
    with pytest.raises(ConfigError) as e:
        load_config("conex-2k", overrides=override)
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg
