"""The writer process (worker.py), and the writer thread beside it: the same log as writing in the
simulation's thread, MAVLink sent from it over real UDP, and crash safety both ways: the
simulation's process SIGKILLed (the writer finishes the file) and the writer
SIGKILLed (the run goes on; the log loses at most the last second)."""
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.telemetry.feed import Feeder
from conex_jsb.telemetry.mavlink import MavlinkSink
from conex_jsb.telemetry.mcap.reader import load_log, open_log
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.settings import TelemetryConfigError, load_settings
from conex_jsb.telemetry.sink import FanoutSink
from conex_jsb.telemetry.threaded import ThreadSink
from conex_jsb.telemetry.worker import ProcessSink
from conex_jsb.units import kt_to_fps

from telemetry_synth import free_udp_port

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the writer process needs fork")

TOPICS = ("/conex/run_config", "/conex/load_state", "/conex/hook_forces", "/conex/cable_tensions",
          "/conex/events", "/tf", "/scene")


@pytest.fixture(scope="module")
def chunks():
    """A real tunnel run's chunks, as the simulation hands them to on_rows."""
    cfg = load_config("conex-2k")
    out = []
    simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0), None, 0.0, 4.0), 4.0,
                    on_rows=lambda t, o, extra=None: out.append((t.copy(), o.copy())))
    return cfg, out


def _messages(path, topic):
    c = open_log(path)
    return [(m.log_time, m.sequence, m.data) for m in c.messages if c.channels[m.channel_id].topic == topic]


