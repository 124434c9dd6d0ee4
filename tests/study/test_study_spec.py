"""Study files are validated like any config: every error names the key, the value and what is allowed."""

import re
import textwrap

import pytest

from conex_jsb.study.spec import StudyError, load_study, parse_study


def _study(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(textwrap.dedent(text))
    return load_study(p)


BASE = """
[study]
name = "t"
seed = 1
samples = 3
[run]
duration_s = 10
[grid]
"run.airspeed_kt" = [60, 80]
"rig.cable_length_ft" = [12.0, 16.0]
[random]
"load.weight_lb" = { dist = "uniform", low = 2000, high = 4000 }
"run.perturb.psi_deg" = { dist = "normal", mean = 0, std = 2, low = -5, high = 5 }
"""


def test_expansion_is_grid_times_seeded_draws(tmp_path):
    s = _study(tmp_path, BASE)
    cases = s.cases()
    assert s.n_cases() == len(cases) == 2 * 2 * 3
    assert [c.case_id for c in cases] == list(range(12))
    assert cases == _study(tmp_path, BASE).cases()  # deterministic
    assert {c.params["run.airspeed_kt"] for c in cases} == {60, 80}
    assert all(2000 <= c.params["load.weight_lb"] <= 4000 for c in cases)
    assert all(-5 <= c.params["run.perturb.psi_deg"] <= 5 for c in cases)
    other = _study(tmp_path, BASE.replace("seed = 1", "seed = 2")).cases()
    assert [c.params["load.weight_lb"] for c in other] != [c.params["load.weight_lb"] for c in cases]
    cfg = s.case_config(cases[5])
    assert cfg.load.weight_lb == pytest.approx(cases[5].params["load.weight_lb"])
    assert cfg.rig.cable_length_ft == cases[5].params["rig.cable_length_ft"]
    run = s.case_run(cases[5])
    assert run["airspeed_kt"] == cases[5].params["run.airspeed_kt"]
    assert run["perturb"]["psi_deg"] == cases[5].params["run.perturb.psi_deg"]


def test_fingerprint_ignores_name_but_not_values(tmp_path):
    a = _study(tmp_path, BASE)
    assert a.fingerprint() == _study(tmp_path, BASE.replace('name = "t"', 'name = "u"')).fingerprint()
    assert a.fingerprint() != _study(tmp_path, BASE.replace("[60, 80]", "[60, 81]")).fingerprint()


@pytest.mark.parametrize("edit, expect", [
    (("duration_s = 10", "duration_s = -1"), ["run.duration_s", "-1", "(0, 3600]"]),
    (("duration_s = 10", "duration_s = \"long\""), ["run.duration_s", "'long'", "number"]),
    (("duration_s = 10", "duraton_s = 10"), ["run.duraton_s", "did you mean 'run.duration_s'", "allowed in [run]"]),
    (('name = "t"', 'name = "t"\nkind = "wind"'), ["study.kind", "'wind'", "tunnel, modal, flight"]),
    (("samples = 3", "samples = 0"), ["study.samples", "0", "[1,"]),
    (("[60, 80]", "[60, 300]"), ["run.airspeed_kt", "300", "[0, 250]"]),
    (("[12.0, 16.0]", "[12.0, -16.0]"), ["rig.cable_length_ft", "-16", "allowed"]),
    (('"rig.cable_length_ft"', '"rig.cable_lenght_ft"'), ["rig.cable_lenght_ft", "unknown", "cable_length_ft"]),
    (('dist = "uniform"', 'dist = "gauss"'), ["load.weight_lb.dist", "'gauss'", "uniform, loguniform, normal"]),
    (("low = 2000, high = 4000", "low = 4000, high = 2000"), ["load.weight_lb.high' = 2000.0 must be greater than", "(4000, inf)"]),
    (("low = 2000, high = 4000", "low = -2000, high = 4000"), ["load.weight_lb", "-2000", "allowed"]),
    (("duration_s = 10", "duration_s = 10\nairspeed_end_kt = 90\nramp_start_s = 8\nramp_end_s = 5"),
     ["run.ramp_end_s' = 5.0 must be greater than 'run.ramp_start_s' = 8.0", "(8, inf)"]),
    (('"run.airspeed_kt" = [60, 80]', '"run.airspeed_kt" = []'), ["grid.run.airspeed_kt' = []", "non-empty list"]),
    (("seed = 1\n", ""), ["study.seed", "missing"]),
    (("psi_deg", "psi_furlong"), ["run.perturb.psi_furlong", "unit"]),
    (("[random]", "[metrics]\nkeep = [\"min_damping\"]\n[random]"), ["metrics.keep", "'min_damping'", "tunnel"]),
    (("[random]", "[metrics]\nkeep = [\"slack_onset_kt\"]\n[random]"), ["slack_onset_kt", "run.airspeed_end_kt"]),
    (("[random]", "[extra]\n[random]"), ["[extra]", "allowed sections"]),
])
def test_errors_name_key_value_and_range(tmp_path, edit, expect):
    text = BASE.replace(*edit)
    assert text != BASE
    with pytest.raises(StudyError) as info:
        _study(tmp_path, text)
    msg = str(info.value)
    assert "s.toml" in msg
    for piece in expect:
        assert piece in msg, f"{piece!r} not in: {msg}"


def test_config_file_and_base_overrides(tmp_path):
    (tmp_path / "base.toml").write_text("[rig]\ncable_length_ft = 14.0\n")
    s = _study(tmp_path, """
        [study]
        config = "base.toml"
        load = "conex-4k"
        [base.cable]
        model = "linear"
        [grid]
        load = ["conex-2k", "conex-4k"]
    """)
    cfgs = [s.case_config(c) for c in s.cases()]
    assert [c.load_name for c in cfgs] == ["conex-2k", "conex-4k"]
    assert all(c.rig.cable_length_ft == 14.0 and c.cable.model == ("linear",) * 4 for c in cfgs)
    with pytest.raises(StudyError, match="study.config.*nothere.toml"):
        _study(tmp_path, '[study]\nconfig = "nothere.toml"\n')
    with pytest.raises(StudyError, match=r"\[base\].*cable.model.*'rope'"):
        _study(tmp_path, '[base.cable]\nmodel = "rope"\n')
    (tmp_path / "bad.toml").write_text("[aero]\ncd_x = 9.0\n")    # read as text: the error names the file
    with pytest.raises(StudyError, match=re.escape("config file 'bad.toml': key 'aero.cd_x' = 9.0 is out of range; "
                                                   "allowed: [0.8, 2.5]")):
        _study(tmp_path, '[study]\nconfig = "bad.toml"\n')
    (tmp_path / "bad.toml").write_text("[aero\n")
    with pytest.raises(StudyError, match=re.escape("config file 'bad.toml': Expected ']'")):
        _study(tmp_path, '[study]\nconfig = "bad.toml"\n')


def test_parse_study_from_mapping():
    s = parse_study({"study": {"kind": "modal"}, "grid": {"run.airspeed_kt": [40, 60]}})
    assert s.kind == "modal" and s.metric_names() == ["min_damping", "min_damping_mode", "max_real_rad_s"]
    assert s.n_cases() == 2
