"""One schema, one error format, for the eight kinds of settings file: a partial configuration (the presets'
schema), its controller sections, its stored flight gain schedule, its telemetry sections, a study file, a
calibration spec, a calibration-targets file and a calibration split file's targets. Each error kind is checked
on each file kind that has it (a targets file has no choice key): the message names the key and the value, says what is wrong, and gives the allowed range or
choices, or the nearest known key."""

import re

import pytest

from conex_jsb.analysis.calibrate import load_targets, read_spec
from conex_jsb.config import load_config
from conex_jsb.control.ach import ach_settings, flight_schedule
from conex_jsb.control.cable_length import cable_length_settings
from conex_jsb.errors import ConfigError
from conex_jsb.cli import main
from conex_jsb.schema import FLIGHT_AIRSPEED, LOAD_AIRSPEED, Field, Range, Rule, check, check_rules
from conex_jsb.study.spec import load_study
from conex_jsb.telemetry.settings import load_settings

STUDY = '[study]\nname = "t"\nkind = "tunnel"\n\n[run]\n'
SCHEDULE = "[controllers.ach_flight]\n"
TARGET = "[roll_yaw_91kt_imag_rad_s]\npaper = 4.40\n"
SPLIT = "[targets.rear_cable_slack_kt]\nvalue = 105.0\n"
CALIBRATION = '[parameters]\n"aero.cd_x" = [0.8, 2.5]\n\n[calibration]\ntargets = ["split.toml"]\n'


def _config(path):
    return load_config("conex-2k", path)


def _controllers(path):
    cfg = load_config("conex-2k", path)
    return ach_settings(cfg), cable_length_settings(cfg)


def _schedule(path):
    return flight_schedule(load_config("conex-2k", path))


def _telemetry(path):
    return load_settings(load_config("conex-2k", path))


def _study(path):
    return load_study(path)


KINDS = {"preset": ("", _config), "controllers": ("", _controllers), "schedule": (SCHEDULE, _schedule), "telemetry": ("", _telemetry),
         "study": (STUDY, _study), "calibration": (CALIBRATION, read_spec),
         "targets": (TARGET, load_targets), "split": (SPLIT, load_targets)}

