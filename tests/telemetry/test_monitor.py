"""The ground-station monitor end to end over real UDP on 127.0.0.1, directly
and through MAVProxy (a ground station nobody on this team wrote)."""
import subprocess
import sys
import threading
import time

import pytest

from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.reader import open_log
from conex_jsb.telemetry.monitor import GroundMonitor
from conex_jsb.telemetry.settings import load_settings

from helpers import MAVPROXY, needs_mavproxy
from telemetry_synth import free_udp_port, synthetic_sample

SETTINGS = load_settings(overrides={"mavlink": {"throttle_wall_clock": False},
                                    "monitor": {"stale_link_s": 0.5, "lco_window_s": 5.0}})


def start_monitor(port, mcap=None):
    mon = GroundMonitor(SETTINGS.monitor, mcap_path=mcap)
    stop = threading.Event()
    th = threading.Thread(target=mon.run, kwargs=dict(listen=f"udpin:127.0.0.1:{port}", show=False,
                                                      stop=stop.is_set), daemon=True)
    th.start()
    time.sleep(0.2)
    return mon, stop, th


def fly(port, duration_s, pace_s=0.002, **kw):
    """A synthetic run streamed at ~5x real time."""
    sink = MavlinkSink(f"udpout:127.0.0.1:{port}", settings=SETTINGS.mavlink)
    sink.open({})
    n = int(duration_s * 100)
    for i in range(n + 1):
        sink.write(synthetic_sample(i / 100, **kw))
        time.sleep(pace_s)
    time.sleep(0.3)
    sink.close()
    return sink


def test_monitor_receives_shows_alarms_and_records(tmp_path, udp_port):
    rec = tmp_path / "received.mcap"
    mon, stop, th = start_monitor(udp_port, rec)
    fly(udp_port, 6.0, lco_amp_deg=12.0, rear_slack_after_s=4.0, ach_on_after_s=2.0)
    alarms_live = mon.alarms()
    table = mon.table()                                   # renders without a terminal
    time.sleep(0.7)                                       # > stale_link_s with nothing arriving
    alarms_after = mon.alarms()
    stop.set()
    th.join(5)
    st = mon.receiver.stats
    assert st.per_message["CONEX_LOAD_STATE"] == 301 and st.bad == 0 and st.lost == 0
    assert st.per_message["HEARTBEAT"] >= 1
    assert mon.values["T1_lb"] == 0.0 and mon.values["ach_on"] == 1.0
    assert any(a.startswith("REAR CABLE SLACK") for a in alarms_live)
    assert any(a.startswith("LCO") for a in alarms_live)            # 12 deg roll > 10 deg limit
    assert not any(a.startswith("STALE") for a in alarms_live)
    assert any(a.startswith("STALE LINK") for a in alarms_after)
    assert table.row_count >= 6
    # what arrived is in the MCAP file: raw MAVLink topics and the reassembled load samples
    c = open_log(rec)
    assert c.count("/mavlink/CONEX_LOAD_STATE") == 301
    assert c.count("/conex/load_state") == 301
    assert c.count("/monitor/link") >= 1
    texts = [m["text"] for _, _, m in c.iter_json("/mavlink/STATUSTEXT")]
    assert any("ACH on" in t for t in texts)
    samples = [m for _, _, m in c.iter_json("/conex/cable_tensions")]
    assert samples[-1]["T1_lb"] == 0.0 and samples[0]["T3_lb"] == pytest.approx(520.0)


def test_hook_force_alarm():
    mon = GroundMonitor(SETTINGS.monitor)
    mon.values.update({"tau_fwd_g": 2.9, "tau_rear_g": 0.4})
    assert any(a.startswith("HOOK FORCE: tau_fwd_g") for a in mon.alarms())
    mon.values["tau_fwd_g"] = 1.0
    assert not any(a.startswith("HOOK FORCE") for a in mon.alarms())


def test_rear_slack_alarm_uses_the_streams_one_threshold():
    """One slack threshold (telemetry.mavlink.slack_threshold_lb): the monitor's alarm by default, a run's
    configuration reaches it, and [telemetry.monitor] has no second one."""
    assert GroundMonitor(SETTINGS.monitor).slack_threshold_lb == load_settings().mavlink.slack_threshold_lb == 1.0
    s = load_settings(overrides={"mavlink": {"slack_threshold_lb": 10.0}})
    mon = GroundMonitor(s.monitor, slack_threshold_lb=s.mavlink.slack_threshold_lb)
    mon.values.update({"T1_lb": 5.0, "T2_lb": 300.0})
    assert [a for a in mon.alarms() if a.startswith("REAR CABLE SLACK")] == ["REAR CABLE SLACK: T1 = 5 lb"]
    preset = GroundMonitor(s.monitor)                       # the presets' 1.0 lb: 5 lb is taut
    preset.values.update(mon.values)
    assert not any(a.startswith("REAR CABLE SLACK") for a in preset.alarms())
    with pytest.raises(ValueError, match=r"key 'telemetry.monitor.slack_threshold_lb' = 2.0 is unknown"):
        load_settings(overrides={"monitor": {"slack_threshold_lb": 2.0}})


def test_bad_datagrams_on_the_wire_are_counted_and_good_ones_decoded(udp_port):
    import socket

    mon, stop, th = start_monitor(udp_port)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for junk in (b"\x00\x01\x02", b"\xfd\x09\x00\x00\x00", b"hello ground station"):
        tx.sendto(junk, ("127.0.0.1", udp_port))
    fly(udp_port, 0.5)
    stop.set()
    th.join(5)
    tx.close()
    st = mon.receiver.stats
    assert st.bad >= 3
    assert st.per_message["CONEX_LOAD_STATE"] == 26        # 0.5 s at 50 Hz


@needs_mavproxy
def test_mavproxy_relays_the_stream_to_the_monitor(tmp_path):
    p_in, p_out = free_udp_port(), free_udp_port()
    proxy = subprocess.Popen([sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{p_in}",
                              f"--out=udpout:127.0.0.1:{p_out}", "--daemon", "--nowait", "--no-state",
                              "--default-modules=", "--mav20"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=tmp_path)
    try:
        mon, stop, th = start_monitor(p_out)
        # MAVProxy takes a while to start (longer on a busy machine): stream until it relays
        deadline = time.monotonic() + 40
        while mon.receiver.stats.per_message["CONEX_LOAD_STATE"] == 0 and time.monotonic() < deadline:
            fly(p_in, 0.2, pace_s=0.004)
        before = mon.receiver.stats.per_message["CONEX_LOAD_STATE"]
        assert before > 0, "MAVProxy relayed nothing within 40 s"
        sink = fly(p_in, 3.0, pace_s=0.004)
        time.sleep(1.0)
        stop.set()
        th.join(5)
    finally:
        proxy.terminate()
        try:
            out = proxy.communicate(timeout=10)[0].decode(errors="replace")
        except subprocess.TimeoutExpired:
            proxy.kill()
            out = ""
    st = mon.receiver.stats
    assert "Detected vehicle 1:1" in out or st.good > 0, out[-2000:]
    # MAVProxy forwards the conex messages it cannot decode itself, intact
    relayed = st.per_message["CONEX_LOAD_STATE"] - before
    sent = sink.stats.sent["CONEX_LOAD_STATE"]
    # (MAVProxy is one Python process among many on a busy test machine: allow it to drop some)
    assert sent == 151 and relayed >= 0.5 * sent, (relayed, sent, dict(st.per_message), out[-2000:])
    assert st.per_message["ATTITUDE"] >= relayed // 2 and st.bad == 0
