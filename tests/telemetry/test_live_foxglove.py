"""``--foxglove``: a paced ``conex-jsb tunnel`` serves its channels live through foxglove-sdk's WebSocket
server; a real WebSocket client speaking foxglove.websocket.v1 (advertise -> subscribe -> binary message
data) receives the scene and the plotted channels, the same JSON as the log."""
import json
import struct
import subprocess
import sys
import time

import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

WANTED = ("/scene", "/tf", "/conex/load_state", "/conex/cable_tensions")
CLI = [sys.executable, "-c", "import sys; from conex_jsb.cli import main; sys.exit(main())"]


def _cli(*argv, **kw):
    return subprocess.Popen([*CLI, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_a_websocket_client_receives_live_scene_and_plot_messages(tmp_path):
    proc = _cli("tunnel", "--airspeed", "78", "--duration", "30", "--perturb", "psi_deg=5", "--realtime", "2",
                "--foxglove", "127.0.0.1:0", "--no-progress", "--out", str(tmp_path / "run.csv"),
                "--mcap", str(tmp_path / "run.mcap"))
    try:
        line = ""
        deadline = time.monotonic() + 120
        while "ws://" not in line and time.monotonic() < deadline:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        url = line.strip().split()[-1]
        got: dict[str, list] = {}
        with connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=30) as ws:
            assert ws.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
            channels, subscribed = {}, {}
            deadline = time.monotonic() + 90
            statuses, resubscribed = [], time.monotonic()
            while time.monotonic() < deadline and not all(len(got.get(t, [])) >= 5 for t in WANTED):
                if time.monotonic() - resubscribed > 2.0:      # a subscription the server lost in a race
                    resubscribed = time.monotonic()
                    again = [c for c in channels.values() if c["topic"] not in got]
                    for c in again:
                        subscribed[len(subscribed) + 1] = c
                    if again:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": sid, "channelId": c["id"]} for sid, c in subscribed.items() if c in again]}))
                try:
                    frame = ws.recv(timeout=30)
                except ConnectionClosed:
                    break
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "status":
                        statuses.append(msg["message"])
                    if msg["op"] == "advertise":                 # subscribe to what is checked below
                        new = [c for c in msg["channels"] if c["id"] not in channels and c["topic"] in WANTED]
                        for c in new:
                            channels[c["id"]] = c
                            subscribed[len(subscribed) + 1] = c
                        if new:
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sid, "channelId": c["id"]} for sid, c in subscribed.items()
                                if c in new]}))
                    continue
                assert frame[0] == 0x01                    # message data: subscription id, log time, payload
                sid, log_ns = struct.unpack_from("<IQ", frame, 1)
                ch = subscribed[sid]
                got.setdefault(ch["topic"], []).append((log_ns, json.loads(frame[13:])))
    finally:
        proc.kill()
        proc.wait(30)
    counts = {t: len(v) for t, v in got.items()}
    assert all(counts.get(t, 0) >= 5 for t in WANTED), (counts, statuses)
    assert channels and {c["encoding"] for c in channels.values()} == {"json"}
    by_topic = {c["topic"]: c for c in channels.values()}
    assert by_topic["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert by_topic["/conex/load_state"]["schemaName"] == "conex.LoadState"
    scene = got["/scene"][-1][1]
    box = next(e for e in scene["entities"] if e["id"] == "container")["cubes"][0]["size"]
    assert box["x"] == pytest.approx(8 * 0.3048)          # metres, as in the log
    states = got["/conex/load_state"]
    assert [m["t_s"] for _, m in states] == sorted(m["t_s"] for _, m in states)
    assert all(ns == round(m["t_s"] * 1e9) for ns, m in states)     # stamped with the simulation time
    assert any(abs(m["psi_deg"]) > 0.5 for _, m in states)


def test_foxglove_without_realtime_is_refused_in_one_line(tmp_path):
    proc = _cli("tunnel", "--duration", "1", "--foxglove", "--no-progress", "--out", str(tmp_path / "r.csv"))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert "--foxglove 127.0.0.1:8765 needs --realtime" in err and len(err.strip().splitlines()) == 1, err
