"""The numba kernel against the independent plain-numpy reference of the same right-hand side."""

import sys
from pathlib import Path

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.load.equilibrium import static_equilibrium
from conex_jsb.load.model import N_STATES, STATE_NAMES, LoadModel
from conex_jsb.units import kt_to_fps
from helpers import assert_channels_close

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from numpy_reference import rhs_numpy  # noqa: E402


@pytest.mark.parametrize("load, cable, aero, scaling", [
    ("conex-2k", "table", "unsteady", "consistent"), ("conex-4k", "hysteretic", "unsteady", "consistent"),
    ("conex-2k", "linear", "static", "consistent"), ("conex-2k-reference", "table", "unsteady", "printed")])
def test_kernel_matches_numpy_reference(load, cable, aero, scaling):
    cfg = load_config(load, overrides={"cable.model": cable, "aero.model": aero, "aero.unsteady_yaw.scaling": scaling,
                                       "aero.rate_damping_yaw_per_rad": -0.3, "aero.rate_damping_roll_per_rad": -0.1})
    model = LoadModel(cfg)
    v = kt_to_fps(91.0)
    base = static_equilibrium(model, v)
    rng = np.random.default_rng(7)
    scales = np.array([s.scale for s in model.state_table]) * 5
    got, want = [], []
    for _ in range(50):
        x = base + rng.normal(size=N_STATES) * scales
        y_cmd = rng.normal() * 2
        got.append(model.derivatives(0.0, x, (y_cmd, v)))
        want.append(rhs_numpy(x, y_cmd, v, model.hooks.r0_e_ft, model.length_ft, model.params))
    got, want = np.array(got), np.array(want)
    assert np.abs(want).max() > 1.0
    assert_channels_close(dict(zip(STATE_NAMES, got.T)), dict(zip(STATE_NAMES, want.T)), atol=1e-9, rtol=1e-9,
                          what=f"{load}/{cable}/{aero}/{scaling} xdot")
