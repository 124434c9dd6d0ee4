"""A signed link is closed to commands: `conex-jsb tunnel ... --mavlink-signing-key KEY --realtime F` refuses an
unsigned PARAM_SET and COMMAND_LONG and one signed with another key (never applied, counted in SYS_STATUS,
reported in STATUSTEXT and the MCAP's events) and applies one signed with the key. A pymavlink ground station
on real UDP on 127.0.0.1; the MCAP read back with the mcap reader."""
import os
import time

import pytest
from pymavlink import mavutil

from conex_jsb.telemetry.mavlink import conex_dialect
from conex_jsb.telemetry.mavlink.receiver import signing_timestamp
from conex_jsb.telemetry.mcap.reader import load_log

from test_ground_station import SIM_S, Station, _tunnel
from test_mavlink_stream import conex_receiver

REAL32 = mavutil.mavlink.MAV_PARAM_TYPE_REAL32
LOG_WAIT_S = 20.0      # wall time the events may take to reach the MCAP file behind the run (writer queue + flush)


def _logged_events(log, fixed) -> list[tuple[str, str]]:
    """The link and parameter events in what is on disk of ``log`` (recovered into ``fixed``: the run may still
    be writing it, or have been killed)."""
    from conex_jsb.telemetry.mcap.reader import recover
    try:
        recover(log, fixed)
        return [(m["kind"], m["text"]) for _, _, m in load_log(fixed).iter_json("/conex/events")
                if m["kind"] in ("link", "param")]
    except Exception:           # a file being written: nothing readable yet
        return []


def encoder(key=None):
    """A ground station's MAVLink 2 encoder: unsigned, or signing with ``key`` (its own stream: link id 7)."""
    enc = conex_dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.link_id = key, True, 7
        enc.signing.timestamp = signing_timestamp()
    return enc


def test_a_signed_link_refuses_unsigned_and_wrongly_signed_commands(tmp_path, udp_port):
    key = os.urandom(32)
    (tmp_path / "key").write_bytes(key)
    st = Station(udp_port)
    st.conn.close()
    st.conn = conex_receiver(udp_port, key)            # the station reads the signed stream with the key
    log = tmp_path / "run.mcap"
    proc = _tunnel(tmp_path, udp_port, 60, 3.0, "--mcap", str(log), "--mavlink-signing-key", str(tmp_path / "key"))

    def send(enc, msg):
        st.conn.write(msg.pack(enc))

    def ach_k():
        st.params.pop("ACH_K", None)
        st.conn.mav.param_request_read_send(1, 1, b"ACH_K", -1)       # a read needs no signature
        st.wait_sim(lambda m: "ACH_K" in st.params, SIM_S, proc, "ACH_K")
        return st.params["ACH_K"][0]

    try:
        st.wait(lambda m: m.get_type() == "ATTITUDE", 90, "ATTITUDE")
        k_old = ach_k()
        wrong, unsigned = encoder(os.urandom(32)), encoder()
        for enc, why in ((unsigned, "unsigned"), (wrong, "wrong signature")):
            send(enc, enc.param_set_encode(1, 1, b"ACH_K", 30.0, REAL32))
            st.wait_sim(lambda m: m.get_type() == "STATUSTEXT" and m.text == f"link: PARAM_SET refused: {why}",
                        SIM_S, proc, f"the {why} PARAM_SET's refusal")
        send(unsigned, unsigned.command_long_encode(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                    mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        st.wait_sim(lambda m: m.get_type() == "STATUSTEXT" and m.text == "link: COMMAND_LONG refused: unsigned",
                    SIM_S, proc, "the COMMAND_LONG's refusal")
        st.wait_sim(lambda m: m.get_type() == "SYS_STATUS" and m.errors_count1 == 3, SIM_S, proc,
                    "SYS_STATUS counting 3 refused commands")
        assert ach_k() == pytest.approx(k_old, rel=1e-6)             # never applied
        right = encoder(key)
        send(right, right.param_set_encode(1, 1, b"ACH_K", 30.0, REAL32))
        st.wait_sim(lambda m: m.get_type() == "STATUSTEXT" and m.text.startswith("ACH_K = 30"), SIM_S, proc,
                    "the signed set applied")
        assert ach_k() == pytest.approx(30.0)
        # the log is written behind the run (the writer's queue, then a flush each flush_interval_s of wall time):
        # the events reach the file within seconds; the run is then killed and the log read from its remains
        deadline = time.monotonic() + LOG_WAIT_S
        while time.monotonic() < deadline:
            if sum(k == "link" for k, _ in _logged_events(log, tmp_path / "fixed.mcap")) >= 3:
                break
            time.sleep(0.25)
    finally:
        proc.kill()
        proc.communicate(timeout=30)
        st.conn.close()
    time.sleep(0.1)
    events = _logged_events(log, tmp_path / "fixed.mcap")
    assert events[:3] == [("link", "PARAM_SET refused: unsigned"), ("link", "PARAM_SET refused: wrong signature"),
                          ("link", "COMMAND_LONG refused: unsigned")], events
