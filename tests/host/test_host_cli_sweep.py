import argparse
import csv
import json
import subprocess
import sys

from conex_jsb.host.cli import add_fly_parser, add_sweep_parser


def _parse(argv):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers()
    add_fly_parser(sub)
    add_sweep_parser(sub)
    return ap.parse_args(argv)


def test_fly_writes_csv(tmp_path):
    args = _parse(["fly", "--airspeed", "60", "--duration", "2", "--out", str(tmp_path / "f.csv")])
    assert args.func(args) == 0
    rows = list(csv.DictReader((tmp_path / "f.csv").open()))
    assert len(rows) >= 40 and abs(float(rows[-1]["airspeed_kt"]) - 60.0) < 1.0
    assert 0.3 < float(rows[-1]["tau_fwd_g"]) < 1.5


def test_fly_with_ach_and_cable_length_control_moves_hook_and_rear_cables(tmp_path):
    out = tmp_path / "c.csv"
    args = _parse(["fly", "--airspeed", "90", "--duration", "3", "--out", str(out), "--ach", "lagged-roll",
                   "--ach-on", "0", "--cable-length-control", "--clc-on", "0", "--perturb", "psi_deg=5"])
    assert args.func(args) == 0
    rows = list(csv.DictReader(out.open()))
    assert max(abs(float(r["y_cmd_ft"])) for r in rows) > 1e-4          # the ACH commands the hook
    assert "ach_y_cmd_ft" in rows[0] and "clc_length_rear_ft" in rows[0]
    # tau_fwd > tau_rear at 90 kt: the controller shortens the rear cables
    assert float(rows[-1]["L1_ft"]) < 16.0 and float(rows[-1]["L1_ft"]) == float(rows[-1]["L2_ft"])


def test_sweep_two_speeds(tmp_path):
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "conex_jsb.cli", "sweep", "--speeds", "0", "100",
                        "--duration", "2", "--open-loop", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    rows = doc["rows"]
    assert [x["airspeed_kt"] for x in rows] == [0.0, 100.0]
    assert rows[1]["theta_trim_deg"] < rows[0]["theta_trim_deg"]         # nose lowers with speed
    assert rows[1]["tau_fwd_mean_g"] > rows[0]["tau_fwd_mean_g"]         # forward hook takes more with speed
    assert rows[1]["tau_rear_mean_g"] < rows[0]["tau_rear_mean_g"]
    assert "rear_cable_slack_speed_kt" in doc["summary"]["open loop"]
    assert out.with_suffix(".csv").exists() and out.with_suffix(".png").stat().st_size > 10_000
    assert "rear-cable slack speed" in r.stdout


def test_sweep_as_a_slow_ramp(tmp_path):
    out = tmp_path / "r.json"
    args = _parse(["sweep", "--range", "60", "70", "10", "--ramp", "2", "--out", str(out), "--no-progress",
                   "--open-loop"])
    assert args.func(args) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["airspeed_kt"] for r in rows] == [60.0, 70.0] and all(r["status"] == "ok" for r in rows)
    assert rows[0]["mode"] == "open loop (ramp)"
    # the forward hook takes more as the aircraft accelerates through the bins
    assert rows[1]["tau_fwd_mean_g"] > rows[0]["tau_fwd_mean_g"] + 0.05
    assert rows[1]["aircraft_h_amp_ft"] < 10.0         # the autopilot holds altitude through the ramp


def test_default_sweep_compares_open_loop_ach_and_cable_length_control(tmp_path):
    """The README's main job: without controller options, the same speeds open loop, with the ACH and with the
    ACH plus the cable-length controller (switched on at their configured 30 s / 40 s), one report."""
    out = tmp_path / "d.json"
    args = _parse(["sweep", "--speeds", "80", "--duration", "45", "--window", "4", "--out", str(out),
                   "--no-progress"])
    assert args.func(args) == 0
    doc = json.loads(out.read_text())
    rows = {r["mode"]: r for r in doc["rows"]}
    assert list(rows) == ["open loop", "ACH", "ACH + cable length"] == doc["meta"]["modes"]
    assert rows["open loop"]["hook_max_ft"] == 0.0
    assert rows["ACH"]["hook_max_ft"] > 0.01 and rows["ACH + cable length"]["hook_max_ft"] > 0.01   # the hook moves
    # the cable-length controller raises the rear hook's share (tau_fwd > tau_rear at 80 kt)
    assert rows["ACH + cable length"]["tau_rear_mean_g"] > rows["ACH"]["tau_rear_mean_g"] + 0.01
    assert set(doc["summary"]) == set(rows)


