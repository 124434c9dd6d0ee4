"""What a ground station and Foxglove see of a real closed-loop tunnel run: `conex-jsb tunnel` with both
controllers switching on, streamed to a pymavlink receiver over UDP on 127.0.0.1 and logged to MCAP, checked
against the run's own CSV (the controller signals under one set of names, control/signals.py)."""
import csv
import math
import subprocess

import pytest

from conex_jsb.control.ach import COMMAND as ACH_COMMAND
from conex_jsb.control.cable_length import COMMAND as CLC_LENGTH
from conex_jsb.control.signals import TELEMETRY_SIGNALS
from conex_jsb.telemetry.mavlink import conex_dialect
from conex_jsb.telemetry.mcap.reader import load_log

from test_cli_tunnel_telemetry import CLI
from test_mavlink_stream import Collector, conex_receiver
from telemetry_synth import free_udp_port

ACH_ON_S, CLC_ON_S = 5.0, 6.0
ORIGIN = (47.4647, 8.5492, 1416.0)          # --origin: where the tunnel's E sits


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) for r in rows] for k in rows[0]}


@pytest.fixture(scope="module")
def tunnel_run(tmp_path_factory):
    """An 8 s closed-loop run at 4x real time (paced: the throttled stream sends each message at its rate)."""
    tmp, port = tmp_path_factory.mktemp("ctl"), free_udp_port()
    rx = Collector(conex_receiver(port))
    rx.start()
    res = subprocess.run([CLI, "tunnel", "--duration", "8", "--perturb", "phi_deg=3", "--ach", "lagged-roll",
                          "--ach-on", str(ACH_ON_S), "--cable-length-control", "--clc-on", str(CLC_ON_S),
                          "--out", str(tmp / "run.csv"), "--mavlink", f"udpout:127.0.0.1:{port}",
                          "--mcap", str(tmp / "run.mcap"), "--realtime", "4",
                          "--origin", ",".join(map(str, ORIGIN))],
                         capture_output=True, text=True, timeout=300)
    msgs = rx.finish()
    assert res.returncode == 0, res.stderr
    return tmp, read_csv(tmp / "run.csv"), msgs


def test_the_dialect_carries_the_one_list_of_controller_signals():
    assert tuple(conex_dialect.MAVLink_conex_controllers_message.fieldnames[1:]) == TELEMETRY_SIGNALS


def test_conex_controllers_carries_the_csv_command(tunnel_run):
    _, run, msgs = tunnel_run
    ctl = [m for m in msgs if m.get_type() == "CONEX_CONTROLLERS"]
    on = [m for m in ctl if m.time_boot_ms / 1000 > ACH_ON_S + 0.1]
    assert on, f"no CONEX_CONTROLLERS after the ACH came on ({len(ctl)} in all)"
    t_ms = [round(t * 1000) for t in run["t_s"]]
    for m in on:
        i = t_ms.index(m.time_boot_ms)
        assert m.ach_y_cmd_ft == pytest.approx(run[ACH_COMMAND][i], rel=1e-6, abs=1e-7)   # float32 on the wire
        assert m.clc_length_rear_ft == pytest.approx(run[CLC_LENGTH][i], rel=1e-6)
        assert m.ach_on == 1 and m.clc_on == (m.time_boot_ms / 1000 >= CLC_ON_S)
    assert any(abs(m.ach_y_cmd_ft) > 1e-3 for m in on)          # the ACH acts on the perturbed load
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert "controller: ACH on" in texts and "controller: cable-length controller on" in texts, texts


def test_mcap_has_the_controllers_channel_and_the_switch_events(tunnel_run):
    tmp, run, _ = tunnel_run
    c = load_log(tmp / "run.mcap")
    ctl = [m for _, _, m in c.iter_json("/conex/controllers")]
    assert len(ctl) == len(run["t_s"])
    assert [m[ACH_COMMAND] for m in ctl] == pytest.approx(run[ACH_COMMAND], rel=1e-9, abs=1e-12)
    events = [(m["t_s"], m["text"]) for _, _, m in c.iter_json("/conex/events") if m["kind"] == "controller"]
    assert events == [(ACH_ON_S, "ACH on"), (CLC_ON_S, "cable-length controller on")]
    logs = [(m["timestamp"]["sec"], m["message"]) for _, _, m in c.iter_json("/log")]
    assert (5, "ACH on") in logs and (6, "cable-length controller on") in logs


def test_log_export_returns_the_controller_columns_of_the_csv(tunnel_run):
    tmp, run, _ = tunnel_run
    out = tmp / "exported.csv"
    res = subprocess.run([CLI, "log", "export", str(tmp / "run.mcap"), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    exported = read_csv(out)
    for col in (ACH_COMMAND, CLC_LENGTH, "ach_input_rad", "clc_integral_ft"):
        assert exported[col] == pytest.approx(run[col], rel=1e-9, abs=1e-12), col
    assert "ach_on" not in exported           # a flag has no unit: not a column of a measured run
    assert all(math.isfinite(v) for v in exported["t_s"])


def test_ground_stations_draw_the_tunnel_at_the_origin_given(tunnel_run):
    _, run, msgs = tunnel_run
    gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    assert gpi
    for m in gpi:            # the load hangs within a few ft of E's origin: 1e-4 deg is ~10 m
        assert (m.lat / 1e7, m.lon / 1e7) == pytest.approx(ORIGIN[:2], abs=1e-4)
        assert m.relative_alt / 1000 == pytest.approx(-run["z_ft"][0] * 0.3048, abs=2.0)


def test_the_map_panel_shows_the_tunnel_at_the_origin_given(tunnel_run):
    tmp, run, _ = tunnel_run
    fixes = [m for _, _, m in load_log(tmp / "run.mcap").iter_json("/location")]
    assert len(fixes) >= 8                                          # once a second over 8 s
    for f in fixes:
        assert (f["latitude"], f["longitude"]) == pytest.approx(ORIGIN[:2], abs=1e-4)
    north_m = run["x_ft"][0] * 0.3048                               # the load's c.g., E's x: north of the origin
    assert fixes[0]["latitude"] == pytest.approx(ORIGIN[0] + math.degrees(north_m / 6378137.0), abs=1e-9)
