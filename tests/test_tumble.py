"""A tumble is a result, never an amplitude: a tunnel run whose load yaws beyond ``sim.tumble_yaw_deg`` from trim
(past 90 deg the inverted-V sling's cables would cross) is marked "tumbled" with the time, in ``tunnel --json``,
the sidecar, ``lco`` and a study row; the batch path gives the one-by-one verdict; a numerical blow-up that spins
the box is still a divergence (tests/test_core_sim.py)."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.runfile import read_run
from conex_jsb.sim.batch import BatchRun, run_batch
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.study.kinds import run_task, run_tunnel_one_by_one
from conex_jsb.study.spec import parse_study
from conex_jsb.units import kt_to_fps, rad_to_deg
from helpers import ROOT

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
MODEL_SCALE = ROOT / "configs" / "unsteady-yaw-model-scale-linear.toml"
DURATION_S = 35.0        # the 80 kt model-scale run with the linear law tumbles near 26 s (measured 26.2 s)


def _cli(*argv):
    res = subprocess.run([CLI, *map(str, argv)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return res


@pytest.fixture(scope="module")
def tumbled_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tumble") / "run.csv"
    res = _cli("tunnel", "--airspeed", 80, "--duration", DURATION_S, "--perturb", "psi_deg=2", "--config",
               MODEL_SCALE, "--no-progress", "--json", "--out", out)
    return out, json.loads(res.stdout)


def test_tunnel_json_and_sidecar_say_tumbled_with_the_time(tumbled_run):
    out, doc = tumbled_run
    assert doc["status"] == "tumbled" and doc["lco"] is None
    t = doc["t_tumble_s"]
    assert 0.0 < t < DURATION_S and doc["verdict"].startswith(f"tumbled at t = {t:.2f} s")
    run = read_run(out)
    side = run.sidecar["run"]
    assert side["status"] == "tumbled" and side["t_tumble_s"] == pytest.approx(t)
    # the run goes on; at the verdict's time the record is yawed just past 90 deg from the trim's 0
    i = int(np.searchsorted(run.t_s, t))
    assert run.t_s[-1] == pytest.approx(DURATION_S)
    assert rad_to_deg(abs(run.channels["psi"][i])) > 90.0 > rad_to_deg(abs(run.channels["psi"][i - 1]))


def test_lco_of_a_tumbled_run_says_tumbled_never_an_amplitude(tumbled_run):
    out, doc = tumbled_run
    text = _cli("lco", out).stdout
    assert f"tumbled at t = {doc['t_tumble_s']:.2f} s" in text and "psi" not in text
    lco = json.loads(_cli("lco", out, "--json").stdout)
    assert lco["status"] == "tumbled" and lco["t_tumble_s"] == pytest.approx(doc["t_tumble_s"])
    assert "amplitude_deg" not in lco


def test_lco_finds_a_tumble_in_a_record_without_the_verdict(tumbled_run, tmp_path):
    """A record from elsewhere (its sidecar without the verdict) that yaws beyond the limit is judged from its data."""
    out, doc = tumbled_run
    lines = [ln for ln in out.with_suffix(".toml").read_text().splitlines()
             if not ln.startswith(("t_tumble_s =", "verdict ="))]
    (tmp_path / "run.toml").write_text("\n".join(lines).replace('status = "tumbled"', 'status = "ok"') + "\n")
    (tmp_path / "run.csv").write_text(out.read_text())
    assert read_run(tmp_path / "run.csv").sidecar["run"]["status"] == "ok"
    lco = json.loads(_cli("lco", tmp_path / "run.csv", "--json").stdout)
    # judged from the record's first yaw (the trim's plus the 2 deg perturbation), not the trim's: within a fraction
    # of a second of the run's verdict, before or after it by the side the load tumbles to (measured 0.03 s before)
    assert lco["status"] == "tumbled" and abs(lco["t_tumble_s"] - doc["t_tumble_s"]) < 0.5


def test_140kt_past_the_rear_cables_slack_is_a_tumble_in_the_batch_and_one_by_one():
    """The default model at 140 kt, rear cables slack: swung +-97 deg once reported as an LCO of 70 deg."""
    cfg, dt, dur = load_config("conex-2k"), 0.01, 20.0
    n = int(round(dur / dt))
    v = np.full(n + 1, kt_to_fps(140.0))
    res = run_batch([BatchRun(cfg, v, np.zeros(n + 1), {"psi_rad": math.radians(2.0)})], dt, dur, 10,
                    ("psi_rad",))
    one = simulate_tunnel(cfg, AirspeedSchedule(v[0]), dur, perturb={"psi_rad": math.radians(2.0)})
    assert res.status[0] == 0 and one.meta["status"] == "tumbled"
    assert res.t_tumble_s[0] == pytest.approx(one.meta["t_tumble_s"], abs=0.1) and res.errors[0].startswith("tumbled")
    assert np.isfinite(res.outputs[0]).all() and res.outputs.shape[2] == 1   # it went on; only psi returned


def test_a_study_row_says_tumbled():
    s = parse_study({"study": {"name": "tumble"}, "run": {"duration_s": 20.0, "perturb": {"psi_deg": 2.0}},
                     "grid": {"run.airspeed_kt": [60.0, 140.0]},
                     "metrics": {"keep": ["lco_amplitude_deg"], "window_s": 5.0}})
    slow, fast = run_task(s, s.cases())
    assert slow["status"] == "ok" and math.isfinite(slow["lco_amplitude_deg"])
    assert fast["status"] == "tumbled" and fast["error"].startswith("tumbled at t = ")
    assert 0.0 < fast["t_fail_s"] < 20.0 and math.isnan(fast["lco_amplitude_deg"])
    ref = run_tunnel_one_by_one(s, s.cases()[1])
    assert ref["status"] == "tumbled" and ref["t_fail_s"] == pytest.approx(fast["t_fail_s"])


def test_a_flight_sweep_row_says_tumbled():
    """The flight's criterion: the load's yaw relative to the aircraft's heading. With the limit lowered below the
    2 deg perturbation the load is beyond it at the first step: the row is "tumbled" with the time, no numbers."""
    from conex_jsb.host.sweep import fly_one
    row = fly_one(60.0, 1.0, load_config("conex-2k", overrides={"sim.tumble_yaw_deg": 1.0}), None)
    assert row.status == "tumbled" and row.reason.startswith("tumbled at t = 0.0")
    assert row.report_row() == {"airspeed_kt": 60.0, "mode": "open loop", "status": "tumbled", "reason": row.reason}
    assert fly_one(60.0, 1.0, load_config("conex-2k"), None).status == "ok"     # 2 deg is no tumble at 90


def test_the_reports_lco_rows_and_held_out_checks_say_tumbled():
    from conex_jsb.analysis.heldout import lco_amplitude, lco_frequency, lco_run
    cfg = load_config("conex-2k", config_file=MODEL_SCALE)
    row = lco_run(cfg, 80.0, DURATION_S, 5.0)
    assert row["status"] == "tumbled" and 0.0 < row["t_tumble_s"] < DURATION_S
    check = lco_amplitude("lco_80kt_deg", row, {"psi": 20, "phi": 15, "aim_fraction": 0.35})
    assert not check.within and check.detail == f"tumbled at t = {row['t_tumble_s']:.1f} s at 80 kt"
    assert check.measured == {"t_tumble_s": row["t_tumble_s"]}
    assert lco_frequency([row], {"low": 2.5, "high": 4.5}).detail == "no LCO above 1 deg"


def test_a_ramp_flight_says_tumbled_from_the_bin_it_tumbled_in():
    from conex_jsb.host.sweep import fly_ramp
    rows = fly_ramp(60.0, 70.0, 2.0, load_config("conex-2k", overrides={"sim.tumble_yaw_deg": 1.0}))
    assert [r.status for r in rows] == ["tumbled", "tumbled"]
    assert rows[0].reason.startswith("tumbled at t = 0.0") and rows[0].reason.endswith("kt")
