"""Viewers of a paced `conex-jsb tunnel --foxglove` (a real WebSocket client on 127.0.0.1, subscribing to each
channel the moment it is advertised, never again): one that connects as soon as the server is up and one that
connects seconds into the run both get the run configuration (latched) and the load's state, with no
"unknown channel" from the server."""
import json
import struct
import time

from websockets.sync.client import connect

from test_live_foxglove import _cli


def view(url, done, timeout_s=60):
    """Connect, subscribe to every channel as it is advertised, collect messages by topic until ``done(got)``."""
    got, statuses, subscribed = {}, [], {}
    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=30) as ws:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not done(got):
            frame = ws.recv(timeout=30)
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "status":
                    statuses.append(msg["message"])
                if msg["op"] == "advertise":
                    subs = [{"id": len(subscribed) + 1 + i, "channelId": c["id"]} for i, c in enumerate(msg["channels"])]
                    subscribed.update({s["id"]: c["topic"] for s, c in zip(subs, msg["channels"])})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            sid, _ = struct.unpack_from("<IQ", frame, 1)
            got.setdefault(subscribed[sid], []).append(json.loads(frame[13:]))
    return got, statuses


def test_a_late_viewer_gets_the_run_configuration_and_live_data(tmp_path):
    proc = _cli("tunnel", "--airspeed", "78", "--duration", "40", "--perturb", "psi_deg=5", "--realtime", "2",
                "--foxglove", "127.0.0.1:0", "--no-progress", "--out", str(tmp_path / "run.csv"))
    try:
        line, deadline = "", time.monotonic() + 120
        while "ws://" not in line and time.monotonic() < deadline:
            line = proc.stderr.readline()
            assert line or proc.poll() is None, proc.stderr.read()
        url = line.strip().split()[-1]
        early, early_statuses = view(url, lambda got: "/conex/load_state" in got, 120)   # from the start
        time.sleep(2.0)
        got, statuses = view(url, lambda got: "/conex/run_config" in got and len(got.get("/conex/load_state", [])) >= 5)
    finally:
        proc.kill()
        proc.wait(30)
    assert "/conex/run_config" in got, (sorted(got), statuses)
    assert got["/conex/run_config"][0]["config"]["mode"] == "tunnel"           # the run's meta (cli.py)
    assert len(got.get("/conex/load_state", [])) >= 5
    assert got["/conex/load_state"][0]["t_s"] > 2.0                   # it came late: the run was under way
    assert not [s for s in statuses + early_statuses if "nknown" in s], (statuses, early_statuses)
    assert "/conex/run_config" in early and early["/conex/load_state"][0]["t_s"] < got["/conex/load_state"][0]["t_s"]
