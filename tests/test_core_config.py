"""Configuration: presets with provenance, overrides, and errors that name key, value and allowed range."""

import json
import re
import subprocess
import sys
from importlib import resources

import pytest

from conex_jsb.cli import main
from conex_jsb.config import ConfigError, load_config

PROVENANCE = re.compile(r"#.*\b(paper|public|estimate|choice)\b")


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
