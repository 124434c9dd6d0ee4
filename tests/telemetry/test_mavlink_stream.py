"""MavlinkSink over real UDP on 127.0.0.1, checked with pymavlink's mavutil."""
import math
import os
import socket
import threading
import time

import pytest
from pymavlink import mavutil

from conex_jsb.telemetry.mavlink.streamer import NAMED_VALUES, MavlinkSink, read_signing_key
from conex_jsb.telemetry.mavlink.streamer import SigningKeyError, open_connection
from conex_jsb.telemetry.settings import load_settings

from telemetry_synth import synthetic_sample


def unthrottled():
    return load_settings(overrides={"mavlink": {"throttle_wall_clock": False}}).mavlink


class Collector(threading.Thread):
    """Reads a mavutil connection in the background until stopped."""

    def __init__(self, conn):
        super().__init__(daemon=True)
        self.conn, self.msgs, self.stop = conn, [], threading.Event()
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)   # a loaded test machine

    def run(self):
        while not self.stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def finish(self, linger_s=0.5):
        time.sleep(linger_s)
        self.stop.set()
        self.join(2)
        self.conn.close()
        return self.msgs


def stream(port, samples, settings=None, pace_s=0.002, **kw):
    sink = MavlinkSink(f"udpout:127.0.0.1:{port}", settings=settings or unthrottled(), **kw)
    sink.open({})
    for s in samples:
        sink.write(s)
        if pace_s:
            time.sleep(pace_s)
    time.sleep(0.3)
    sink.close()
    return sink


