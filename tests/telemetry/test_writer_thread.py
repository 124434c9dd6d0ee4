"""The writer thread (feed.py), the one writer mode: a failing sink dropped without ending the run, a killed
writer thread reported while the run goes on, crash safety under SIGKILL (at most the last second lost), a
bad log path failing at open, the writer settings checked."""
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
from conex_jsb.telemetry.feed import Feeder, WriterThread
from conex_jsb.telemetry.mcap.reader import load_log, open_log
from conex_jsb.telemetry import settings as telemetry_settings
from conex_jsb.telemetry.mcap import writer as mcap_writer
from conex_jsb.telemetry.mcap.writer import Geometry, McapSink
from conex_jsb.telemetry.settings import TelemetryConfigError, load_settings
from conex_jsb.units import kt_to_fps


@pytest.fixture(scope="module")
def chunks():
    """A real tunnel run's chunks, as the simulation hands them to on_rows."""
    cfg = load_config("conex-2k")
    out = []
    simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0), None, 0.0, 4.0), 4.0,
                    on_rows=lambda t, o, extra=None: out.append((t.copy(), o.copy())))
    return cfg, out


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
    f = Feeder([Broken(), mc])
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
    f = Feeder([McapSink({path!r})])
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


def _kill_thread(thread) -> None:
    """End a running thread from outside (an asynchronous exception, raised in it at its next bytecode)."""
    import ctypes

    n = ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread.ident), ctypes.py_object(SystemExit))
    assert n == 1


def test_writer_killed_the_run_goes_on_reports_it_and_keeps_the_log(tmp_path):
    """The writer thread is killed during a real tunnel run: the simulation runs to its end, the end reports
    the writer's death, and the log (finished when the outputs close) holds what was written before."""
    cfg = load_config("conex-2k")
    path = tmp_path / "writer_killed.mcap"
    args = argparse.Namespace(mavlink=None, mcap=str(path), realtime=None, mavlink_signing_key=None)
    handed = []
    with telemetry_session(args, cfg, {"config": cfg.to_dict()}) as f:
        def on_rows(t, o, extra=None):
            if len(handed) == 2:                       # two chunks handed over and written
                deadline = time.monotonic() + 30
                while f.sink._queue.qsize() and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(0.05)
                _kill_thread(f.sink._thread)          # raised when the thread wakes for this chunk
            handed.append(float(t[-1]))
            f.chunk(t, o, extra)
        r = simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(78.0), None, 0.0, 30.0), 30.0, on_rows=on_rows)
        errors = f.errors
    assert r.t_s[-1] == pytest.approx(30.0)           # the simulation ran on to its end
    assert any("writer thread: SystemExit" in e for e in errors), errors
    assert any("ended early; later output was dropped" in e for e in errors), errors
    kept = [m["t_s"] for _, _, m in open_log(path).iter_json("/conex/load_state")]
    assert handed[1] <= max(kept) <= handed[2] and len(kept) == len(set(kept))


def test_a_bad_log_path_fails_at_open_and_no_writer_starts(tmp_path):
    (tmp_path / "file").write_text("x")
    f = Feeder([McapSink(tmp_path / "file" / "run.mcap")])
    f.open({})
    assert f.errors and "McapSink.open" in f.errors[0] and "file" in f.errors[0]
    f.close()


@pytest.mark.parametrize("key, value, match", [
    ("queue_chunks", 0, r"'telemetry.writer.queue_chunks' = 0 is out of range; allowed: integers in \[1, inf\)"),
    ("close_timeout_s", -1.0, r"'telemetry.writer.close_timeout_s' = -1.0 is out of range; allowed: \(0, inf\)"),
    ("mode", "process", "telemetry.writer.mode"),
])
def test_writer_settings_are_checked(key, value, match):
    with pytest.raises(TelemetryConfigError, match=match):
        load_settings(overrides={"writer": {key: value}})


def test_without_settings_the_writer_and_the_sink_take_the_presets(monkeypatch, tmp_path):
    """No settings given: the writer thread's queue and close wait and the MCAP sink's slack threshold and
    rates are the presets' (changed here), not numbers of their own."""
    real = telemetry_settings.preset_section

    def changed(dotted):
        tree = real(dotted)
        tree["writer"].update(queue_chunks=7, close_timeout_s=12.5)
        tree["mavlink"]["slack_threshold_lb"] = 3.25
        tree["mcap"]["scene_rate_hz"] = 2.0
        return tree

    monkeypatch.setattr(telemetry_settings, "preset_section", changed)
    for w in (WriterThread([]), Feeder([]).sink):
        assert (w._queue.maxsize, w.close_timeout_s) == (7, 12.5)
    sink = McapSink(tmp_path / "x.mcap")
    assert (sink._detector.slack_threshold_lb, sink.settings.scene_rate_hz) == (3.25, 2.0)


def test_the_scene_geometry_a_run_does_not_give_is_the_default_load_presets(monkeypatch):
    monkeypatch.setattr(mcap_writer, "DEFAULT_LOAD", "conex-4k")
    mcap_writer._preset_geometry.cache_clear()
    try:
        cfg = load_config("conex-4k")
        g = Geometry({"box": {"height_ft": 7.0}})
        assert g.weight_lb == cfg.value("load.weight_lb") == 4400.0
        assert g.size_ft == (cfg.value("box.length_ft"), cfg.value("box.width_ft"), 7.0)
        assert g.hook_sep_ft == pytest.approx(cfg.value("rig.hook_separation_in") / 12.0)
        assert g.lift_points_ft == [tuple(p) for p in cfg.value("box.lift_points_ft")]
    finally:
        mcap_writer._preset_geometry.cache_clear()
