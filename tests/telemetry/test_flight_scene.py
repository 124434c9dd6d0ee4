"""A host flight's scene in Foxglove, from a real `conex-jsb fly --mcap ... --origin ...` (JSBSim): the load's
and the aircraft's /tf poses move with the flight's own state (the CSV's positions, in metres), the cables hang
from the hooks, /conex/load_state is filled, and the Map panel's LocationFix starts at the origin given."""
import csv
import subprocess

import numpy as np
import pytest

from conex_jsb.telemetry.mcap.reader import load_log

from test_cli_tunnel_telemetry import CLI

M_PER_FT = 0.3048
ORIGIN = (47.4647, 8.5492, 1416.0)          # Zurich airport: any place but the default


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fly")
    res = subprocess.run([CLI, "fly", "--airspeed", "80", "--duration", "10", "--out", str(tmp / "fly.csv"),
                          "--mcap", str(tmp / "fly.mcap"), "--origin", ",".join(map(str, ORIGIN))],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with open(tmp / "fly.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    run = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return run, load_log(tmp / "fly.mcap")


def test_the_load_and_the_aircraft_move_in_tf_with_the_flight(flight):
    run, log = flight
    t_ms = np.rint(run["t_s"] * 1000).astype(int).tolist()
    poses = {"load": [], "aircraft": []}
    for _, ns, m in log.iter_json("/tf"):
        if m["child_frame_id"] in poses:
            poses[m["child_frame_id"]].append((round(ns / 1e6), m["translation"]))
    assert len(poses["load"]) >= 90                               # 10 Hz of the 10 s flight
    for frame, prefix in (("load", ""), ("aircraft", "ac_")):
        for ms, tr in poses[frame]:
            i = t_ms.index(ms)
            for a in "xyz":
                assert tr[a] == pytest.approx(run[f"{prefix}{a}_ft"][i] * M_PER_FT, abs=0.01), (frame, ms, a)
    x_load = [tr["x"] for _, tr in poses["load"]]
    assert x_load[-1] - x_load[0] > 300.0                         # 80 kt for 10 s: about 400 m north


def test_the_box_and_the_cables_hang_from_the_hooks(flight):
    run, log = flight
    scenes = [m for _, _, m in log.iter_json("/scene")]
    box = next(e for e in scenes[0]["entities"] if e["id"] == "container")["cubes"][0]["size"]
    assert box["x"] == pytest.approx(2.44, abs=0.01)
    last = {e["id"]: e for e in scenes[-1]["entities"]}
    hooks = [s["pose"]["position"] for s in last["cables"]["spheres"]]
    ends = [line["points"][0] for line in last["cables"]["lines"]]
    assert all(any(p == h for h in hooks) for p in ends)          # every cable starts at a hook
    aircraft_x = [tr["x"] for _, _, m in log.iter_json("/tf") if m["child_frame_id"] == "aircraft"
                  for tr in [m["translation"]]]
    assert abs(hooks[0]["x"] - aircraft_x[-1]) < 10.0             # the hooks fly with the aircraft


def test_load_state_is_filled_and_the_map_starts_at_the_origin(flight):
    run, log = flight
    first = next(m for _, _, m in log.iter_json("/conex/load_state"))
    assert all(first[k] is not None for k in ("x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps"))
    assert first["x_ft"] == pytest.approx(run["x_ft"][0], rel=1e-9)
    fix = next(m for _, _, m in log.iter_json("/location"))
    assert (fix["latitude"], fix["longitude"]) == pytest.approx(ORIGIN[:2], abs=1e-7)


def test_a_bad_origin_is_refused_naming_the_option(tmp_path):
    res = subprocess.run([CLI, "tunnel", "--duration", "1", "--out", str(tmp_path / "r.csv"), "--origin", "95,0,0"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    last = res.stderr.strip().splitlines()[-1]
    assert "--origin" in last and "'95,0,0'" in last and "-90..90" in last, res.stderr
