"""End to end through the user's command: `conex-jsb tunnel --mavlink udpout:... --mcap ...`, received by
pymavlink's mavutil over real UDP on 127.0.0.1 and read back with the mcap reader."""

import shutil
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader
from pymavlink import mavutil

from test_mavlink_stream import Collector

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")


def test_cli_tunnel_streams_mavlink_and_logs_mcap(tmp_path, udp_port):
    rx = Collector(mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", dialect="common"))
    rx.start()
    log = tmp_path / "run.mcap"
    res = subprocess.run([CLI, "tunnel", "--airspeed", "78", "--duration", "6", "--perturb", "psi_deg=3",
                          "--out", str(tmp_path / "run.csv"), "--mavlink", f"udpout:127.0.0.1:{udp_port}",
                          "--mcap", str(log), "--realtime", "3"], capture_output=True, text=True, timeout=120)
    msgs = rx.finish()
    assert res.returncode == 0, res.stderr
    assert "warning: --mavlink" not in res.stderr      # paced: no burst warning
    kinds = {m.get_type() for m in msgs}
    assert {"HEARTBEAT", "ATTITUDE", "VFR_HUD", "NAMED_VALUE_FLOAT"} <= kinds, kinds
    hb = next(m for m in msgs if m.get_type() == "HEARTBEAT")
    assert hb.type == mavutil.mavlink.MAV_TYPE_HELICOPTER
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert max(abs(m.yaw) for m in att) > 0.01  # the 3 deg yaw perturbation is on the wire
    with log.open("rb") as fh:
        topics = {}
        for _, channel, _ in make_reader(fh).iter_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
    assert topics.get("/conex/load_state", 0) == 601  # 6 s at 100 Hz, every sample
    assert (tmp_path / "run.csv").exists()


def test_cli_mavlink_without_realtime_warns_of_bursts(tmp_path, udp_port):
    """Unpaced, the stream comes in bursts; the command says so on stderr (and still runs)."""
    res = subprocess.run([CLI, "tunnel", "--duration", "1", "--out", str(tmp_path / "run.csv"),
                          "--mavlink", f"udpout:127.0.0.1:{udp_port}"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    warnings = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "--realtime" in warnings[0], res.stderr
