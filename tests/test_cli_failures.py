"""The command line as a user meets it: each expected failure is one line on stderr naming its cause, with
exit code 2 (3 for a diverged run), no traceback and no file left behind; --version; --json summaries that
parse; fly's CSV read back through the measured-run reader with its sidecar.

The commands run as real ``conex-jsb`` processes (the installed console script), on the real simulation and
the real JSBSim host."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from conex_jsb.runfile import AIRCRAFT_QUANTITIES, read_run

HEAVY = "[load]\nweight_lb = 90000.0\n"      # far beyond the CH-47's lift: no trim at any speed


SCRIPT = Path(sys.executable).with_name("conex-jsb")      # the console script pip installed beside python
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "conex_jsb.cli"]


def conex(*argv: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([*COMMAND, *argv], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def one_error_line(r: subprocess.CompletedProcess, *words: str) -> str:
    """The failure's single stderr line (the rest of stderr, if any, is the per-speed list of a sweep)."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr, r.stderr
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{r.stderr}"
    for w in words:
        assert w in lines[0], f"{w!r} not in {lines[0]!r}"
    return lines[0]


def files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_version_is_the_installed_distributions(tmp_path):
    r = conex("--version", cwd=tmp_path)
    assert r.returncode == 0
    assert r.stdout.strip() == f"conex-jsb {version('conex-jsb')}"


def test_bad_config_key_is_one_line_naming_the_key(tmp_path):
    (tmp_path / "bad.toml").write_text("[load]\nweight_lbs = 2400.0\n")
    r = conex("tunnel", "--config", "bad.toml", "--duration", "1", "--out", "run.csv", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "conex-jsb tunnel: error:", "weight_lbs")
    assert files(tmp_path) == {"bad.toml"}


def test_bad_config_value_names_field_value_and_range(tmp_path):
    (tmp_path / "neg.toml").write_text("[load]\nweight_lb = -5.0\n")
    r = conex("config", "show", "--config", "neg.toml", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "load.weight_lb", "-5.0")


def test_missing_config_file(tmp_path):
    r = conex("tunnel", "--config", "nowhere.toml", "--duration", "1", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "nowhere.toml", "does not exist")
    assert files(tmp_path) == set()


def test_debug_shows_the_traceback(tmp_path):
    r = conex("--debug", "tunnel", "--config", "nowhere.toml", "--duration", "1", cwd=tmp_path)
    assert r.returncode != 0 and "Traceback" in r.stderr and "ConfigError" in r.stderr


