"""The controllers' command-line switch times: checked against the settings' own on_s range, refused in the one
schema format (the flag, the value, the allowed range) with argparse's exit 2."""

import argparse

import pytest

from conex_jsb.control.cli import add_controller_args
from conex_jsb.control.ach import ACH_FIELDS


def _parser():
    p = argparse.ArgumentParser(prog="conex-jsb tunnel")
    add_controller_args(p)
    return p


@pytest.mark.parametrize("flag, text, says", [
    ("--ach-on", "-1", "key '--ach-on' = -1.0 is out of range; allowed: [0, inf)"),
    ("--clc-off", "soon", "key '--clc-off' = 'soon' must be a number; allowed: [0, inf)"),
    ("--ach-off", "inf", "key '--ach-off' = inf must be a finite number; allowed: [0, inf)"),
])
def test_a_bad_switch_time_is_refused_in_one_line(capsys, flag, text, says):
    with pytest.raises(SystemExit) as e:
        _parser().parse_args(["--ach", "lagged-roll", "--cable-length-control", f"{flag}={text}"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err == f"conex-jsb tunnel: error: argument {flag}: {says}", err


def test_switch_times_take_the_settings_range():
    assert str(ACH_FIELDS["on_s"].range) == "[0, inf)"
    args = _parser().parse_args(["--ach", "lagged-roll", "--ach-on", "0", "--ach-off", "2.5"])
    assert (args.ach_on, args.ach_off) == (0.0, 2.5)
