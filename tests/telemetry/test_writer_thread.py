"""The writer thread (threaded.py), the default beside an open-loop tunnel run: a failing sink dropped without
ending the run, crash safety under SIGKILL (at most the last second lost), and the session's choice of writer.
Its log and MAVLink against writing inline: test_writer_process.py (both writers)."""
import argparse
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.telemetry.cli import telemetry_session
from conex_jsb.telemetry.feed import Feeder
from conex_jsb.telemetry.mcap.reader import load_log, open_log
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.sink import FanoutSink
from conex_jsb.telemetry.threaded import ThreadSink
from conex_jsb.telemetry.worker import ProcessSink
from conex_jsb.units import kt_to_fps

from test_writer_process import chunks  # noqa: F401 (a fixture)


class Broken:
    """A sink that fails on its third chunk."""

    def __init__(self):
        self.n = 0

    def open(self, meta):
        pass

    def write_columns(self, columns):
        self.n += 1
        if self.n == 3:
            raise RuntimeError("disk full")

    def event(self, *a):
        pass

    def close(self):
        pass


def test_a_failing_sink_is_dropped_and_reported_the_others_go_on(tmp_path, chunks):
    cfg, rows = chunks
    mc = McapSink(tmp_path / "ok.mcap")
    f = Feeder([Broken(), mc], mode="thread")
    f.open({"config": cfg.to_dict()})
    for t, o in rows:
        for lo in range(0, len(t), 100):            # 1 s pieces: the broken sink fails on the third
            f.chunk(t[lo:lo + 100], o[lo:lo + 100])
    f.close()
    assert f.errors == ["Broken.write_columns: disk full"], f.errors
    kept = [m["t_s"] for _, _, m in open_log(tmp_path / "ok.mcap").iter_json("/conex/load_state")]
    assert len(kept) == sum(len(t) for t, _ in rows)


CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from conex_jsb.config import load_config
    from conex_jsb.sim.inputs import AirspeedSchedule
    from conex_jsb.sim.run import simulate_tunnel
    from conex_jsb.telemetry.feed import Feeder
    from conex_jsb.telemetry.mcap.writer import McapSink
    from conex_jsb.units import kt_to_fps
    cfg = load_config("conex-2k")
    rows = []
    simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0), None, 0.0, 60.0), 60.0,
                    on_rows=lambda t, o, extra=None: rows.append((t.copy(), o.copy())))
    f = Feeder([McapSink({path!r})], mode="thread")
    f.open({{"config": cfg.to_dict()}})
    t0 = time.monotonic()
    for t, o in rows:
        for lo in range(0, len(t), 5):                 # 5 rows = 50 ms of simulation, paced to wall time
            f.chunk(t[lo:lo + 5], o[lo:lo + 5])
            print(repr(float(t[min(lo + 4, len(t) - 1)])), repr(time.monotonic()), flush=True)
            time.sleep(max(0.0, t[min(lo + 4, len(t) - 1)] - (time.monotonic() - t0)))
""")


def test_sigkill_mid_run_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", CHILD.format(path=str(path))], stdout=subprocess.PIPE, text=True)
    sent = []
    try:
        t_start = time.monotonic()
        while time.monotonic() - t_start < 90:
            line = proc.stdout.readline()
            if not line:
                break
            t, at = map(float, line.split())
            sent.append((t, at))
            if t >= 3.3:
                break
    finally:
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert sent and sent[-1][0] >= 3.3, "the child did not run"
    c = load_log(path)
    assert not c.complete
    kept = [m["t_s"] for _, _, m in c.iter_json("/conex/load_state")]
    must_keep = [t for t, at in sent if at < killed_at - 1.0 - 0.05]
    assert kept and must_keep, "the run was too short to tell"
    assert max(kept) >= max(must_keep), (
        f"sent up to {sent[-1][0]:.2f} s; a second before the kill {max(must_keep):.2f} s; kept {max(kept):.2f} s")


@pytest.mark.parametrize("mode, releases_gil, kind", [
    ("auto", True, ThreadSink), ("auto", False, ProcessSink), ("thread", False, ThreadSink),
    ("process", True, ProcessSink), ("inline", True, FanoutSink),
])
def test_the_session_picks_the_writer(tmp_path, mode, releases_gil, kind):
    cfg = load_config("conex-2k", overrides={"telemetry.writer.mode": mode})
    args = argparse.Namespace(mavlink=None, mcap=str(tmp_path / "s.mcap"), realtime=None, mavlink_signing_key=None)
    with telemetry_session(args, cfg, {"config": cfg.to_dict()}, releases_gil=releases_gil) as f:
        assert type(f.sink) is kind
        simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0), None, 0.0, 1.0), 1.0, on_rows=f.chunk)
    assert len(list(open_log(tmp_path / "s.mcap").iter_json("/conex/load_state"))) == 101