def test_standard_messages_reach_a_common_dialect_receiver(udp_port):
    rx = Collector(mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", dialect="common"))
    rx.start()
    samples = [synthetic_sample(i / 100) for i in range(201)]       # 2 s of simulation at 100 Hz
    stream(udp_port, samples)
    msgs = rx.finish()
    by = {}
    for m in msgs:
        by.setdefault(m.get_type(), []).append(m)
    hb = by["HEARTBEAT"][0]
    assert hb.type == mavutil.mavlink.MAV_TYPE_HELICOPTER
    # rates follow simulation time: 2 s at 50 Hz -> 101 ATTITUDE (both ends), 10 Hz -> 21
    assert len(by["ATTITUDE"]) == 101
    assert len(by["GLOBAL_POSITION_INT"]) == 21 and len(by["VFR_HUD"]) == 21
    att = by["ATTITUDE"][10]
    s = samples[att.time_boot_ms // 10]
    assert att.roll == pytest.approx(math.radians(s["phi_deg"]), abs=1e-6)
    assert att.yaw == pytest.approx(math.radians(s["psi_deg"]), abs=1e-6)
    hud = by["VFR_HUD"][0]
    assert hud.airspeed == pytest.approx(60 * 1852 / 3600, rel=1e-4)
    gpi = by["GLOBAL_POSITION_INT"][0]
    cfg = unthrottled()
    assert gpi.lat / 1e7 == pytest.approx(cfg.origin_lat_deg, abs=1e-4)
    assert gpi.alt / 1000 == pytest.approx((cfg.origin_alt_ft - 19.0) * 0.3048, abs=0.01)
    names = {m.name for m in by["NAMED_VALUE_FLOAT"]}
    assert names == {n for n in NAMED_VALUES if n in samples[0]}
    assert all(len(n) <= 10 for n in names)
    nv = next(m for m in by["NAMED_VALUE_FLOAT"] if m.name == "T3_lb")
    assert nv.value == pytest.approx(520.0)
    # a receiver that does not know the conex dialect sees its messages as unknown ids, not errors
    assert any(m.get_type().startswith("UNKNOWN_431") for m in msgs)


def conex_receiver(port, key=None):
    conn = open_connection(f"udpin:127.0.0.1:{port}", 255, 190)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=None)
    return conn


def test_conex_messages_decode_with_mavutil_and_the_generated_dialect(udp_port):
    rx = Collector(conex_receiver(udp_port))
    rx.start()
    samples = [synthetic_sample(i / 100, ach_on_after_s=0.5, rear_slack_after_s=0.8) for i in range(101)]
    stream(udp_port, samples)
    msgs = rx.finish()
    load = [m for m in msgs if m.get_type() == "CONEX_LOAD_STATE"]
    cab = [m for m in msgs if m.get_type() == "CONEX_CABLE_TENSIONS"]
    ctl = [m for m in msgs if m.get_type() == "CONEX_CONTROLLERS"]
    assert len(load) == 51
    m = load[20]
    s = samples[m.time_boot_ms // 10]
    for f in ("phi_deg", "psi_deg", "p_dps", "x_ft", "z_ft", "airspeed_kt"):
        assert getattr(m, f) == pytest.approx(s[f], rel=1e-5, abs=1e-5), f
    assert cab[0].slack_mask == 0 and cab[-1].slack_mask == 0b0011          # cables 1, 2 went slack
    assert ctl[0].ach_on == 0 and ctl[-1].ach_on == 1
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any("ACH on" in t for t in texts) and any("cable 1 slack" in t for t in texts)


def test_signed_stream_accepted_with_the_key_and_rejected_without(tmp_path):
    key = os.urandom(32)
    good = tmp_path / "key.hex"
    good.write_text(key.hex() + "\n")
    assert read_signing_key(good) == key
    samples = [synthetic_sample(i / 100) for i in range(51)]
    p1, p2 = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    ports = []
    for p in (p1, p2):
        p.bind(("127.0.0.1", 0))
        ports.append(p.getsockname()[1])
        p.close()
    right = Collector(conex_receiver(ports[0], key))
    wrong = Collector(conex_receiver(ports[1], os.urandom(32)))
    right.start(), wrong.start()
    for port in ports:
        stream(port, samples, signing_key_file=str(good))
    ok, bad = right.finish(), wrong.finish()
    assert sum(m.get_type() == "CONEX_LOAD_STATE" for m in ok) == 26
    assert all(m.get_signed() for m in ok if hasattr(m, "get_signed"))
    assert not [m for m in bad if m.get_type() != "BAD_DATA"], "a receiver with another key accepted messages"


def test_bad_signing_key_file_is_a_clear_error(tmp_path):
    f = tmp_path / "short.key"
    f.write_bytes(b"too short")
    with pytest.raises(SigningKeyError, match="expected 32 raw bytes or 64 hex digits"):
        MavlinkSink("udpout:127.0.0.1:9", signing_key_file=str(f))
    with pytest.raises(SigningKeyError, match="cannot read"):
        read_signing_key(tmp_path / "missing.key")


def _timed_writes(sink, samples, control):
    """(99th-percentile, worst) time of write() over ``samples``, the total, and the 99th percentile of the same
    writes to ``control`` (a sink never opened: no sender, no socket), each timed right after its twin: the
    scheduling and GIL pauses a loaded machine gives one, it gives the other."""
    times, ctrl, t0 = [], [], time.perf_counter()
    for s in samples:
        a = time.perf_counter()
        sink.write(s)
        b = time.perf_counter()
        control.write(s)
        times.append(b - a)
        ctrl.append(time.perf_counter() - b)
    total = time.perf_counter() - t0 - sum(ctrl)
    times.sort()
    ctrl.sort()
    return (times[int(0.99 * (len(times) - 1))], times[-1], ctrl[int(0.99 * (len(ctrl) - 1))]), total


def test_simulation_never_waits_on_the_network(udp_port):
    """No ground station, then one that vanishes mid-run, then one that never
    reads: write() stays cheap throughout and the stream goes on."""
    samples = [synthetic_sample(i / 100) for i in range(3000)]
    # 1. nobody listening
    sink = MavlinkSink(f"udpout:127.0.0.1:{udp_port}", settings=unthrottled())
    sink.open({})
    control = MavlinkSink(f"udpout:127.0.0.1:{udp_port}", settings=unthrottled())     # never opened
    worst_absent, total_absent = _timed_writes(sink, samples[:1000], control)
    # 2. a receiver that appears, reads, then is stopped mid-run
    rx = Collector(conex_receiver(udp_port))
    rx.start()
    time.sleep(0.1)
    _timed_writes(sink, samples[1000:1500], control)
    time.sleep(0.2)
    got = rx.finish(linger_s=0.0)                   # socket closed: the ground station is gone
    sent_when_gone = sink.stats.sent["CONEX_LOAD_STATE"]
    worst_gone, total_gone = _timed_writes(sink, samples[1500:2500], control)
    # 3. a receiver that binds the port and never reads (its buffer fills)
    deaf = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    deaf.bind(("127.0.0.1", udp_port))
    worst_deaf, total_deaf = _timed_writes(sink, samples[2500:], control)
    time.sleep(0.3)
    sent_before_close = sink.stats.sent["CONEX_LOAD_STATE"]
    t0 = time.perf_counter()
    sink.close()
    close_s = time.perf_counter() - t0
    deaf.close()
    assert any(m.get_type() == "CONEX_LOAD_STATE" for m in got), "the receiver heard nothing"
    # a write that waited on the network would block for good (or for a socket timeout, seconds): the
    # bound on the single worst call is set by that failure mode, not by scheduling; a fresh-clone CI run
    # saw one GC/scheduler pause of 279 ms, so 1 s. The 99th percentile carries the "cheap" promise, as
    # the excess over the same writes to a sink with no sender and no socket, timed in turn with them: a
    # loaded machine's pauses (a p99 of 4.3 ms seen beside six other engineers' work) fall on both alike.
    for p99, worst, p99_control in (worst_absent, worst_gone, worst_deaf):
        assert p99 - p99_control < 0.002, \
            f"99 % of write() calls under {p99 * 1e3:.2f} ms, {p99_control * 1e3:.2f} ms with no network behind"
        assert worst < 1.0, f"a write() took {worst * 1e3:.1f} ms"
    per_write = max(total_absent / 1000, total_gone / 1000, total_deaf / 500)
    assert per_write < 1e-3, f"{per_write * 1e6:.0f} us per write()"
    assert close_s < 1.5
    # the sender kept going after the receiver vanished (on a busy machine it may also have
    # dropped the oldest snapshots from its queue: that is the design, never blocking)
    assert sent_before_close > sent_when_gone + 100


def test_wall_clock_throttle_caps_a_fast_run():
    port = 9  # discard: nobody listens
    s = load_settings().mavlink                     # throttle_wall_clock = true
    sink = MavlinkSink(f"udpout:127.0.0.1:{port}", settings=s)
    sink.open({})
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 0.5:             # ~ hundreds of times real time
        sink.write(synthetic_sample(i / 100))
        i += 1
    time.sleep(0.2)
    sink.close()
    assert i > 2000
    assert sink.stats.sent["ATTITUDE"] <= 0.5 * 50 + 3


def test_a_flight_sends_the_aircraft_in_the_standard_messages(udp_port):
    rx = Collector(mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", dialect="common"))
    rx.start()
    samples = [synthetic_sample(i / 100, aircraft=True) for i in range(21)]
    stream(udp_port, samples)
    msgs = rx.finish()
    att = next(m for m in msgs if m.get_type() == "ATTITUDE")
    gpi = next(m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT")
    hud = next(m for m in msgs if m.get_type() == "VFR_HUD")
    assert att.roll == pytest.approx(math.radians(1.0)) and att.pitch == pytest.approx(math.radians(3.0))
    assert gpi.lat == round(35.0 * 1e7) and gpi.lon == round(-117.0 * 1e7)
    assert gpi.alt == round(500.0 * 0.3048 * 1000) and gpi.hdg == 9000
    assert hud.heading == 90
    # the load itself still goes out in the conex messages and as named values
    assert any(m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "phi_deg" for m in msgs)


@pytest.mark.parametrize("url", ["udpout:127.0.0.1", "serial:/dev/ttyS0", "udpout:127.0.0.1:99999", "14550"])
def test_a_bad_target_is_refused_before_the_run(url):
    with pytest.raises(ValueError, match="MAVLink target"):
        MavlinkSink(url)