# file kind -> error kind -> (TOML text, key, value, what the message says after the value)
CASES = {
    "preset": {
        "unknown": ("[rig]\ncable_lenght_ft = 15.0\n", "rig.cable_lenght_ft", 15.0,
                    "is unknown (did you mean 'rig.cable_length_ft', 'rig.cable_length_offset_ft'?)"),
        "type": ('[rig]\ncable_length_ft = "long"\n', "rig.cable_length_ft", "long",
                 "must be a number; allowed: (0, inf)"),
        "range": ("[aero]\ncd_x = 3.0\n", "aero.cd_x", 3.0, "is out of range; allowed: [0.8, 2.5]"),
        "choice": ('[cable]\nmodel = "rope"\n', "cable.model", "rope",
                   "is not allowed; allowed: linear, table, hysteretic"),
        "order": ("[cable]\ntable_strain_pct = [0.0, 2.0, 1.0]\ntable_tension_lb = [0.0, 1.0, 2.0]\n",
                  "cable.table_strain_pct[2]", 1.0, "must be above the previous element 2.0; allowed: a list of at "
                  "least 2 numbers, each [0, inf), strictly increasing"),
        "rule": ("[cable]\nbouc_wen_beta = 0.2\nbouc_wen_gamma = -0.5\n", "cable.bouc_wen_beta + cable.bouc_wen_gamma",
                 -0.3, "is out of range; allowed: (0, inf) (a bounded hysteresis loop)"),
    },
    "controllers": {
        "unknown": ("[controllers.cable_length]\nkpp = 0.1\n", "controllers.cable_length.kpp", 0.1,
                    "is unknown (did you mean 'controllers.cable_length.kp'?)"),
        "type": ('[controllers.ach_lagged_roll]\nzeta = "low"\n', "controllers.ach_lagged_roll.zeta", "low",
                 "must be a number"),
        "range": ("[controllers.ach_lagged_roll]\nzeta = 20.0\n", "controllers.ach_lagged_roll.zeta", 20.0,
                  "is out of range; allowed: (0, 10]"),
        "choice": ('[controllers.cable_length]\nforce_unit = "kg"\n', "controllers.cable_length.force_unit", "kg",
                   "is not allowed; allowed: lb, g"),
    },
    "schedule": {
        "unknown": ("zetta = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n", "controllers.ach_flight.zetta",
                    [1.0] * 8, "is unknown (did you mean 'controllers.ach_flight.zeta'?)"),
        "type": ('zeta = [1.0, "low", 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n', "controllers.ach_flight.zeta[1]", "low",
                 "must be a number"),
        "range": ("omega_rad_s = [3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 2000.0]\n", "controllers.ach_flight.omega_rad_s[7]",
                  2000.0, "is out of range; allowed: (0, 1000]"),
        "choice": ('structure = "pid"\n', "controllers.ach_flight.structure", "pid",
                   "is not allowed; allowed: lagged-roll, cable-angle"),
    },
    "telemetry": {
        "unknown": ("[telemetry.mcap]\nflush_s = 1.0\n", "telemetry.mcap.flush_s", 1.0,
                    "is unknown (did you mean 'telemetry.mcap.flush_interval_s'?)"),
        "type": ('[telemetry.mavlink]\nthrottle_wall_clock = "yes"\n', "telemetry.mavlink.throttle_wall_clock",
                 "yes", "must be true or false; allowed: true, false"),
        "range": ("[telemetry.mavlink]\nsystem_id = 300\n", "telemetry.mavlink.system_id", 300,
                  "is out of range; allowed: integers in [1, 255]"),
        "choice": ('[telemetry.mcap]\ncompression = "gzip"\n', "telemetry.mcap.compression", "gzip",
                   "is not allowed; allowed: zstd, lz4, none"),
    },
    "study": {
        "unknown": ("duraton_s = 10\n", "run.duraton_s", 10, "is unknown (did you mean 'run.duration_s'?)"),
        "type": ('duration_s = "long"\n', "run.duration_s", "long", "must be a number; allowed: (0, 3600]"),
        "range": ("duration_s = -1\n", "run.duration_s", -1, "is out of range; allowed: (0, 3600]"),
        "choice": ('input = "square"\n', "run.input", "square", "is not allowed; allowed: none, step, doublet, sweep"),
    },
    "calibration": {
        "unknown": ("local_start = 2\n", "calibration.local_start", 2,
                    "is unknown (did you mean 'calibration.local_starts'"),
        "type": ('starts = "many"\n', "calibration.starts", "many", "must be a number; allowed: integers in [0, inf)"),
        "range": ("local_starts = 0\n", "calibration.local_starts", 0, "is out of range; allowed: integers in [1, inf)"),
        "choice": ('method = "simplex"\n', "calibration.method", "simplex", "is not allowed; allowed: lhs, de"),
    },
    "targets": {
        "unknown": ("rel_tolerence = 0.15\n", "roll_yaw_91kt_imag_rad_s.rel_tolerence", 0.15,
                    "is unknown (did you mean 'roll_yaw_91kt_imag_rad_s.rel_tolerance'"),
        "type": ('tolerance = "wide"\n', "roll_yaw_91kt_imag_rad_s.tolerance", "wide",
                 "must be a number; allowed: (0, inf)"),
        "range": ("rel_tolerance = -0.15\n", "roll_yaw_91kt_imag_rad_s.rel_tolerance", -0.15,
                  "is out of range; allowed: (0, inf)"),
    },
    "split": {
        "unknown": ("aim_fractoin = 0.15\n", "targets.rear_cable_slack_kt.aim_fractoin", 0.15,
                    "is unknown (did you mean 'targets.rear_cable_slack_kt.aim_fraction'"),
        "type": ('aim = "wide"\n', "targets.rear_cable_slack_kt.aim", "wide", "must be a number; allowed: (0, inf)"),
        "range": ("aim = 0.0\n", "targets.rear_cable_slack_kt.aim", 0.0, "is out of range; allowed: (0, inf)"),
    },
}


