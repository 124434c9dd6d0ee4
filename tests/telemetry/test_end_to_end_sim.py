"""End to end against a running simulation: the real tunnel model streams
MAVLink (and logs MCAP) while it runs; the monitor receives over UDP on
127.0.0.1 and is stopped mid-run; the simulation does not notice."""
import re
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest

from conex_jsb.telemetry.mcap.export import export
from conex_jsb.telemetry.mcap.reader import open_log
from conex_jsb.telemetry.monitor import GroundMonitor
from conex_jsb.telemetry.settings import load_settings

from telemetry_synth import free_udp_port

ROOT = Path(__file__).resolve().parents[2]


def run_sim(port, mcap, duration_s=12.0, realtime=6.0):
    """``conex-jsb tunnel`` streaming MAVLink and logging MCAP while it runs, paced to ``realtime``."""
    return subprocess.Popen(
        [sys.executable, "-m", "conex_jsb.cli", "tunnel", "--airspeed", "60", "--input", "doublet",
         "--duration", str(duration_s), "--realtime", str(realtime), "--mavlink", f"udpout:127.0.0.1:{port}",
         "--mcap", str(mcap), "--out", str(Path(mcap).with_name("sim.csv")), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)


def test_running_simulation_to_monitor_and_receiver_stopped_mid_run(tmp_path):
    port = free_udp_port()
    mon = GroundMonitor(load_settings().monitor, mcap_path=tmp_path / "received.mcap")
    stop = threading.Event()
    th = threading.Thread(target=mon.run, kwargs=dict(listen=f"udpin:127.0.0.1:{port}", show=False,
                                                      stop=stop.is_set), daemon=True)
    th.start()
    sim = run_sim(port, tmp_path / "run.mcap")
    # let it stream a while (50 Hz of wall clock: the default throttle), then the ground station goes away
    deadline = time.monotonic() + 180                      # a cold numba cache compiles first
    t_first = None                                         # wall clock of the first load state received
    while (mon.receiver.stats.per_message["CONEX_LOAD_STATE"] < 50 and time.monotonic() < deadline
           and sim.poll() is None):
        if t_first is None and mon.receiver.stats.per_message["CONEX_LOAD_STATE"] > 0:
            t_first = time.monotonic()
        time.sleep(0.02)
    stop.set()
    th.join(5)
    received_at_stop = mon.receiver.stats.per_message["CONEX_LOAD_STATE"]
    while sim.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    t_end = time.monotonic()
    out, err = sim.communicate(timeout=180)
    assert sim.returncode == 0, err
    assert re.search(r"wrote \S+sim.csv \(1201 samples\)", out), out
    assert t_first is not None and received_at_stop >= 25
    # Unthrottled, 12 s of 100 Hz samples in 2 s of wall clock would be ~600 Hz on the wire. Throttled, the
    # sender sends a message once per slot of a 20 ms wall-clock grid (a late send may catch up by less than
    # a slot), so n >= 50 arrivals span at least (n - 2) slots: at most 50 * 49 / 48 = 51 Hz; the monitor (a
    # thread of this busy process) may read the first arrivals up to 0.1 s late, which shortens the span it
    # measures: 49 / 0.86 s = 57 Hz. Hence 60.
    rate = mon.receiver.rates_hz()["CONEX_LOAD_STATE"]
    assert 20 < rate < 60, f"{rate:.1f} Hz on the wire; 50 Hz configured"
    assert mon.receiver.stats.bad == 0 and mon.receiver.stats.lost == 0
    # 12 s at 6x real time is 2 s of streaming (first message to the end of the process): the vanished
    # receiver did not slow it
    assert t_end - t_first < 2.0 + 3.0, f"{t_end - t_first:.2f} s from the first message to the end"
    # the load values on the wire are the simulation's
    v = mon.values
    assert 0.2 < v["tau_fwd_g"] < 2.0 and v["T3_lb"] > 0 and abs(v["phi_deg"]) < 30
    # the simulation's MCAP log is whole, and exports to a measured run
    log = open_log(tmp_path / "run.mcap")
    assert log.count("/conex/load_state") == 1201
    info = export(tmp_path / "run.mcap", tmp_path / "run.csv")
    assert info["rows"] == 1201 and "tau_fwd_g" in info["columns"]
    side = tomllib.loads((tmp_path / "run.toml").read_text())
    assert side["run"]["load"] == "conex-2k" and side["rig"]["hook_separation_in"] == 160.0
    # and reads back with the project's measured-run reader
    from conex_jsb.runfile import read_run

    run = read_run(tmp_path / "run.csv")
    assert run.has("tau_fwd") and run.has("phi") and len(run.t_s) == 1201
    # what the monitor recorded before it stopped is whole too
    rec = open_log(tmp_path / "received.mcap")
    assert rec.count("/mavlink/CONEX_LOAD_STATE") == received_at_stop
