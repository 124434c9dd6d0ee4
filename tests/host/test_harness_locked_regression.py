"""harness/locked_regression.py: the isolated-load regression's pass/fail table, run as a user would."""

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "harness" / "locked_regression.py"


def _module():
    spec = importlib.util.spec_from_file_location("locked_regression", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_trim_case_prints_a_passing_row_per_channel():
    r = subprocess.run([sys.executable, str(SCRIPT), "--case", "trim-78kt"], capture_output=True, text=True,
                       timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    from conex_jsb.host.regression import CHANNELS
    rows = [line.split() for line in r.stdout.splitlines() if line.strip().split(" ")[0] in CHANNELS]
    assert [row[0] for row in rows] == list(CHANNELS) and all(row[-1] == "PASS" for row in rows)
    assert "PASS: every channel of every case" in r.stdout


def test_a_channel_beyond_its_tolerance_fails_and_names_its_worst_deviation():
    mod = _module()
    t = np.linspace(0.0, 1.0, 11)
    coupled = {ch: np.zeros_like(t) for ch in mod.CHANNELS}
    tunnel = {ch: np.zeros_like(t) for ch in mod.CHANNELS}
    coupled["psi_rad"][7] = 0.05                       # 0.05 rad at t = 0.7 s, tolerance 0.02
    rows, ok = mod.table(SimpleNamespace(t_s=t, coupled=coupled, tunnel=tunnel), {"default": 0.02})
    assert not ok
    (psi,) = [r.split() for r in rows if r.split()[0] == "psi_rad"]
    assert psi[1:3] == ["5.000e-02", "0.70"] and psi[-1] == "FAIL"
    assert sum(r.endswith("FAIL") for r in rows) == 1


def test_an_unknown_case_is_refused_in_one_line():
    r = subprocess.run([sys.executable, str(SCRIPT), "--case", "cruise"], capture_output=True, text=True,
                       timeout=120, cwd=ROOT)
    assert r.returncode == 2 and "unknown case 'cruise'; allowed: trim-78kt" in r.stderr
