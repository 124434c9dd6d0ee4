"""Instrument groups: sensor delay / bias / scale per instrument (the load's IMU, load cells, hook gimbals,
hook position, air data), default groups by quantity, others declared in the sidecar's ``[instruments]``."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from synth import make_run
from conex_jsb.effects import library
from conex_jsb.effects.instruments import DEFAULT_GROUPS, instrument_groups
from conex_jsb.errors import ConfigError
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import build_report

IMU = DEFAULT_GROUPS["load_imu"]


def test_declared_group_takes_its_quantities_from_the_defaults():
    g = instrument_groups({"rear_gimbal": ["theta_rear", "phi_rear"]})
    assert g["rear_gimbal"] == ("theta_rear", "phi_rear")
    assert g["hook_gimbals"] == ("theta_fwd", "phi_fwd")
    assert g["load_imu"] == IMU
    # a default group's name redefines it; its former quantities that were not redeclared form no group
    g = instrument_groups({"load_imu": ["phi", "theta", "psi"], "gyro": ["p", "q", "r"]})
    assert g["load_imu"] == ("phi", "theta", "psi") and g["gyro"] == ("p", "q", "r")


@pytest.mark.parametrize("table, words", [
    ({"imu2": ["phi", "nope"]}, ["imu2", "'nope'", "allowed"]),
    ({"imu2": "phi"}, ["imu2", "non-empty list"]),
    ({"imu2": []}, ["imu2", "non-empty list"]),
    ({"a": ["phi"], "b": ["phi", "p"]}, ["'b'", "'phi'", "already in group 'a'"]),
    ({"Bad-Name": ["phi"]}, ["Bad-Name", "name"]),
    ({"phi": ["phi"]}, ["'phi'", "quantity's name"]),
    ({"mixed": ["airspeed", "phi"]}, ["mixed", "inputs"]),
    ({"cmd": ["y_cmd"]}, ["cmd", "'y_cmd'"]),
    # the aircraft's motion (a flight's GPS/INS solution) is an input: not with the load's outputs, nor with
    # another input
    ({"nav": ["ac_theta", "theta"]}, ["nav", "inputs", "ac_theta"]),
    ({"nav": ["ac_theta", "airspeed"]}, ["nav", "aircraft", "ac_theta", "airspeed"]),
    ({"ins": ["ac_theta", "ac_alpha"]}, ["ins", "'ac_alpha'", "allowed"]),
])
def test_bad_group_declaration_names_it(table, words):
    with pytest.raises(ConfigError) as err:
        instrument_groups(table, "run.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("run.toml: [instruments]"), msg
    for w in words:
        assert w in msg, (w, msg)


def test_library_holds_per_group_effects():
    from conex_jsb.config import load_config
    ch = dict.fromkeys(("airspeed", "y_hook_fwd", *IMU, "tau_fwd", "tau_rear", "theta_fwd", "phi_fwd"), 0.0)
    names = {e.name for e in library(load_config("conex-2k"), ch)}
    for n in ("sensor_delay[load_imu]", "sensor_scale[load_imu]", "sensor_delay[load_cells]",
              "sensor_scale[load_cells]", "sensor_bias[load_cells]", "sensor_delay[hook_gimbals]",
              "sensor_bias[hook_gimbals]", "sensor_delay[hook_position]", "sensor_scale[hook_position]",
              "sensor_bias[hook_position]", "sensor_delay[air_data]", "sensor_bias[air_data]"):
        assert n in names, n
    assert "sensor_bias[load_imu]" not in names   # angles and rates: no one unit for a shared bias
    # a recorded command drives the replay: the hook position sensor is not used
    names = {e.name for e in library(load_config("conex-2k"), {**ch, "y_cmd": 0.0})}
    assert not any("hook_position" in n for n in names)


@pytest.mark.parametrize("group, words", [('imu2 = ["phi", "p_dps"]', ["imu2", "'p_dps'"]),
                                          ('ins = ["ac_theta", "theta"]', ["ins", "ac_theta", "inputs"])])
def test_bad_group_in_a_sidecar_fails_the_command_in_one_line(tmp_path, group, words):
    p = make_run(tmp_path / "bad.csv", duration_s=3.0)
    side = p.path.with_suffix(".toml")
    side.write_text(side.read_text() + f'\n[instruments]\n{group}\n')
    proc = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "validate", str(p.path)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.toml" in lines[0] and all(w in lines[0] for w in words), proc.stderr


def test_only_the_load_imu_lagging_is_attributed_to_its_delay(tmp_path):
    """The load's IMU (attitude and rates) lags by 0.1 s, the load cells and gimbals do not: the delay of that
    instrument is found with its value, not the whole acquisition's delay nor a scale factor."""
    lag = 0.1
    sensor = lambda t, ch: {k: np.interp(t - lag, t, v) if k in IMU else v for k, v in ch.items()}
    p = make_run(tmp_path / "imu.csv", sensor=sensor, duration_s=20.0)
    run = prepare(p)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments)
    rep = build_report(run, att)
    ranked = [c.name for c in att.steps[0].candidates[:4]]
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nIMU lag: ranked {ranked}, added {added}, {rep['effects_added'][0]['parameters'] if added else ''}")
    assert ranked[0] == "sensor_delay[load_imu]", ranked
    assert added == ["sensor_delay[load_imu]"], added
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= lag <= hi, f"delay {par['value']:.5g} +- {par['std']:.2g}: truth {lag} outside [{lo:.5g}, {hi:.5g}]"
