"""Where the chunks of a run are cut changes nothing: one row at a time (``write``, a chunk of one row) and
chunks of any length make the same MCAP bytes per channel and the same MAVLink picks (the sinks' state
across chunks: sequence numbers, rates, the helicopter's once a second, events)."""
import numpy as np
import pytest

from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.reader import open_log
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.settings import load_settings
from conex_jsb.telemetry.sink import one_row

from telemetry_synth import synthetic_run


def _samples(flight: bool = False):
    s = synthetic_run(3.0, ach_on_after_s=1.0, rear_slack_after_s=2.0, aircraft=True)
    if flight:                                      # a host flight: the aircraft's pose and the hooks in E
        for i, r in enumerate(s):
            r.update({"ac_x_ft": 0.5 * i, "ac_y_ft": 0.1, "ac_z_ft": -300.0, "hook_fwd_x_ft": 0.5 * i + 8.0,
                      "hook_fwd_y_ft": 0.0, "hook_fwd_z_ft": -290.0, "hook_rear_x_ft": 0.5 * i - 6.0,
                      "hook_rear_y_ft": 0.0, "hook_rear_z_ft": -291.0})
    s[50]["phi_deg"] = float("nan")                 # not JSON: written as null either way
    s[60]["T3_lb"] = float("inf")
    s[70]["y_ft"], s[71]["q_dps"], s[72]["z_ft"] = 1e-05, 1e16, -2.5e-300    # exponent forms
    return s


def _columns(samples):
    return {k: np.array([s[k] for s in samples]) for k in samples[0]}


@pytest.mark.parametrize("flight", [False, True], ids=["tunnel", "flight"])
def test_mcap_chunks_equal_rows_byte_for_byte(tmp_path, flight):
    samples = _samples(flight)
    cols = _columns(samples)
    a, b = McapSink(tmp_path / "rows.mcap"), McapSink(tmp_path / "chunks.mcap")
    a.open({})
    for s in samples:
        a.write(s)
    a.close()
    b.open({})
    for lo in range(0, len(samples), 37):
        b.write_columns({k: v[lo:lo + 37] for k, v in cols.items()})
    b.close()
    la, lb = open_log(a.path), open_log(b.path)
    assert la.complete and lb.complete
    for topic in ("/conex/load_state", "/conex/hook_forces", "/conex/cable_tensions", "/conex/controllers",
                  "/conex/aircraft", "/conex/events", "/tf", "/scene"):
        ra = [(m.log_time, m.sequence, m.data) for m in la.messages if la.channels[m.channel_id].topic == topic]
        rb = [(m.log_time, m.sequence, m.data) for m in lb.messages if lb.channels[m.channel_id].topic == topic]
        assert ra and ra == rb, topic


def test_mcap_rate_setting_decimates_in_simulation_time(tmp_path):
    st = load_settings(overrides={"mcap": {"rate_hz": 20.0}}).mcap
    sink = McapSink(tmp_path / "r.mcap", st)
    sink.open({})
    sink.write_columns(_columns(synthetic_run(2.0)))
    sink.close()
    times = [m["t_s"] for _, _, m in open_log(sink.path).iter_json("/conex/load_state")]
    assert len(times) == 41 and np.allclose(np.diff(times), 0.05)


def test_mavlink_chunks_pick_the_rows_write_would():
    st = load_settings(overrides={"mavlink": {"throttle_wall_clock": False, "queue_depth": 100000}}).mavlink
    samples = _samples()
    picks = []
    for chunked in (False, True):
        sink = MavlinkSink("udpout:127.0.0.1:9", st)     # never opened: what the sender would send
        if chunked:
            cols = _columns(samples)
            for lo in range(0, len(samples), 50):
                sink._pick({k: v[lo:lo + 50] for k, v in cols.items()})
        else:
            for s in samples:
                sink._pick(one_row(s))
        picks.append([(i[0], i[1], i[2]["t_s"], i[2]["slack_mask"]) if i[0] == "sample" else i for i in sink._queue])
    assert picks[0] == picks[1]
    att = [q for q in picks[0] if q[:2] == ("sample", ["ATTITUDE"])]
    assert len(att) == 151 and att[-1][3] == 0b0011                   # 50 Hz over 3 s, both ends; 1, 2 slack
    assert sum(1 for q in picks[0] if q[:2] == ("sample", ["VFR_HUD"])) == 31
    assert [q[3] for q in picks[0] if q[0] == "event"] == ["ACH on", "cable 1 slack", "cable 2 slack"]


def test_throttled_mavlink_keeps_each_rates_newest_row():
    sink = MavlinkSink("udpout:127.0.0.1:9", load_settings().mavlink)
    sink._pick(_columns(synthetic_run(1.0)))
    assert len(sink._newest) == len(sink._rates) and {r["t_s"] for r in sink._newest.values()} == {1.0}
    assert not sink._queue                                           # no event in this chunk
