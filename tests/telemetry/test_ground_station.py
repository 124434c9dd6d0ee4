"""A ground station operates the controllers of a paced run through the user's command (`conex-jsb tunnel
... --mavlink udpout:... --realtime F`): pymavlink's mavutil on real UDP on 127.0.0.1 lists the controller
parameters, is refused an out-of-range gain, engages the ACH and watches the yaw LCO die in ATTITUDE;
MAVProxy fetches the list; a flood of garbage datagrams changes nothing. The MCAP is read back with the
mcap reader."""

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from pymavlink import mavutil

from helpers import MAVPROXY, needs_mavproxy

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
NAMES = {"ACH_ENABLE", "ACH_K", "ACH_ZETA", "ACH_OMEGA", "CLC_ENABLE", "CLC_KP", "CLC_KI"}
PACE = 5.0          # x real time: 80 simulated seconds in 16 s
SIM_S = 5.0         # simulated seconds a paced run's answer to a ground station may take (next control step)


# The load whose 78 kt cycle the paper's ACH gains remove: the reference preset (on the adopted default they cut
# it by 28 % only, docs/paper-comparison.md's held-out ACH checks; here the ground station's link is under test).
LOAD = "conex-2k-reference"


def _tunnel(tmp_path, port, duration_s, pace, *extra):
    cmd = [CLI, "tunnel", "--load", LOAD, "--airspeed", "78", "--duration", str(duration_s), "--perturb", "psi_deg=8",
           "--ach", "lagged-roll", "--ach-on", "100000", "--cable-length-control", "--clc-on", "100000",
           "--out", str(tmp_path / "run.csv"), "--no-progress", *extra]
    if port is not None:
        cmd += ["--mavlink", f"udpout:127.0.0.1:{port}", "--realtime", str(pace)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class Station:
    """The ground station's side: one mavutil connection, every ATTITUDE and STATUSTEXT kept."""

    def __init__(self, port):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common", source_system=255)
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)   # a loaded test machine
        self.attitude, self.texts, self.params, self.sys_status = [], [], {}, []

    def wait(self, pred, timeout_s, what):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_type() == "BAD_DATA":
                continue
            k = m.get_type()
            if k == "ATTITUDE":
                self.attitude.append((m.time_boot_ms / 1000.0, m.yaw))
            elif k == "STATUSTEXT":
                self.texts.append((m.severity, m.text))
            elif k == "PARAM_VALUE":
                self.params[m.param_id] = (m.param_value, m.param_count, m.param_index)
            elif k == "SYS_STATUS":
                self.sys_status.append((time.monotonic(), m))
            if pred(m):
                return m
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; "
                             f"texts {self.texts[-5:]}, params {sorted(self.params)}")

    def first_after_start_up(self, kind, run, twin, timeout_s, hung_s=600):
        """The first ``kind`` message of ``run``, ``timeout_s`` counted from the end of its start-up (imports,
        numba's cached kernels, the equilibrium: 4 s on a quiet machine, 24 s at load 10), which ``twin`` (the
        same run started with it, unpaced and without telemetry) shows by finishing. A run that ends first fails;
        ``hung_s`` only keeps a hung start-up (neither run finishing) from hanging the suite."""
        t_ready, t_hung = None, time.monotonic() + hung_s
        while time.monotonic() < t_hung:
            try:
                return self.wait(lambda m: m.get_type() == kind, 0.5, kind)
            except AssertionError:
                pass
            if run.poll() is not None:
                raise AssertionError(f"the run ended (exit {run.returncode}) without {kind}: {run.stderr.read()}")
            if t_ready is None and twin.poll() is not None:
                t_ready = time.monotonic()
            if t_ready is not None and time.monotonic() - t_ready > timeout_s:
                raise AssertionError(f"no {kind} {timeout_s} s after the unpaced twin run had finished")
        raise AssertionError(f"neither the run nor its unpaced twin finished its start-up in {hung_s} s")

    def wait_sim(self, pred, sim_s, run, what, hung_s=600):
        """Wait for ``pred`` while the simulation advances at most ``sim_s`` seconds past the last ATTITUDE seen
        now (its time_boot_ms): a loaded machine stretches the wall time a set takes, not the simulated time (a
        set acts at the next control step). Fails when the run ends first; ``hung_s`` only keeps a stalled run
        from hanging the suite."""
        t_limit, end = self.t_sim() + sim_s, time.monotonic() + hung_s
        while time.monotonic() < end:
            try:
                m = self.wait(lambda m: pred(m) or self.t_sim() > t_limit, 0.5, what)
            except AssertionError:
                if run.poll() is not None:
                    raise AssertionError(f"the run ended (exit {run.returncode}) without {what}; "
                                         f"texts {self.texts[-5:]}, params {sorted(self.params)}") from None
                continue
            if pred(m):
                return m
            raise AssertionError(f"{what} not seen within {sim_s} s of simulated time (ATTITUDE at {self.t_sim():.2f} s, "
                                 f"limit {t_limit:.2f} s); texts {self.texts[-5:]}, params {sorted(self.params)}")
        raise AssertionError(f"{what} not seen and the run still going after {hung_s} s")

    def attitude_hz(self, window_s):
        """ATTITUDE messages per second of wall time over the next ``window_s``."""
        n0, t0 = len(self.attitude), time.monotonic()
        self.wait(lambda m: time.monotonic() > t0 + window_s, window_s + 5, f"{window_s} s of the stream")
        return (len(self.attitude) - n0) / (time.monotonic() - t0)

    def t_sim(self):
        return self.attitude[-1][0] if self.attitude else -1.0

    def yaw_amplitude_deg(self, t0, t1):
        y = np.array([yaw for t, yaw in self.attitude if t0 <= t < t1])
        assert len(y) > 20, (t0, t1, len(y))
        return math.degrees(0.5 * np.ptp(y))

    def set(self, name, value):
        self.conn.mav.param_set_send(1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)


