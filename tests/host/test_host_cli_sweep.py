import argparse
import csv
import subprocess
import sys
from pathlib import Path

from conex_jsb.host.cli import add_fly_parser

ROOT = Path(__file__).resolve().parents[2]


def test_fly_writes_csv(tmp_path):
    ap = argparse.ArgumentParser()
    add_fly_parser(ap.add_subparsers())
    args = ap.parse_args(["fly", "--airspeed", "60", "--duration", "2", "--out", str(tmp_path / "f.csv")])
    assert args.func(args) == 0
    rows = list(csv.DictReader((tmp_path / "f.csv").open()))
    assert len(rows) >= 40 and abs(float(rows[-1]["airspeed_kt"]) - 60.0) < 1.0
    assert 0.3 < float(rows[-1]["tau_fwd_g"]) < 1.5


def test_sweep_two_speeds(tmp_path):
    out = tmp_path / "s.csv"
    r = subprocess.run([sys.executable, str(ROOT / "harness" / "speed_sweep.py"), "--speeds", "0", "100",
                        "--duration", "2", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader(out.open()))
    assert [float(x["airspeed_kt"]) for x in rows] == [0.0, 100.0]
    assert float(rows[1]["theta_trim_deg"]) < float(rows[0]["theta_trim_deg"])  # nose lowers with speed