def test_fly_ach_alone_flies_the_flight_schedule_and_by_name_the_paper_gains(tmp_path):
    """``--ach`` alone: the schedule designed on the coupled aircraft + load ([controllers.ach_flight]); the
    tunnel's fixed gains stay available by name. Both commands run and their sidecars say which flew."""
    import tomllib
    for extra, scheduled in ((["--ach"], True), (["--ach", "lagged-roll"], False)):
        out = tmp_path / f"{'s' if scheduled else 'p'}.csv"
        args = _parse(["fly", "--airspeed", "80", "--duration", "2", "--out", str(out), *extra, "--ach-on", "0",
                       "--perturb", "psi_deg=3"])
        assert args.func(args) == 0
        ach = tomllib.loads(out.with_suffix(".toml").read_text())["run"]["controllers"]["ach"]
        assert ach.get("scheduled", False) is scheduled
        if scheduled:
            assert ach["airspeeds_kt"][0] == 40.0 and len(ach["k_ft_per_rad"]) == len(ach["airspeeds_kt"])
        else:
            assert ach["k_ft_per_rad"] == 23.3
        rows = list(csv.DictReader(out.open()))
        assert max(abs(float(r["y_cmd_ft"])) for r in rows) > 1e-4


class _WallClock:
    """A sink that notes the wall time each batch of rows reaches it."""

    def __init__(self):
        self.arrivals = []      # (first row's t_s, wall time)

    def open(self, meta):
        pass

    def write_columns(self, columns):
        import time
        self.arrivals.append((float(columns["t_s"][0]), time.monotonic()))

    def event(self, t_s, kind, text):
        pass

    def close(self):
        pass


def test_sweep_flights_are_paced_with_realtime():
    """``sweep --realtime`` paces each flight's telemetry like ``fly`` does: rows reach the sinks when the wall
    clock reaches their time (here 2 s of flight at 1x real time), not as fast as the flight is computed."""
    from conex_jsb.config import load_config
    from conex_jsb.host.sweep import fly_one
    from conex_jsb.telemetry.feed import Feeder

    sink = _WallClock()
    feeder = Feeder([sink], realtime_factor=1.0)
    feeder.open({})
    try:
        res = fly_one(60.0, 2.0, load_config("conex-2k"), None, telemetry=feeder)
    finally:
        feeder.close()
    assert res.ok and len(sink.arrivals) >= 30
    (t0, w0), (t1, w1) = sink.arrivals[0], sink.arrivals[-1]
    assert t1 - t0 > 1.8
    assert w1 - w0 >= 0.95 * (t1 - t0), f"{t1 - t0:.2f} s of rows arrived within {w1 - w0:.2f} s of wall time"


def test_a_sweep_shorter_than_the_controllers_on_time_says_so(tmp_path, capsys):
    """A flight whose measuring window starts before a controller switches on measures the open loop (or a mix)
    under the controller's name: the sweep warns, naming the controller, its on-time and the window."""
    from conex_jsb.config import load_config
    from conex_jsb.control.ach import flight_schedule_settings
    from conex_jsb.control.registry import ControllerSet
    from conex_jsb.control.cable_length import cable_length_settings
    from conex_jsb.host.sweep import late_controllers

    cfg = load_config("conex-2k")
    both = ControllerSet(ach=flight_schedule_settings(cfg, on_s=30.0), cable_length=cable_length_settings(cfg, 40.0))
    assert late_controllers(both, 150.0) == [] and late_controllers(None, 5.0) == []
    short = late_controllers(both, 20.0)
    assert len(short) == 2 and "at 30 s" in short[0] and short[0].endswith("the open loop")
    assert "at 40 s" in short[1]
    mixed = late_controllers(ControllerSet(ach=flight_schedule_settings(cfg, on_s=30.0)), 40.0, 15.0)
    assert len(mixed) == 1 and "starts at 25 s" in mixed[0] and mixed[0].endswith("open and closed loop")

    args = _parse(["sweep", "--speeds", "60", "--duration", "2", "--ach", "lagged-roll", "--out",
                   str(tmp_path / "s.json"), "--no-progress"])
    assert args.func(args) == 0
    err = capsys.readouterr().err
    assert "warning: the ACH switches on at" in err and "rows measure the open loop" in err