def test_ground_station_lists_refuses_and_engages_the_ach(tmp_path, udp_port):
    st = Station(udp_port)
    log = tmp_path / "run.mcap"
    proc = _tunnel(tmp_path, udp_port, 80, PACE, "--mcap", str(log))
    try:
        st.wait(lambda m: m.get_type() == "HEARTBEAT", 30, "HEARTBEAT")
        st.wait(lambda m: m.get_type() == "ATTITUDE", 10, "ATTITUDE")     # the simulation steps
        st.conn.mav.param_request_list_send(1, 1)
        st.wait(lambda m: len(st.params) and len(st.params) == next(iter(st.params.values()))[1], 10,
                "every PARAM_VALUE")
        assert NAMES <= set(st.params), sorted(st.params)
        assert st.params["ACH_ENABLE"][0] == 0.0 and st.params["CLC_ENABLE"][0] == 0.0
        assert sorted(i for _, _, i in st.params.values()) == list(range(len(st.params)))
        k_old = st.params["ACH_K"][0]
        assert abs(k_old) > 0
        st.conn.mav.param_request_read_send(1, 1, b"ACH_ZETA", -1)
        st.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "ACH_ZETA", 5, "ACH_ZETA")

        # out of range: refused, named with its range, the old value echoed
        st.params.pop("ACH_K")
        st.set("ACH_K", 1e5)
        st.wait(lambda m: m.get_type() == "STATUSTEXT" and m.text.startswith("ACH_K="), 5, "the refusal")
        sev, text = st.texts[-1]
        assert text == "ACH_K=100000 refused; allowed [-10000, 10000]", text
        assert sev == mavutil.mavlink.MAV_SEVERITY_WARNING
        st.wait(lambda m: "ACH_K" in st.params, 5, "ACH_K echo")       # (it may come before the text)
        assert st.params["ACH_K"][0] == pytest.approx(k_old, rel=1e-6)

        # let the LCO show (from the 8 deg start it has settled by about 10 s), then engage the ACH
        st.wait(lambda m: st.t_sim() >= 18.0, 30, "18 s of simulated time")
        before = st.yaw_amplitude_deg(8.0, 18.0)
        st.params.pop("ACH_ENABLE")
        st.set("ACH_ENABLE", 1)
        st.wait(lambda m: "ACH_ENABLE" in st.params, 5, "ACH_ENABLE echo")
        t_on = st.t_sim()
        assert st.params["ACH_ENABLE"][0] == 1.0
        st.wait(lambda m: any(t == "ACH_ENABLE = 1 (was 0)" for _, t in st.texts), 5, "the set's STATUSTEXT")
        st.wait(lambda m: st.t_sim() >= t_on + 60.0, 60, "60 s after engaging")
        after = st.yaw_amplitude_deg(t_on + 50.0, t_on + 60.0)
        a1, a2 = st.yaw_amplitude_deg(8.0, 13.0), st.yaw_amplitude_deg(13.0, 18.0)
        assert before > 2.0 and abs(a2 / a1 - 1) < 0.1, (a1, a2)       # a settled LCO, not the start's transient
        assert after <= 0.2 * before, f"yaw LCO {before:.2f} deg before, {after:.2f} deg 50-60 s after ACH_ENABLE"
        # SYS_STATUS at 1 Hz of wall time
        ts = [t for t, _ in st.sys_status]
        assert len(ts) >= 10 and 0.8 < np.median(np.diff(ts)) < 1.2, np.diff(ts)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
        st.conn.close()
    with log.open("rb") as fh:
        events = [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages(topics=["/conex/events"])]
    params = [e["text"] for e in events if e["kind"] == "param"]
    assert params == ["ACH_K=100000 refused; allowed [-10000, 10000]", "ACH_ENABLE = 1 (was 0)"], events