@pytest.mark.parametrize("kind, error", [(kind, error) for kind in KINDS for error in CASES[kind]])
def test_each_error_kind_on_each_file_kind(tmp_path, kind, error):
    head, load = KINDS[kind]
    text, key, value, says = CASES[kind][error]
    path = tmp_path / f"{kind}.toml"
    path.write_text(head + text)
    with pytest.raises(ConfigError) as err:
        load(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert f"key '{key}' = {value!r} {says}" in msg, msg


def test_the_range_text_says_which_ends_are_open():
    assert [str(r) for r in (Range(0, 1), Range(0, 1, False, False), Range(1), Range())] == \
        ["[0, 1]", "(0, 1)", "[1, inf)", "(-inf, inf)"]
    with pytest.raises(ConfigError, match=re.escape("key 'n' = 1.5 must be an integer; allowed: integers in [0, 9]")):
        check("n", 1.5, Field("int", range=Range(0, 9)))
    with pytest.raises(ConfigError, match=re.escape("key 'x' = nan must be a finite number")):
        check("x", float("nan"), Field("number"))
    with pytest.raises(ConfigError, match=re.escape("key 'v[2]' = 1.0 must be at least the previous element 2.0; "
                                                    "allowed: a list of numbers, each (-inf, inf), non-decreasing")):
        check("v", [0.0, 2.0, 1.0], Field("list", order="nondecreasing", item=Field("number")))
    assert check("v", [0.0, 2.0, 2.0], Field("list", order="nondecreasing", item=Field("number"))) == [0.0, 2.0, 2.0]
    with pytest.raises(ConfigError, match=re.escape("key 'v' = [1.0] must have at least 2 elements")):
        check("v", [1.0], Field("list", min_length=2, item=Field("number")))


def test_a_rule_across_keys_is_checked_like_a_key():
    rule = Rule("a * b", ("a", "b"), lambda a, b: a * b, Field("number", range=Range(1, 2), note="why"))
    check_rules({"a": 1.0, "b": 1.5}, [rule])
    with pytest.raises(ConfigError, match=re.escape("f.toml: key 'a * b' = 9.0 is out of range; allowed: [1, 2] (why)")):
        check_rules({"a": 1.0, "b": 9.0}, [rule], "f.toml")


# Every command's airspeed check: the one format, the schema's envelope (the load alone or the host with it), exit 2.
@pytest.mark.parametrize("argv, says", [
    (["fly", "--airspeed", "151"], "key '--airspeed' = 151.0 is out of range; allowed: [0, 150] (kt, the host's trim envelope with the load)"),
    (["sweep", "--speeds", "50", "160"], "key '--speeds[1]' = 160.0 is out of range; allowed: [0, 150] (kt, the host's trim envelope with the load)"),
    (["sweep", "--range", "0", "200", "50"], "key '--range[4]' = 200.0 is out of range; allowed: [0, 150] (kt, the host's trim envelope with the load)"),
    (["sweep", "--range", "40", "60", "10", "--ramp", "0"], "key '--ramp' = 0.0 is out of range; allowed: [0.01, 10] (kt/s)"),
    (["design-ach", "--airspeed", "-5"], "key '--airspeed' = -5.0 is out of range; allowed: [0, 250] (kt, the load model's range)"),
    (["design-ach", "--flight", "--airspeed", "170"], "key '--airspeed' = 170.0 is out of range; allowed: [0, 150] (kt, the host's trim envelope with the load)"),
    (["design-ach", "--flight", "--schedule", "--speeds", "60", "50"],
     "key '--speeds[1]' = 50.0 must be above the previous element 60.0; allowed: a list of at least 2 numbers, "
     "each [0, 150] (kt, the host's trim envelope with the load), strictly increasing"),
    (["trim", "--airspeeds", "0:300:100"], "key '--airspeeds[3]' = 300.0 is out of range; allowed: [0, 250] (kt, the load model's range)"),
    (["modes", "--airspeed", "nan"], "key '--airspeed' = nan must be a finite number; allowed: [0, 250] (kt, the load model's range)"),
    (["tunnel", "--airspeed", "78", "--airspeed-end", "251"],
     "key '--airspeed-end' = 251.0 is out of range; allowed: [0, 250] (kt, the load model's range)"),
])
def test_every_command_checks_its_airspeed_against_the_schema(tmp_path, capsys, argv, says):
    assert (LOAD_AIRSPEED.range.hi, FLIGHT_AIRSPEED.range.hi) == (250.0, 150.0)
    out = ["--out", str(tmp_path / ("o.json" if argv[0] == "sweep" else "o.csv"))] if argv[0] in ("fly", "sweep", "tunnel") else []
    assert main(argv + out) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"conex-jsb {argv[0]}: error: {says}", err
    assert list(tmp_path.iterdir()) == []
