"""The telemetry's command-line pieces and settings."""
import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from conex_jsb.telemetry.cli import add_log_parser, add_monitor_parser, add_telemetry_args, sinks_from_args
from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.settings import TelemetryConfigError, load_settings

from telemetry_synth import synthetic_run

ROOT = Path(__file__).resolve().parents[2]


def parser():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command", required=True)
    t = sub.add_parser("tunnel")
    add_telemetry_args(t)
    add_monitor_parser(sub)
    add_log_parser(sub)
    return ap


def test_flags_make_sinks():
    args = parser().parse_args(["tunnel", "--mavlink", "--mcap", "x.mcap"])
    assert args.mavlink == "udpout:127.0.0.1:14550"
    sinks = sinks_from_args(args, None, suffix="_60kt")
    assert [type(s) for s in sinks] == [McapSink, MavlinkSink]
    assert sinks[0].path.name == "x_60kt.mcap"
    args = parser().parse_args(["tunnel", "--mavlink", "udpout:127.0.0.1:15000"])
    (s,) = sinks_from_args(args, {"telemetry": {"mavlink": {"rates_hz": {"ATTITUDE": 20.0}}}})
    assert s.target == "udpout:127.0.0.1:15000" and any(r.period_s == pytest.approx(0.05) and "ATTITUDE" in r.names for r in s._rates)
    assert sinks_from_args(parser().parse_args(["tunnel"]), None) == []


def test_settings_reject_bad_values_clearly():
    with pytest.raises(TelemetryConfigError, match=r"key 'telemetry.mavlink.rates_hz.ATTITUDES' = 5.0 is unknown \(did you mean 'telemetry.mavlink.rates_hz.ATTITUDE'\?\)"):
        load_settings({"telemetry": {"mavlink": {"rates_hz": {"ATTITUDES": 5.0}}}})
    with pytest.raises(TelemetryConfigError, match=r"'telemetry.mavlink.rates_hz.ATTITUDE' = 0 is out of range; allowed: \(0, inf\)"):
        load_settings(overrides={"mavlink": {"rates_hz": {"ATTITUDE": 0}}})
    with pytest.raises(TelemetryConfigError, match=r"'telemetry.mcap.flush_s' = 1 is unknown \(did you mean 'telemetry.mcap.flush_interval_s'\?\)"):
        load_settings(overrides={"mcap": {"flush_s": 1}})
    with pytest.raises(TelemetryConfigError, match="'telemetry.mcap.compression' = 'gzip' is not allowed; allowed: zstd, lz4, none"):
        load_settings(overrides={"mcap": {"compression": "gzip"}})
    with pytest.raises(TelemetryConfigError, match=r"'telemetry.mcap.compression_level' = 1.5 must be an integer; allowed: integers in \[-7, 22\]"):
        load_settings(overrides={"mcap": {"compression_level": 1.5}})


def run_cli(*argv):
    return subprocess.run([sys.executable, "-m", "conex_jsb.cli", *argv], capture_output=True,
                          text=True, cwd=ROOT, timeout=60)


def test_log_commands(tmp_path):
    log = tmp_path / "run.mcap"
    sink = McapSink(log)
    sink.open({})
    for s in synthetic_run(2.0):
        sink.write(s)
    sink.close()
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(log.read_bytes()[: log.stat().st_size * 2 // 3])
    r = run_cli("log", "info", str(broken))
    assert r.returncode == 1 and "DAMAGED" in r.stdout and "truncated at byte" in r.stdout
    r = run_cli("log", "recover", str(broken), str(tmp_path / "fixed.mcap"))
    assert r.returncode == 0 and "messages on" in r.stdout and "bytes dropped" in r.stdout, r.stderr
    assert run_cli("log", "info", str(tmp_path / "fixed.mcap")).returncode == 0
    r = run_cli("log", "export", str(tmp_path / "fixed.mcap"), "--out", str(tmp_path / "fixed.csv"))
    assert r.returncode == 0 and (tmp_path / "fixed.toml").exists()
    r = run_cli("log", "recover", str(tmp_path / "nope.mcap"), str(tmp_path / "x.mcap"))
    assert r.returncode == 2 and "nope.mcap" in r.stderr


def test_monitor_command_runs_headless_and_rejects_a_bad_key(tmp_path, udp_port):
    monitor = [sys.executable, "-m", "conex_jsb.cli", "monitor"]
    r = subprocess.run([*monitor, "--listen", f"udpin:127.0.0.1:{udp_port}",
                        "--duration-s", "0.5", "--no-table", "--mcap", str(tmp_path / "m.mcap")],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "received 0 good" in r.stdout and "STALE LINK" in r.stdout
    key = tmp_path / "k"
    key.write_text("not a key")
    r = subprocess.run([*monitor, "--signing-key", str(key), "--duration-s", "0.1"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "expected 32 raw bytes or 64 hex digits" in r.stderr


def test_telemetry_session_keeps_the_log_when_the_run_diverges(tmp_path):
    import numpy as np

    from conex_jsb.telemetry.cli import TelemetryError, telemetry_session
    from conex_jsb.telemetry.mcap.reader import open_log

    class Diverged(RuntimeError):
        t_s = 1.25

    args = parser().parse_args(["tunnel", "--mcap", str(tmp_path / "d.mcap")])
    with pytest.raises(Diverged):
        with telemetry_session(args, None, {"load_name": "conex-2k"}) as tel:
            for s in synthetic_run(1.25):
                tel.sink.write(s)
            raise Diverged("a state left the guard bounds")
    log = open_log(tmp_path / "d.mcap")              # closed properly: complete
    assert log.count("/conex/load_state") == 126
    ev = [m for _, _, m in log.iter_json("/conex/events")]
    assert ev[-1]["kind"] == "divergence" and ev[-1]["t_s"] == 1.25
    with telemetry_session(parser().parse_args(["tunnel"]), None) as tel:
        assert tel is None
    with pytest.raises(TelemetryError, match="MAVLink target"):
        with telemetry_session(parser().parse_args(["tunnel", "--mavlink", "udpout:nowhere"]), None):
            pass
