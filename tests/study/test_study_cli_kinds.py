"""The study subcommand (plots, errors, progress), the modal and flight kinds, the envelope tables."""

import argparse
import textwrap

import numpy as np
import pandas as pd
import pytest

from conex_jsb.config import ConfigError
from conex_jsb.study.cli import add_study_parser
from conex_jsb.study.envelope import stable_speed_table
from conex_jsb.study.kinds import run_task
from conex_jsb.study.runner import _Progress
from conex_jsb.study.spec import parse_study


def _main(argv):
    ap = argparse.ArgumentParser(prog="conex-jsb")
    add_study_parser(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(argv)
    return args.func(args)


def test_cli_runs_resumes_and_plots(tmp_path, capsys):
    study = tmp_path / "grid.toml"
    study.write_text(textwrap.dedent("""
        [study]
        name = "cli"
        batch_size = 4
        [run]
        duration_s = 10
        perturb = { psi_deg = 3 }
        [grid]
        "rig.cable_length_ft" = [12.0, 16.0]
        "load.weight_lb" = [2400, 4000]
        "run.airspeed_kt" = [40, 90]
        [metrics]
        keep = ["lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"]
        window_s = 4
    """))
    out = tmp_path / "out"
    assert _main(["study", str(study), "--out", str(out), "--workers", "0", "--plot", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "8 cases: 8 run now" in text and "0 failed" in text
    for name in ("stable_envelope.png", "lco_map.png"):
        assert (out / "plots" / name).stat().st_size > 5000
    env = pd.read_csv(out / "plots" / "stable_envelope.csv")
    assert len(env) == 4 and set(env["cable_length_ft"]) == {12.0, 16.0}
    assert _main(["study", str(study), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    assert "0 run now" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--scheduler"):
        _main(["study", str(study), "--out", str(out), "--scheduler", "localhost:8786"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[run]\nduration_s = 0\n")
    with pytest.raises(ConfigError, match=r"bad.toml.*run.duration_s.*0.*\(0, 3600\]"):
        _main(["study", str(bad), "--out", str(tmp_path / "b")])


def test_stable_speed_table_clears_up_to_the_first_unstable_speed():
    df = pd.DataFrame({"weight_lb": [1.0] * 4 + [2.0] * 2, "cable_length_ft": [16.0] * 6,
                       "airspeed_kt": [40, 60, 80, 100, 40, 60], "status": ["ok", "ok", "ok", "ok", "diverged", "ok"],
                       "lco_amplitude_deg": [0.1, 0.2, 5.0, 0.1, np.nan, 0.1]})
    t = stable_speed_table(df, 1.0).set_index("weight_lb")
    assert t.loc[1.0, "stable_to_kt"] == 60 and t.loc[1.0, "tested_to_kt"] == 100
    assert np.isnan(t.loc[2.0, "stable_to_kt"])


def test_progress_counts_failures():
    p = _Progress(total=3, done=0, failed=1, enabled=False, label="x")
    p.advance([{"status": "ok"}, {"status": "diverged"}, {"status": "error"}])
    assert p.failed == 3


def test_modal_kind_gives_open_loop_damping():
    s = parse_study({"study": {"kind": "modal"}, "grid": {"run.airspeed_kt": [78.0]},
                     "metrics": {"keep": ["min_damping", "min_damping_mode", "max_real_rad_s"]}})
    (row,) = run_task(s, s.cases())
    assert row["status"] == "ok", row["error"]
    assert -1.0 < row["min_damping"] < 1.0 and row["min_damping_mode"]
    assert np.isfinite(row["max_real_rad_s"])


def test_flight_kind_tiny():
    s = parse_study({"study": {"kind": "flight"}, "run": {"duration_s": 1.0, "airspeed_kt": 60.0},
                     "metrics": {"keep": ["lco_amplitude_deg", "min_rear_tension_lb", "peak_hook_force_g"],
                                 "window_s": 0.5}})
    (row,) = run_task(s, s.cases())
    assert row["status"] == "ok", row["error"]
    assert 0.5 < row["peak_hook_force_g"] < 3.0 and row["min_rear_tension_lb"] >= 0.0


def test_flight_kind_diverged_case_is_a_diverged_row():
    s = parse_study({"study": {"kind": "flight"},
                     "run": {"duration_s": 1.0, "airspeed_kt": 60.0, "perturb": {"r_dps": 1e156}},  # overflows at once
                     "metrics": {"keep": ["lco_amplitude_deg", "peak_hook_force_g"], "window_s": 0.5}})
    (row,) = run_task(s, s.cases())
    assert row["status"] == "diverged", row["error"]
    assert row["error"].startswith("slung-load state diverged at t = 0.000 s") and len(row["error"]) <= 300
    assert np.isnan(row["lco_amplitude_deg"]) and np.isnan(row["peak_hook_force_g"])
    assert abs(row["t_fail_s"] - float(row["error"].split("t = ")[1].split(" s")[0])) < 1e-3   # the flight time it failed at