@pytest.mark.parametrize("command", [["tunnel", "--duration", "1"], ["fly", "--duration", "1"]])
def test_out_into_a_missing_folder_names_the_folder_and_creates_nothing(tmp_path, command):
    r = conex(*command, "--out", "no/such/run.csv", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--out", "'no/such'", "does not exist")
    assert files(tmp_path) == set()


@pytest.mark.parametrize("command", [["tunnel", "--duration", "1"], ["fly", "--duration", "1"],
                                     ["sweep", "--speeds", "60", "--duration", "1", "--open-loop"]])
def test_mcap_into_a_missing_folder_names_the_folder_and_creates_nothing(tmp_path, command):
    r = conex(*command, "--mcap", "logs/run.mcap", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--mcap", "'logs'", "does not exist")
    assert files(tmp_path) == set()       # neither the folder nor a partial output


@pytest.mark.skipif(not os.path.isdir("/sys"), reason="needs a read-only place even root cannot write (/sys)")
@pytest.mark.parametrize("command", [["tunnel", "--duration", "1", "--out"], ["fly", "--duration", "1", "--out"],
                                     ["sweep", "--speeds", "60", "--duration", "1", "--open-loop", "--out"]])
def test_unwritable_out_is_one_line(tmp_path, command):
    target = "/sys/conex-run.csv" if command[0] != "sweep" else "/sys/conex-sweep.json"
    r = conex(*command, target, cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--out", "'/sys'", "not writable")
    assert files(tmp_path) == set()


def test_out_that_is_a_folder(tmp_path):
    (tmp_path / "d").mkdir()
    r = conex("tunnel", "--duration", "1", "--out", "d", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--out d", "folder")


@pytest.mark.parametrize("folder, words", [("acdir", ("--aircraft nosuch", "acdir/nosuch/nosuch.xml")),
                                           ("nodir", ("--aircraft-dir nodir", "no such folder"))])
def test_missing_aircraft_is_one_line_and_leaves_nothing(tmp_path, folder, words):
    (tmp_path / "acdir").mkdir()
    r = conex("fly", "--aircraft-dir", folder, "--aircraft", "nosuch", "--duration", "1", "--out", "m.csv",
              cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "conex-jsb fly: error:", *words)
    assert files(tmp_path) == {"acdir"}


def test_fly_trim_that_does_not_converge_is_one_line_and_leaves_nothing(tmp_path):
    (tmp_path / "heavy.toml").write_text(HEAVY)
    r = conex("fly", "--config", "heavy.toml", "--airspeed", "60", "--duration", "1", "--out", "f.csv",
              "--mcap", "f.mcap", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "conex-jsb fly: error:", "trim at 60 kt", "did not converge")
    assert files(tmp_path) == {"heavy.toml"}


@pytest.mark.parametrize("command, options, words", [
    ("fly", ["--turbulence", "karman"], ("--turbulence 'karman'", "dryden, tustin")),
    ("fly", ["--turbulence", "dryden", "--turbulence-severity", "-1"], ("air.turbulence_severity", "= -1", "out of range")),
    ("fly", ["--gust", "10", "--gust-start", "1.5"], ("--gust", "ends at 3.5 s", "after the flight's 2 s")),
    ("sweep", ["--gust", "10", "--gust-start", "1.5", "--speeds", "60"], ("--gust", "ends at 3.5 s")),
    ("fly", ["--wind", "75"], ("air.wind_speed_kt", "75", "[0, 60]")),
    ("fly", ["--input", "sweep"], ("--input sweep", "0.5 ft at 12 rad/s", "rate_limit_ft_s = 3 ft/s")),
    ("fly", ["--pilot", "yaw:doublet"], ("--pilot 'yaw:doublet'", "lateral, longitudinal, pedal, collective"))])
def test_bad_air_is_one_line_naming_it_and_leaves_nothing(tmp_path, command, options, words):
    """An unknown turbulence model, a negative severity, a gust longer than the flight, a wind beyond its bound,
    a hook sweep beyond the actuator, an unknown pilot axis: one line naming the setting, the value and what is
    allowed, before any trim; nothing written."""
    r = conex(command, "--duration", "2", *options, "--out", "out.csv" if command == "fly" else "out.json",
              cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    one_error_line(r, f"conex-jsb {command}: error:", *words)
    assert files(tmp_path) == set()


def test_sweep_that_cannot_trim_at_all_exits_2_and_writes_nothing(tmp_path):
    (tmp_path / "heavy.toml").write_text(HEAVY)
    r = conex("sweep", "--config", "heavy.toml", "--speeds", "0", "60", "--duration", "1", "--no-progress",
              "--json", cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("conex-jsb sweep:")]
    # one line per failed speed and mode (the trim is flown once per speed), then the verdict
    assert sum("failed (no trim)" in ln for ln in lines) == 6, r.stderr
    assert "no speed has a result" in lines[-1]
    doc = json.loads(r.stdout)
    assert doc["status"] == "failed" and doc["written"] == [] and len(doc["failed"]) == 6
    assert files(tmp_path) == {"heavy.toml"}


def _no_nan(obj, where="") -> None:
    if isinstance(obj, float):
        assert math.isfinite(obj), f"non-finite number at {where}"
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _no_nan(v, f"{where}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _no_nan(v, f"{where}[{i}]")


def test_sweep_with_a_failing_speed_exits_4_and_reports_it_as_failed(tmp_path):
    """A 20,000 lb load: the host trims with it at 60 kt (collective 15.3 deg) but not at 150 kt."""
    (tmp_path / "20k.toml").write_text("[load]\nweight_lb = 20000.0\n")
    r = conex("sweep", "--config", "20k.toml", "--speeds", "60", "150", "--duration", "2", "--open-loop",
              "--no-progress", "--out", "s.json", cwd=tmp_path)
    assert r.returncode == 4, r.stderr
    failed = [ln for ln in r.stderr.splitlines() if ln.startswith("conex-jsb sweep:")]
    assert len(failed) == 1 and "open loop at 150 kt failed (no trim)" in failed[0], r.stderr
    assert "did not converge" in failed[0]
    text = (tmp_path / "s.json").read_text()
    assert "NaN" not in text
    doc = json.loads(text)
    rows = {row["airspeed_kt"]: row for row in doc["rows"]}
    assert rows[150.0] == {"airspeed_kt": 150.0, "mode": "open loop", "status": "no trim",
                           "reason": rows[150.0]["reason"]} and "did not converge" in rows[150.0]["reason"]
    assert rows[60.0]["status"] == "ok" and rows[60.0]["tau_fwd_mean_g"] > 0.5
    _no_nan(doc)
    assert doc["summary"]["open loop"]["failed"] == {"150": rows[150.0]["status"] + ": " + rows[150.0]["reason"]}
    csv_rows = (tmp_path / "s.csv").read_text().splitlines()
    header = csv_rows[0].split(",")
    row150 = next(ln for ln in csv_rows[1:] if ln.startswith("150"))
    assert "nan" not in row150.lower() and "no trim" in row150
    assert "reason" in header and "status" in header
    assert (tmp_path / "s.png").stat().st_size > 20_000


def test_json_summaries_parse(tmp_path):
    r = conex("tunnel", "--duration", "3", "--perturb", "psi_deg=3", "--out", "t.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    t = json.loads(r.stdout)
    assert t["command"] == "tunnel" and t["status"] == "ok" and t["out"] == "t.csv" and t["samples"] == 301
    assert 2.0 < t["lco"]["amplitude_deg"]["psi"] < 3.5           # the 3 deg perturbation swinging
    r = conex("fly", "--airspeed", "60", "--duration", "2", "--out", "f.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    f = json.loads(r.stdout)                   # JSBSim's own start-up message went to stderr, not into the JSON
    assert f["command"] == "fly" and f["status"] == "ok" and f["samples"] == 41 and f["sidecar"] == "f.toml"
    r = conex("sweep", "--speeds", "60", "--duration", "2", "--open-loop", "--no-progress", "--out", "s.json",
              "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "ok" and s["written"] == ["s.json", "s.csv", "s.png"] and s["modes"] == ["open loop"]
    assert s["summary"]["open loop"]["speeds_flown_kt"] == [60.0]


def test_study_json_summary(tmp_path):
    (tmp_path / "study.toml").write_text(STUDY)
    r = conex("study", "study.toml", "--out", "res", "--workers", "0", "--no-progress", "--json", cwd=tmp_path,
              timeout=900)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["command"] == "study" and doc["status"] == "ok" and doc["cases"] == 2 and doc["failed"] == 0
    assert Path(tmp_path / doc["results"]).exists()


def test_fly_csv_reads_back_through_the_run_reader_with_its_sidecar(tmp_path):
    r = conex("fly", "--airspeed", "80", "--duration", "2", "--out", "f.csv", "--ach", "lagged-roll", "--ach-on", "0",
              cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert files(tmp_path) == {"f.csv", "f.toml"}          # written atomically: no temporary file left
    run = read_run(tmp_path / "f.csv")
    assert run.sidecar["run"]["mode"] == "flight" and run.sidecar["run"]["status"] == "ok"
    assert run.sidecar["run"]["airspeed_kt"] == 80.0 and "ach" in run.sidecar["run"]["controllers"]
    assert run.sidecar["load"]["weight_lb"] == 2400.0      # the effective configuration beside the data
    # docs/model.md's measured-run quantities under the telemetry's names, in internal units after reading
    for q in ("phi", "theta", "psi", "p", "q", "r", "tau_fwd", "tau_rear", "T1", "T4", "y_cmd", "y_hook_fwd",
              "airspeed"):
        assert run.has(q), q
    assert {"alt", "L1", "ach_y_cmd"} <= set(run.extra)
    # the aircraft's motion (docs/model.md's aircraft columns) and the hook stations: a flight replays from it
    for q in AIRCRAFT_QUANTITIES + ("x", "y", "z", "u", "v", "w"):
        assert run.has(q), q
    assert len(run.sidecar["aircraft"]["hook_fwd_b_ft"]) == 3 and len(run.sidecar["aircraft"]["hook_rear_b_ft"]) == 3
    assert len(run.t_s) == 41 and abs(run.t_s[-1] - 2.0) < 1e-9
    assert abs(run.channels["airspeed"][-1] - 80.0 * 1.6878099) < 2.0          # ft/s, internal
    header = (tmp_path / "f.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["t_s", "airspeed_kt", "phi_deg", "theta_deg", "psi_deg"]
    assert "altitude_ft" not in header and "alt_ft" in header and "ac_theta_deg" in header


STUDY = """
[study]
name = "json-check"
kind = "tunnel"

[run]
duration_s = 5
perturb = { psi_deg = 3 }

[grid]
"run.airspeed_kt" = [60, 90]

[metrics]
keep = ["lco_amplitude_deg", "min_rear_tension_lb"]
window_s = 2
"""


def test_a_diverged_flight_exits_3_and_keeps_its_record(tmp_path):
    """A load thrown at 100,000 ft/s: the flight stops where the state left the sane space, the recorded part
    is a readable measured run with status "diverged"."""
    r = conex("fly", "--airspeed", "60", "--duration", "3", "--out", "d.csv", "--perturb", "w_fps=100000", "--json",
              cwd=tmp_path)
    assert r.returncode == 3 and "Traceback" not in r.stderr
    assert "diverged at t =" in r.stderr and "d.csv" in r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "diverged" and doc["out"] == "d.csv"
    side = (tmp_path / "d.toml").read_text()
    assert 'status = "diverged"' in side and "t_fail_s" in side
    if doc["samples"] is not None and doc["samples"] >= 2:       # a record long enough to read back
        run = read_run(tmp_path / "d.csv")
        assert run.sidecar["run"]["status"] == "diverged" and len(run.t_s) == doc["samples"]