@pytest.mark.parametrize("mode", ["process", "thread"])
def test_a_writer_beside_the_run_writes_the_log_and_mavlink_written_inline(tmp_path, chunks, mode):
    """The writer process and the writer thread (threaded.py) against writing in the simulation's thread: the
    same MCAP messages, the same MAVLink counts (and packets over real UDP), events in order between chunks,
    and the caller free to reuse its arrays once ``chunk`` returns."""
    cfg, rows = chunks
    mav_st = load_settings(overrides={"mavlink": {"throttle_wall_clock": False}}).mavlink
    got = {}
    for m in ("inline", mode):
        port = free_udp_port()
        rx = Receiver(port)
        mav = MavlinkSink(f"udpout:127.0.0.1:{port}", mav_st)
        mc = McapSink(tmp_path / f"{m}.mcap")
        f = Feeder([mc, mav], mode=m)
        assert isinstance(f.sink, {"inline": FanoutSink, "process": ProcessSink, "thread": ThreadSink}[m])
        f.open({"config": cfg.to_dict()})
        for i, (t, o) in enumerate(rows):
            mine = o.copy()
            f.chunk(t, mine)
            mine[:] = np.nan                        # the caller may reuse its arrays at once
            if i == 0:
                f.event(float(t[-1]), "controller", "after the first chunk")
        f.event(float(rows[-1][0][-1]), "divergence", "test event")
        f.close()
        assert not f.errors, f.errors
        got[m] = (mc, mav, rx.stop())
    for topic in TOPICS[1:]:
        a, b = _messages(tmp_path / "inline.mcap", topic), _messages(tmp_path / f"{mode}.mcap", topic)
        assert a and a == b, topic
    events = [m["text"] for _, _, m in open_log(tmp_path / f"{mode}.mcap").iter_json("/conex/events")]
    assert [e for e in events if e in ("after the first chunk", "test event")] == [
        "after the first chunk", "test event"], events
    n = sum(len(t) for t, _ in rows)
    assert len(_messages(tmp_path / f"{mode}.mcap", "/conex/load_state")) == n
    # the writer's counters came back to the sinks the caller holds
    (mc0, mav0, _), (mc1, mav1, n_udp) = got["inline"], got[mode]
    assert mc1.messages_written == mc0.messages_written > 3 * n
    assert mav1.stats.sent == mav0.stats.sent and mav1.stats.sent["CONEX_LOAD_STATE"] == 201   # 50 Hz, 4 s
    # and the writer's packets arrived over UDP (a burst: the socket buffer may drop some)
    assert n_udp >= min(200, sum(mav1.stats.sent.values()) // 2), n_udp


@pytest.mark.parametrize("ring_bytes", [40_000, 150_000], ids=["chunks_larger_than_the_ring", "small_ring"])
def test_the_shared_ring_wraps_waits_and_falls_back_to_the_pipe(tmp_path, chunks, ring_bytes):
    """A ring far smaller than the run: batches wrap to the next lap, the
    simulation's side waits for the writer to free room, and a chunk larger
    than the whole ring goes through the pipe; the log is the one written in
    the simulation's process."""
    cfg, rows = chunks
    for process in (False, True):
        mc = McapSink(tmp_path / f"r{int(process)}.mcap")
        sink = ProcessSink([mc], ring_bytes=ring_bytes, batch_wait_s=0.0, max_batch_rows=250) if process else None
        f = Feeder([mc])
        if sink is not None:
            f.sink = sink
        f.open({"config": cfg.to_dict()})
        for t, o in rows:
            for lo in range(0, len(t), 70):                 # uneven pieces: batches of several
                f.chunk(t[lo:lo + 70], o[lo:lo + 70])
        f.chunk(rows[-1][0] + 10.0, rows[-1][1])            # 400 rows: larger than a 40 kB ring
        f.close()
        assert not f.errors, f.errors
    for topic in TOPICS[1:4] + TOPICS[5:]:
        a, b = _messages(tmp_path / "r0.mcap", topic), _messages(tmp_path / "r1.mcap", topic)
        assert a and a == b, topic


class Receiver:
    """Counts MAVLink 2 datagrams arriving on a port, in a thread."""

    def __init__(self, port: int):
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.count = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        idle = 0
        while idle < 10 or not self._stop.is_set():
            try:
                self.count += self.sock.recv(65536)[0] == 0xFD
                idle = 0
            except socket.timeout:
                idle += 1

    def stop(self) -> int:
        self._stop.set()
        self._thread.join(10)
        self.sock.close()
        return self.count


def test_a_bad_log_path_fails_at_open_and_no_writer_starts(tmp_path):
    (tmp_path / "file").write_text("x")
    f = Feeder([McapSink(tmp_path / "file" / "run.mcap")], mode="process")
    f.open({})
    assert f.errors and "McapSink.open" in f.errors[0] and "file" in f.errors[0]
    assert f.sink._pid is None
    f.close()


PARENT = textwrap.dedent("""
    import sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from telemetry_synth import synthetic_run
    from conex_jsb.telemetry.mcap.writer import McapSink
    from conex_jsb.telemetry.worker import ProcessSink
    sink = ProcessSink([McapSink({path!r})])
    sink.open({{}})
    print("child", sink._pid, flush=True)
    rows = synthetic_run(60.0)
    names = list(rows[0])
    t0 = time.monotonic()
    for lo in range(0, len(rows), 5):                 # 5 rows = 50 ms of simulation, paced to wall time
        part = rows[lo:lo + 5]
        sink.write_columns({{k: np.array([r[k] for r in part]) for k in names}})
        print(repr(part[-1]["t_s"]), repr(time.monotonic()), flush=True)
        if part[-1]["t_s"] >= {stop_after!r}:
            break
        time.sleep(max(0.0, part[-1]["t_s"] - (time.monotonic() - t0)))
    sink.close()
    print("done", sink.errors, flush=True)
""")


def _start(tmp_path, name, stop_after=1e9):
    path = tmp_path / name
    code = PARENT.format(tests=os.path.dirname(__file__), path=str(path), stop_after=stop_after)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    first = proc.stdout.readline().split()
    assert first[0] == "child", first
    return path, proc, int(first[1])


def _read_until(proc, t_min):
    sent = []
    t_start = time.monotonic()
    while time.monotonic() - t_start < 60:
        line = proc.stdout.readline()
        if not line or line.startswith("done"):
            break
        t, at = map(float, line.split())
        sent.append((t, at))
        if t >= t_min:
            break
    return sent


def test_simulation_process_killed_the_writer_finishes_the_log(tmp_path):
    path, proc, child = _start(tmp_path, "parent_killed.mcap")
    try:
        sent = _read_until(proc, 2.0)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    assert sent and sent[-1][0] >= 2.0, "the run did not run"
    deadline = time.monotonic() + 30                 # the writer sees end-of-file and finishes
    while time.monotonic() < deadline and not load_log(path).complete:
        time.sleep(0.05)
    c = open_log(path)                               # a finished file: index, footer
    kept = [m["t_s"] for _, _, m in c.iter_json("/conex/load_state")]
    assert max(kept) >= sent[-1][0]                  # everything handed over before the kill is there
    assert kept == sorted(kept) and len(kept) == len(set(kept))


def test_writer_killed_the_run_goes_on_and_the_log_loses_at_most_the_last_second(tmp_path):
    batch_wait_s = load_settings().writer.batch_wait_s
    path, proc, child = _start(tmp_path, "writer_killed.mcap", stop_after=5.0)
    sent = _read_until(proc, 3.3)
    killed_at = time.monotonic()
    os.kill(child, signal.SIGKILL)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0                      # the simulation's process ran on to its end
    assert rest.splitlines()[-1].startswith("done") and "writer process" in rest.splitlines()[-1]
    assert float(rest.splitlines()[-2].split()[0]) >= 5.0
    c = load_log(path)
    assert not c.complete
    kept = [m["t_s"] for _, _, m in c.iter_json("/conex/load_state")]
    must_keep = [t for t, at in sent if at < killed_at - 1.0 - batch_wait_s - 0.05]
    assert kept and must_keep, "the run was too short to tell"
    assert max(kept) >= max(must_keep), (
        f"sent up to {sent[-1][0]:.2f} s; a second before the kill {max(must_keep):.2f} s; kept {max(kept):.2f} s")


@pytest.mark.parametrize("key, value, match", [
    ("mode", "fork", r"'telemetry.writer.mode' = 'fork' is not allowed; allowed: auto, thread, process, inline"),
    ("queue_chunks", 0, r"'telemetry.writer.queue_chunks' = 0 is out of range; allowed: integers in \[1, inf\)"),
    ("max_batch_rows", 0, r"'telemetry.writer.max_batch_rows' = 0 is out of range"),
    ("batch_wait_s", 1.5, r"allowed: \[0, 1\) \(below telemetry.mcap.flush_interval_s\)"),
    ("close_timeout_s", -1.0, r"'telemetry.writer.close_timeout_s' = -1.0 is out of range; allowed: \(0, inf\)"),
])
def test_writer_settings_are_checked(key, value, match):
    with pytest.raises(TelemetryConfigError, match=match):
        load_settings(overrides={"writer": {key: value}})
