"""Frequency responses (known system), LCO metrics (synthetic signals), trim and slack, and the CLI contracts."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from conex_jsb.analysis.freqresp import cifer_cost, frequency_response
from conex_jsb.analysis.lco import lco_analysis
from conex_jsb.analysis.trim import cable_strains, parse_range, slack_airspeed_kt, trim_point
from conex_jsb.config import load_config
from conex_jsb.load.model import LoadModel

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")


def _known_system_run(noise=0.0):
    sys2 = signal.lti([4.0], [1.0, 0.4, 4.0])  # omega 2 rad/s, zeta 0.1
    t = np.arange(0, 300, 0.02)
    w0, w1 = 0.3, 10.0
    phase = w0 * t + (w1 - w0) * t ** 2 / (2 * t[-1])
    u = np.sin(phase)
    _, y, _ = signal.lsim(sys2, u, t)
    rng = np.random.default_rng(5)
    return sys2, t, u, y + noise * rng.normal(size=len(t))


def test_frequency_response_of_a_known_system():
    sys2, t, u, y = _known_system_run(noise=0.02)
    frf = frequency_response(t, u, y)
    _, h_true = signal.freqresp(sys2, frf.omega_rad_s)
    good = (frf.coherence > 0.9) & (frf.omega_rad_s > 0.5) & (frf.omega_rad_s < 8)
    assert good.sum() > 40
    err_db = np.abs(20 * np.log10(np.abs(frf.h[good]) / np.abs(h_true[good])))
    err_deg = np.abs(np.degrees(np.angle(frf.h[good] / h_true[good])))
    assert np.median(err_db) < 0.5 and np.median(err_deg) < 3.0
    assert cifer_cost(frf, h_true) < 20.0
    _, h_wrong = signal.freqresp(signal.lti([4.0], [1.0, 0.4, 6.0]), frf.omega_rad_s)
    assert cifer_cost(frf, h_wrong) > 5 * cifer_cost(frf, h_true)


def test_noise_lowers_coherence():
    _, t, u, y_clean = _known_system_run(0.0)
    _, _, _, y_noisy = _known_system_run(2.0)
    c_clean = frequency_response(t, u, y_clean).coherence
    c_noisy = frequency_response(t, u, y_noisy).coherence
    assert np.mean(c_noisy) < np.mean(c_clean) - 0.1


def test_lco_metrics_of_synthetic_oscillation():
    t = np.arange(0, 60, 0.01)
    w = 3.2
    ch = {"psi": np.radians(20) * np.sin(w * t), "phi": -np.radians(15) * np.sin(w * t),
          "theta": np.radians(-5) + np.radians(4) * np.sin(2 * w * t + 0.3)}
    for i in range(1, 5):
        ch[f"T{i}"] = np.maximum(0.0, 500 + 600 * np.sin(w * t + i))
    res = lco_analysis(t, ch, window_s=30.0)
    assert res.amplitude_deg["psi"] == pytest.approx(20, rel=1e-3)
    assert res.amplitude_deg["phi"] == pytest.approx(15, rel=1e-3)
    assert res.amplitude_deg["theta"] == pytest.approx(4, rel=1e-3)
    assert res.lco_frequency_rad_s == pytest.approx(w, rel=5e-3)
    assert abs(abs(res.roll_yaw_phase_deg) - 180) < 3
    assert res.pitch_at_twice_lateral
    assert res.min_rear_tension_lb == 0.0 and 0.0 < res.slack_fraction < 1.0


def test_slack_airspeed_is_a_root_not_a_grid_point():
    cfg = load_config("conex-2k")
    v = slack_airspeed_kt(cfg)
    assert v is not None and v % 10 != 0
    model = LoadModel(cfg)
    just_below = trim_point(model, v - 0.01)
    assert cable_strains(model, trim_point(model, v).x)[:2].min() == pytest.approx(0.0, abs=1e-6)
    assert just_below.rear_strain_min > 0 and min(just_below.outputs["T1_lb"], just_below.outputs["T2_lb"]) < 5.0
    above = trim_point(model, v + 5.0)
    assert min(above.outputs["T1_lb"], above.outputs["T2_lb"]) == 0.0


def test_trim_trend_as_the_paper():
    model = LoadModel(load_config("conex-2k"))
    lo, hi = trim_point(model, 0.0), trim_point(model, 90.0, None)
    assert hi.outputs["tau_fwd_g"] > lo.outputs["tau_fwd_g"] and hi.outputs["tau_rear_g"] < lo.outputs["tau_rear_g"]
    assert abs(hi.outputs["psi_rad"]) < 1e-9 and abs(hi.outputs["phi_rad"]) < 1e-9
    assert lo.outputs["tau_fwd_g"] + lo.outputs["tau_rear_g"] >= 1.0  # the V sling splits the weight with angle


def test_parse_range():
    assert list(parse_range("0:150:50")) == [0, 50, 100, 150]
    assert list(parse_range("40,78")) == [40, 78]
    with pytest.raises(ValueError, match="START:STOP:STEP"):
        parse_range("0:10:-1")


def test_cli_trim_and_modes_json():
    res = subprocess.run([CLI, "trim", "--load", "conex-2k", "--airspeeds", "0:150:5", "--json"], capture_output=True,
                         text=True, check=True)
    out = json.loads(res.stdout)
    assert len(out["trim"]) == 31 and out["slack_airspeed_kt"] > 0
    rec = out["trim"][10]
    assert {"airspeed_kt", "tau_fwd_g", "tau_rear_g", "theta_fwd_deg", "phi_fwd_deg", "T1_lb", "T4_lb",
            "phi_deg", "theta_deg", "psi_deg"} <= set(rec)
    res = subprocess.run([CLI, "modes", "--load", "conex-2k", "--airspeed", "91", "--json"], capture_output=True,
                         text=True, check=True)
    ms = json.loads(res.stdout)["modes"]
    names = {m["name"] for m in ms}
    assert "roll-yaw coupled" in names and "lateral pendulum" in names
    m = ms[0]
    assert {"name", "real_rad_s", "imag_rad_s", "damping", "weights"} <= set(m) and "phi_rad" in m["weights"]


def test_cli_freqresp_and_lco_on_a_sweep_run(tmp_path):
    run = tmp_path / "sweep.csv"
    cfg = tmp_path / "c.toml"
    cfg.write_text("[inputs]\nsweep_duration_s = 100.0\namplitude_ft = 0.3\n[sim]\nsample_rate_hz = 50.0\n")
    subprocess.run([CLI, "tunnel", "--airspeed", "40", "--duration", "110", "--input", "sweep", "--config", str(cfg),
                    "--out", str(run), "--no-progress"], check=True, capture_output=True)
    res = subprocess.run([CLI, "freqresp", str(run), "--input", "y_cmd", "--output", "phi_deg", "--json",
                          "--plot", str(tmp_path / "bode.png")], capture_output=True, text=True, check=True)
    fr = json.loads(res.stdout)
    assert fr["unit"] == "deg/ft" and len(fr["omega_rad_s"]) == len(fr["coherence"]) > 50
    assert math.isfinite(fr["cifer_cost_J"]) and fr["model_airspeed_kt"] == pytest.approx(40.0)
    assert (tmp_path / "bode.png").stat().st_size > 10000
    res = subprocess.run([CLI, "lco", str(run), "--json"], capture_output=True, text=True, check=True)
    lco = json.loads(res.stdout)
    assert set(lco["amplitude_deg"]) == {"phi", "theta", "psi"}


def test_cli_bad_airspeed_list_is_a_clear_error():
    res = subprocess.run([CLI, "trim", "--airspeeds", "0:abc"], capture_output=True, text=True)
    assert res.returncode == 2 and "START:STOP:STEP" in res.stderr


def test_one_window_spectra_equal_scipy_welch_and_csd():
    """The single-pass spectra (stft once per signal, closed-form detrend) equal scipy's welch/csd ratio."""
    from scipy import signal
    from conex_jsb.analysis.freqresp import _detrend_linear, _single_window
    rng = np.random.default_rng(3)
    x = rng.standard_normal((7, 300)) + np.linspace(0, 5, 300)
    np.testing.assert_allclose(_detrend_linear(x), signal.detrend(x, type="linear"), atol=1e-12)
    u = rng.standard_normal(4000)
    y = signal.lfilter([0.3], [1, -0.7], u) + 0.1 * rng.standard_normal(4000)
    om, h, coh, _ = _single_window(u, y, 100.0, 800)
    kw = dict(fs=100.0, window="hann", nperseg=800, noverlap=640, detrend="linear")
    _, gxx = signal.welch(u, **kw)
    _, gyy = signal.welch(y, **kw)
    _, gxy = signal.csd(u, y, **kw)
    np.testing.assert_allclose(h[1:], (gxy / gxx)[1:], rtol=1e-9)
    np.testing.assert_allclose(coh[1:], (np.abs(gxy) ** 2 / (gxx * gyy))[1:], rtol=1e-9)


def test_lco_json_of_a_run_at_rest_has_no_nan(tmp_path, capsys):
    """A run without oscillation has no LCO frequency: the JSON says null (strict JSON), never NaN."""
    import json

    from conex_jsb.cli import main
    run = tmp_path / "rest.csv"
    assert main(["tunnel", "--duration", "3", "--no-progress", "--out", str(run)]) == 0
    capsys.readouterr()
    assert main(["lco", str(run), "--json"]) == 0

    def no_nan(text):
        raise AssertionError(f"non-finite number {text} in the lco JSON")
    res = json.loads(capsys.readouterr().out, parse_constant=no_nan)
    assert res["lco_frequency_rad_s"] is None and res["amplitude_deg"]["psi"] == 0.0
