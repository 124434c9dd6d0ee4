"""What a ground station meets when it connects to a paced `conex-jsb tunnel ... --mavlink --realtime F` with
controllers (pymavlink's mavutil and MAVProxy on real UDP on 127.0.0.1): the parameter list from the first
HEARTBEAT on, COMMAND_LONG acknowledged, AUTOPILOT_VERSION stating what the vehicle does, SYS_STATUS without a
failed sensor, the slack/taut STATUSTEXTs rate-limited while the MCAP keeps every event."""
import socket
import subprocess
import threading
import time

import pytest
from pymavlink import mavutil

from conex_jsb.telemetry.mcap.reader import load_log
from conex_jsb.telemetry.settings import load_settings

from test_ground_station import MAVPROXY, NAMES, Station, _tunnel

DURATION_S, PACE = 20.0, 4.0
mav = mavutil.mavlink


@pytest.fixture(scope="module")
def station_run(tmp_path_factory):
    """The run and what the station saw, asking the moment the first HEARTBEAT arrived."""
    tmp = tmp_path_factory.mktemp("connect")
    from telemetry_synth import free_udp_port
    port = free_udp_port()
    st = Station(port)
    proc = _tunnel(tmp, port, DURATION_S, PACE, "--mcap", str(tmp / "run.mcap"))
    seen = {}
    try:
        hb = st.wait(lambda m: m.get_type() == "HEARTBEAT", 120, "HEARTBEAT")
        t_hb = time.monotonic()
        st.conn.mav.param_request_list_send(1, 1)
        seen["asked_after_s"] = time.monotonic() - t_hb
        st.wait(lambda m: len(st.params) and len(st.params) == next(iter(st.params.values()))[1], 10,
                "every PARAM_VALUE")
        seen["hb"] = hb
        seen["params"] = dict(st.params)
        st.conn.mav.command_long_send(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                      0, 0, 0, 0, 0, 0)
        seen["ack"] = st.wait(lambda m: m.get_type() == "COMMAND_ACK", 5, "COMMAND_ACK")
        seen["version"] = st.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION", 5, "AUTOPILOT_VERSION")
        st.conn.mav.command_long_send(1, 1, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 10)
        seen["unsupported"] = st.wait(lambda m: m.get_type() == "COMMAND_ACK", 5, "COMMAND_ACK of a takeoff")
        seen["sys_status"] = st.wait(lambda m: m.get_type() == "SYS_STATUS", 5, "SYS_STATUS")
        proc.communicate(timeout=120)
        assert proc.returncode == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        st.conn.close()
    return seen, st.texts, load_log(tmp / "run.mcap")


def test_the_parameter_list_is_there_from_the_first_heartbeat(station_run):
    seen, _, _ = station_run
    assert seen["asked_after_s"] < 0.1
    assert NAMES <= set(seen["params"])


def test_command_long_is_acknowledged_and_autopilot_version_says_what_the_vehicle_does(station_run):
    seen, _, _ = station_run
    assert (seen["ack"].command, seen["ack"].result) == (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_RESULT_ACCEPTED)
    caps = seen["version"].capabilities
    assert caps & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 and caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    for none in ("FTP", "MISSION_INT", "MISSION_FLOAT", "MISSION_FENCE", "MISSION_RALLY"):
        assert not caps & getattr(mav, f"MAV_PROTOCOL_CAPABILITY_{none}"), none
    assert (seen["unsupported"].command, seen["unsupported"].result) == (mav.MAV_CMD_NAV_TAKEOFF,
                                                                         mav.MAV_RESULT_UNSUPPORTED)


def test_sys_status_reports_no_failed_sensor(station_run):
    s = station_run[0]["sys_status"]
    fence = mav.MAV_SYS_STATUS_GEOFENCE
    assert s.onboard_control_sensors_present == s.onboard_control_sensors_enabled == 0
    assert s.onboard_control_sensors_health & fence == fence         # not breached


def test_slack_statustexts_are_rate_limited_and_the_log_keeps_every_event(station_run):
    _, texts, log = station_run
    said = [t for _, t in texts if t.startswith("slack: ")]
    logged = [m for _, _, m in log.iter_json("/conex/events") if m["kind"] == "slack"]
    interval = load_settings().mavlink.slack_statustext_interval_s
    assert said and len(said) <= DURATION_S / interval + 1, said
    assert len(logged) > len(said), (len(logged), said)
    held = sum(int(t.rsplit("(+", 1)[1].split()[0]) for t in said if "(+" in t)
    assert len(said) + held <= len(logged)                           # those not said are counted


def test_mavproxy_connects_without_ftp_timeout_or_fence_breach(tmp_path):
    from telemetry_synth import free_udp_port
    port = free_udp_port()
    sim = _tunnel(tmp_path, port, 60, 3.0)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as wait:     # MAVProxy asks for FTP at its start:
        wait.bind(("127.0.0.1", port))                                 # start it once the vehicle is there
        wait.settimeout(120)
        wait.recv(4096)
    mpx = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--non-interactive",
                            f"--state-basedir={tmp_path}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, cwd=tmp_path)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(mpx.stdout.readline, "")), daemon=True)
    reader.start()
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not any("Received 12 parameters" in x for x in lines):
            time.sleep(0.2)
        time.sleep(2.0)                 # a fence or FTP complaint would follow the first SYS_STATUS / request
    finally:
        for p in (mpx, sim):
            p.terminate()
        mpx.wait(20)
        sim.communicate(timeout=20)
        reader.join(5)
    out = "".join(lines)
    assert "Detected vehicle 1:1" in out and "Received 12 parameters" in out, out
    low = out.lower()
    assert "fence breach" not in low and "timed out" not in low, out
