"""`conex-jsb fly --mcap`: the aircraft's own state goes into the log beside the load's."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from mcap.reader import make_reader

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")


def test_fly_logs_aircraft_and_load_to_mcap(tmp_path):
    log = tmp_path / "fly.mcap"
    res = subprocess.run([CLI, "fly", "--airspeed", "60", "--duration", "3", "--out", str(tmp_path / "fly.csv"),
                          "--mcap", str(log)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    aircraft, load, fixes = [], 0, []
    with log.open("rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            if channel.topic == "/conex/aircraft":
                aircraft.append(json.loads(message.data))
            load += channel.topic == "/conex/load_state"
            if channel.topic == "/location":
                fixes.append(json.loads(message.data))
    assert len(aircraft) == load == 61  # 3 s at 20 Hz, both streams
    speeds = [a[k] for a in aircraft for k in a if "airspeed" in k]
    assert speeds and all(55.0 < v < 65.0 for v in speeds), speeds[:3]
    # the Map panel's foxglove.LocationFix follows the aircraft (altitude in m)
    a0 = aircraft[0]
    assert len(fixes) >= 3
    assert all(abs(f["latitude"] - a0["lat_deg"]) < 2e-3 and abs(f["longitude"] - a0["lon_deg"]) < 2e-3
               for f in fixes)        # 3 s at 60 kt: about 90 m, 1e-3 deg
    assert all(abs(f["altitude"] - a0["alt_ft"] * 0.3048) < 30.0 for f in fixes)
