"""Parquet runs through the commands that read runs: ``tunnel --out run.parquet``, then ``lco`` and
``validate`` of it, as a user types them."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conex_jsb.runfile import read_run
from conex_jsb.validation.synthetic import make_run

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")


def _cli(*argv):
    res = subprocess.run([CLI, *map(str, argv)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return res


def test_tunnel_parquet_run_reads_like_its_csv_and_lco_accepts_it(tmp_path):
    for suffix in (".csv", ".parquet"):
        _cli("tunnel", "--airspeed", "100", "--duration", "40", "--perturb", "psi_deg=3", "--no-progress",
             "--out", tmp_path / f"run{suffix}", *(["--force"] if suffix == ".parquet" else []))   # one sidecar
    csv_run, pq_run = read_run(tmp_path / "run.csv"), read_run(tmp_path / "run.parquet")
    assert pq_run.units == csv_run.units and pq_run.sidecar["run"]["load"] == "conex-2k"
    lco = {s: json.loads(_cli("lco", tmp_path / f"run{s}", "--json").stdout) for s in (".csv", ".parquet")}
    for key in ("lco_frequency_rad_s", "roll_yaw_phase_deg"):
        a, b = lco[".csv"][key], lco[".parquet"][key]
        assert math.isfinite(b) and b == pytest.approx(a, rel=1e-6), key
    for axis, amp in lco[".csv"]["amplitude_deg"].items():
        assert lco[".parquet"]["amplitude_deg"][axis] == pytest.approx(amp, rel=1e-6, abs=1e-9), axis
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.parquet", "run.toml"]


def test_validate_accepts_a_parquet_run(tmp_path):
    run = make_run(tmp_path / "clean.parquet", duration_s=20.0, seed=7).path
    _cli("validate", run, "--effects", "rear_hook_height", "--json-file", tmp_path / "report.json")
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["effects_added"] == [] and rep["verdict"].startswith("no significant")
    assert rep["baseline"]["phi_deg"]["nrms"] < 0.1      # the declared model replays its own (noisy) run


def test_a_broken_parquet_run_is_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "broken.parquet"
    bad.write_bytes(b"PAR1 this is not a whole file")
    res = subprocess.run([CLI, "lco", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert str(bad) in res.stderr and "not a readable Parquet file" in res.stderr