@needs_mavproxy
def test_mavproxy_fetches_the_parameter_list(tmp_path, udp_port):
    """MAVProxy (non-interactive, ``param fetch``) receives every controller parameter and saves them."""
    sim = _tunnel(tmp_path, udp_port, 40, 2.0)
    mpx = subprocess.Popen([MAVPROXY, f"--master=udpin:127.0.0.1:{udp_port}", "--non-interactive",
                            f"--state-basedir={tmp_path}", "--default-modules=param", "--cmd=param fetch"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    parm = tmp_path / "mav.parm"
    try:
        end = time.monotonic() + 45
        saved = {}
        while time.monotonic() < end and mpx.poll() is None:
            if parm.exists():
                saved = dict(line.split() for line in parm.read_text().splitlines() if line.strip())
                if NAMES <= set(saved):
                    break
            time.sleep(0.2)
    finally:
        for p in (mpx, sim):
            if p.poll() is None:
                p.terminate()
        out = mpx.communicate(timeout=10)[0]
        sim.communicate(timeout=10)
    assert NAMES <= set(saved), f"MAVProxy saved {saved}; its output:\n{out}"
    assert "Received 12 parameters" in out, out
    assert float(saved["ACH_ENABLE"]) == 0.0 and float(saved["ACH_K"]) == pytest.approx(23.3, rel=1e-6)


def test_a_flood_of_garbage_changes_nothing(tmp_path, udp_port):
    """20,000 random datagrams (a third starting like a MAVLink 2 frame) at the simulation's MAVLink port while a paced run flies: the recorded run is
    the one without telemetry to the last digit, ATTITUDE keeps coming, SYS_STATUS counts the garbage."""
    (tmp_path / "ref").mkdir()
    ref = _tunnel(tmp_path / "ref", None, 40, None, "--ach-on", "3")
    st = Station(udp_port)
    # 40 s at 4x real time: 10 s of wall clock, room for 1 s of the stream, the flood (1-2 s), a SYS_STATUS and 2 s
    # more on a busy machine
    proc = _tunnel(tmp_path, udp_port, 40, 4.0, "--ach-on", "3")
    rng = np.random.default_rng(1)          # the garbage made while the run starts up, not while it flies
    junk = [rng.integers(0, 256, int(rng.integers(1, 280)), dtype=np.uint8).tobytes() for _ in range(20000)]
    junk[::3] = [b"\xfd" + j for j in junk[::3]]           # looks like the start of a MAVLink 2 frame
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        st.first_after_start_up("ATTITUDE", proc, ref, 30)
        sim_addr = next(iter(st.conn.clients))
        before_hz = st.attitude_hz(1.0)     # the stream on this machine now (a loaded one paces fewer slots)
        for j in junk:
            flood.sendto(j, sim_addr)
        st.wait(lambda m: m.get_type() == "SYS_STATUS" and m.errors_comm > 0, 10, "SYS_STATUS counting the garbage")
        after_hz = st.attitude_hz(2.0)
        assert after_hz >= 0.7 * before_hz, f"ATTITUDE at {after_hz:.1f} Hz after the flood, {before_hz:.1f} Hz before"
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    finally:
        flood.close()
        if proc.poll() is None:
            proc.kill()
        st.conn.close()
    ref.communicate(timeout=60)
    assert ref.returncode == 0
    assert (tmp_path / "run.csv").read_bytes() == (tmp_path / "ref" / "run.csv").read_bytes()


def test_a_paced_host_flight_answers_the_parameter_protocol(tmp_path, udp_port):
    """``conex-jsb fly --realtime ... --mavlink``: the JSBSim flight lists its controller parameters, refuses an
    out-of-range gain, and engages the ACH from the ground station at its next control step (the flight's
    recorded forward-hook command leaves 0 when the set arrives; the MCAP logs both events)."""
    st = Station(udp_port)
    log, out = tmp_path / "fly.mcap", tmp_path / "fly.csv"
    proc = subprocess.Popen([CLI, "fly", "--airspeed", "60", "--duration", "60", "--ach", "lagged-roll",
                             "--ach-on", "100000", "--out", str(out), "--mcap", str(log),
                             "--mavlink", f"udpout:127.0.0.1:{udp_port}", "--realtime", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        st.wait(lambda m: m.get_type() == "ATTITUDE", 90, "ATTITUDE")         # trimmed and flying
        st.conn.mav.param_request_list_send(1, 1)
        # the answers within SIM_S of simulated time (2.5 s of wall at 2x; 0.02-0.13 s measured)
        st.wait_sim(lambda m: len(st.params) and len(st.params) == next(iter(st.params.values()))[1], SIM_S, proc,
                    "every PARAM_VALUE")
        assert {"ACH_ENABLE", "ACH_K", "ACH_ZETA", "ACH_OMEGA"} <= set(st.params), sorted(st.params)
        assert st.params["ACH_ENABLE"][0] == 0.0
        st.set("ACH_K", -1e6)
        st.wait_sim(lambda m: any(t.startswith("ACH_K=-1e+06 refused") for _, t in st.texts), SIM_S, proc,
                    "the refusal")
        st.params.pop("ACH_ENABLE")
        st.set("ACH_ENABLE", 1)
        st.wait_sim(lambda m: "ACH_ENABLE" in st.params, SIM_S, proc, "ACH_ENABLE echo")
        t_set = st.t_sim()
        assert st.params["ACH_ENABLE"][0] == 1.0
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
        st.conn.close()
    from conex_jsb.runfile import read_run
    run = read_run(out)
    t, y_cmd = run.t_s, run.channels["y_cmd"]                      # the ACH's forward-hook command
    t_on = t[np.argmax(y_cmd != 0.0)]
    assert not np.any(y_cmd[t < t_set - 1.0]) and np.all(y_cmd[t > t_set + 1.0] != 0.0), (t_on, t_set)
    with log.open("rb") as fh:
        events = [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages(topics=["/conex/events"])]
    params = [e["text"] for e in events if e["kind"] == "param"]
    assert params == ["ACH_K=-1e+06 refused; allowed [-10000, 10000]", "ACH_ENABLE = 1 (was 0)"], events
