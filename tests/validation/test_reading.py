"""Measured-run preparation: units, Froude scaling, time-base repairs, errors naming row and column."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.runfile import RunFileError, write_run
from conex_jsb.units import kt_to_fps
from conex_jsb.validation.measured import prepare


def _write(path, cols, side=None):
    write_run(path, cols, side or {"run": {"load": "conex-2k", "scale": 1, "airspeed_kt": 40.0}})
    return path


def test_units_from_names_and_missing_columns(tmp_path):
    t = np.arange(0, 2, 0.01)
    p = _write(tmp_path / "r.csv", {"t_s": t, "phi_deg": np.full_like(t, 2.0), "tau_fwd_g": np.full_like(t, 0.5)})
    run = prepare(p)
    assert run.channels["phi"][0] == pytest.approx(np.radians(2.0))
    assert run.channels["airspeed"][0] == pytest.approx(kt_to_fps(40.0))
    assert "no airspeed column" in " ".join(run.notes)


def test_model_scale_is_froude_scaled(tmp_path):
    n = 11.0
    t = np.arange(0, 2, 0.01) / np.sqrt(n)        # model-scale time
    p = _write(tmp_path / "m.csv", {"t_s": t, "p_dps": np.full_like(t, 10.0), "airspeed_mps": np.full_like(t, 6.0),
                                    "z_m": np.full_like(t, 0.5)},
               {"run": {"load": "conex-2k", "scale": 11}})
    run = prepare(p)
    assert run.t_s[-1] == pytest.approx(1.99, rel=1e-6)
    assert run.channels["p"][0] == pytest.approx(np.radians(10.0) / np.sqrt(n))
    assert run.channels["airspeed"][0] == pytest.approx(6.0 / 0.3048 * np.sqrt(n))
    assert run.channels["z"][0] == pytest.approx(0.5 / 0.3048 * n)


def test_duplicated_stamps_are_merged_and_reported(tmp_path):
    t = np.arange(0, 1, 0.01)
    t = np.insert(t, 50, t[50])
    phi = np.arange(t.size, dtype=float)
    p = _write(tmp_path / "d.csv", {"t_s": t, "phi_deg": phi})
    run = prepare(p)
    assert run.t_s.size == t.size - 1
    assert np.degrees(run.channels["phi"][50]) == pytest.approx(50.5)
    assert any("duplicated" in n and "row 53" in n for n in run.notes)


def test_irregular_stamps_are_resampled(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(0.01 + 0.004 * rng.random(300))
    p = _write(tmp_path / "i.csv", {"t_s": t, "phi_deg": np.sin(t)})
    run = prepare(p)
    assert np.ptp(np.diff(run.t_s)) < 1e-9
    assert any("resampled" in n for n in run.notes)
    assert np.degrees(run.channels["phi"]) == pytest.approx(np.sin(run.t_s), abs=1e-4)


def test_time_running_backwards_names_the_row(tmp_path):
    t = np.arange(0, 1, 0.01)
    t[40] = 0.1
    p = _write(tmp_path / "b.csv", {"t_s": t, "phi_deg": np.zeros_like(t)})
    with pytest.raises(RunFileError, match=r"row 42, column 't_s'.*backwards"):
        prepare(p)


def test_bad_cell_names_row_and_column(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("t_s,phi_deg\n0,1\n0.01,abc\n")
    (tmp_path / "x.toml").write_text('[run]\nload = "conex-2k"\nairspeed_kt = 40\n')
    with pytest.raises(RunFileError, match=r"row 3, column 2 \('phi_deg'\)"):
        prepare(p)


def test_unknown_sidecar_key_names_the_file(tmp_path):
    t = np.arange(0, 1, 0.01)
    p = _write(tmp_path / "k.csv", {"t_s": t, "phi_deg": t}, {"run": {"load": "conex-2k", "airspeed_kt": 40.0},
                                                          "rig": {"rear_hook_rise_in": 20.0}})
    with pytest.raises(ValueError, match=r"k\.toml.*rig\.rear_hook_rise_in"):
        prepare(p)
