"""The yaw-rate damper in a real paced run (`conex-jsb tunnel --yaw-damper --mavlink ... --mcap ...`): a
pymavlink receiver on 127.0.0.1 reads its parameters among the ground station's, sets its gain, and sees its
command and on flag in CONEX_CONTROLLERS; the MCAP read back carries them and the switch and the set as events;
the CSV's command follows the gain set. Nothing of it is wired by hand outside its module and preset section."""
import subprocess
import time

import pytest
from pymavlink import mavutil

from conex_jsb.config import load_config
from conex_jsb.control import yaw_damper
from conex_jsb.telemetry.mcap.reader import load_log

from test_cli_tunnel_telemetry import CLI
from test_mavlink_stream import conex_receiver
from test_real_run_telemetry import read_csv
from telemetry_synth import free_udp_port

ON_S, NEW_GAIN = 2.0, 1.0


@pytest.fixture(scope="module")
def damped_run(tmp_path_factory):
    """30 s at 78 kt from a 5 deg yaw, the damper on at 2 s, at 5x real time; its gain set to NEW_GAIN once
    the parameter list has come and 8 s have been simulated."""
    tmp, port = tmp_path_factory.mktemp("yrd"), free_udp_port()
    conn = conex_receiver(port)
    proc = subprocess.Popen([CLI, "tunnel", "--airspeed", "78", "--duration", "30", "--perturb", "psi_deg=5",
                             "--yaw-damper", "--yrd-on", str(ON_S), "--out", str(tmp / "run.csv"),
                             "--mcap", str(tmp / "run.mcap"), "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--realtime", "5", "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    msgs, params, asked, sent, t_sim = [], {}, False, False, 0.0
    end = time.monotonic() + 300
    try:
        while time.monotonic() < end:
            m = conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                if proc.poll() is not None:
                    break
                continue
            if m.get_type() == "BAD_DATA":
                continue
            msgs.append(m)
            kind = m.get_type()
            t_sim = m.time_boot_ms / 1000.0 if hasattr(m, "time_boot_ms") else t_sim
            if kind == "HEARTBEAT" and not asked:
                conn.mav.param_request_list_send(1, 1)
                asked = True
            elif kind == "PARAM_VALUE":
                params[m.param_id] = m.param_value
            if not sent and "YRD_GAIN" in params and t_sim > 8.0:
                conn.mav.param_set_send(1, 1, b"YRD_GAIN", NEW_GAIN, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                sent = True
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        conn.close()
    assert proc.returncode == 0, err
    assert sent, f"the parameter list never came: {sorted(params)}"
    return tmp, read_csv(tmp / "run.csv"), msgs, params


def test_its_parameters_are_listed_and_its_gain_set(damped_run):
    tmp, run, msgs, params = damped_run
    assert {"YRD_ENABLE", "YRD_GAIN", "YRD_TRAVEL", "YRD_RATE"} <= set(params), sorted(params)
    events = [(m["t_s"], m["text"]) for _, _, m in load_log(tmp / "run.mcap").iter_json("/conex/events")
              if m["kind"] in ("param", "controller")]
    gain = yaw_damper.settings(load_config("conex-2k"))
    set_text = f"YRD_GAIN = {NEW_GAIN:g} (was {gain.gain_ft_per_radps:g})"
    assert [e[1] for e in events] == ["yaw-rate damper on", set_text], events
    assert events[0][0] == ON_S
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert "controller: yaw-rate damper on" in texts and set_text in texts, texts
    # the CSV's command: -K r before the set, -NEW_GAIN r from the step after it (no limit reached)
    t_set = events[1][0]
    for t, y, r in zip(run["t_s"], run[yaw_damper.COMMAND], run["yrd_input_radps"]):
        if ON_S + 1.0 < t < t_set:
            assert y == pytest.approx(-gain.gain_ft_per_radps * r, rel=1e-9, abs=1e-12)
        elif t > t_set + 0.05:
            assert y == pytest.approx(-NEW_GAIN * r, rel=1e-9, abs=1e-12)


def test_conex_controllers_and_the_mcap_carry_its_command(damped_run):
    tmp, run, msgs, _ = damped_run
    ctl = [m for m in msgs if m.get_type() == "CONEX_CONTROLLERS"]
    t_ms = [round(t * 1000) for t in run["t_s"]]
    on = [m for m in ctl if m.time_boot_ms / 1000 > ON_S + 0.1]
    assert on, f"no CONEX_CONTROLLERS after the damper came on ({len(ctl)} in all)"
    for m in on:
        i = t_ms.index(m.time_boot_ms)
        assert m.yrd_y_cmd_ft == pytest.approx(run[yaw_damper.COMMAND][i], rel=1e-6, abs=1e-7)   # float32
        assert m.yrd_on == 1 and m.ach_on == 0 and m.clc_on == 0
    assert any(abs(m.yrd_y_cmd_ft) > 1e-3 for m in on)
    logged = [m for _, _, m in load_log(tmp / "run.mcap").iter_json("/conex/controllers")]
    assert [m[yaw_damper.COMMAND] for m in logged] == pytest.approx(run[yaw_damper.COMMAND], rel=1e-9, abs=1e-12)
    assert [m[yaw_damper.ON] for m in logged] == [float(t >= ON_S) for t in run["t_s"]]


def test_log_export_returns_its_columns(damped_run):
    tmp, run, _, _ = damped_run
    out = tmp / "exported.csv"
    res = subprocess.run([CLI, "log", "export", str(tmp / "run.mcap"), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    exported = read_csv(out)
    for col in (yaw_damper.COMMAND, "yrd_input_radps"):
        assert exported[col] == pytest.approx(run[col], rel=1e-9, abs=1e-12), col
    assert yaw_damper.ON not in exported
