"""Linearization: Jacobians checked at a non-trivial trim, and the linear model's round trip."""

import math

import control
import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.load.linearize import OUTPUTS, PAPER_OUTPUTS, jacobians, linearize
from conex_jsb.frames import dcm_l_to_e
from conex_jsb.load.model import IX, STATE_TABLE
from conex_jsb.sim.inputs import AirspeedSchedule, HookInput
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps
from helpers import assert_channels_close


@pytest.fixture(scope="module")
def lin91():
    return linearize(load_config("conex-2k"), 91.0)


def test_state_space_is_named(lin91):
    sys = lin91.sys
    assert isinstance(sys, control.StateSpace)
    assert list(sys.input_labels) == ["y_cmd_ft"]
    assert list(sys.output_labels)[:20] == list(PAPER_OUTPUTS)
    assert list(sys.state_labels)[:12] == [s.name for s in STATE_TABLE[:12]]
    assert "cn_x1_deg" in sys.state_labels and "bw_z1" not in sys.state_labels  # table cables: no hysteresis


def test_jacobian_exact_kinematic_entries(lin91):
    """Entries known in closed form at the (pitched) 91 kt trim: position kinematics and Euler rates."""
    a = lin91.sys.A
    names = list(lin91.sys.state_labels)
    x = lin91.x_trim
    rot = dcm_l_to_e(x[3], x[4], x[5])
    assert abs(x[IX["theta_rad"]]) > 0.02  # non-trivial: the load is pitched at trim
    for i, pos in enumerate(("x_ft", "y_ft", "z_ft")):
        for j, vel in enumerate(("u_fps", "v_fps", "w_fps")):
            assert a[names.index(pos), names.index(vel)] == pytest.approx(rot[i, j], abs=1e-7)
    th, ph = x[IX["theta_rad"]], x[IX["phi_rad"]]
    assert a[names.index("psi_rad"), names.index("r_radps")] == pytest.approx(math.cos(ph) / math.cos(th), abs=1e-7)
    assert a[names.index("phi_rad"), names.index("p_radps")] == pytest.approx(1.0, abs=1e-7)


def test_jacobian_predicts_nonlinear_increments(lin91):
    """A dx against f(x + dx) - f(x - dx) for random small dx, and step-size convergence of the differences."""
    model, x0 = lin91.model, lin91.x_trim
    u0 = np.array([0.0, kt_to_fps(91.0)])
    keep = lin91.state_index
    rng = np.random.default_rng(11)
    scales = np.array([STATE_TABLE[i].scale for i in keep])
    for _ in range(5):
        dx = rng.normal(size=len(keep)) * scales * 1e-4
        xp, xm = x0.copy(), x0.copy()
        xp[keep] += dx
        xm[keep] -= dx
        df = (model.derivatives(0, xp, u0) - model.derivatives(0, xm, u0))[keep] / 2
        pred = lin91.sys.A @ dx
        assert np.max(np.abs(df - pred)) <= 1e-4 * np.max(np.abs(df)) + 1e-12
    a1 = jacobians(model, x0, u0, keep, 1e-3)[0]
    a2 = jacobians(model, x0, u0, keep, 1e-4)[0]
    assert np.max(np.abs(a1 - a2)) <= 1e-4 * np.max(np.abs(a2))


@pytest.mark.parametrize("v_kt", [15.0, 60.0])
def test_linear_model_round_trip_against_nonlinear_run(v_kt):
    """A small hook doublet through the nonlinear model and through the linear model (discretised with the
    simulation's zero-order hold of the command) give the same responses, to 2 % of each channel's peak."""
    cfg = load_config("conex-2k", overrides={"sim.sample_rate_hz": 50.0})
    lin = linearize(cfg, v_kt)
    doublet = HookInput("doublet", start_s=1.0, amplitude_ft=0.01, doublet_width_s=1.0)
    run = simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(v_kt)), 20.0, doublet, x0=lin.x_trim)
    dsys = control.c2d(lin.sys, 1.0 / cfg.sim.sample_rate_hz, "zoh")
    resp = control.forced_response(dsys, T=run.t_s, U=run.output("y_cmd_ft"))
    got, want = {}, {}
    for name in ("phi_rad", "psi_rad", "y_ft", "T3_lb", "phi_fwd_rad"):  # lateral: first order in Y_cmd
        k = OUTPUTS.index(name)
        want[name] = run.output(name) - lin.y_trim[k]
        got[name] = resp.outputs[k]
    assert all(np.max(np.abs(w)) > 0 for w in want.values())
    tol = {n: 0.02 * np.max(np.abs(w)) for n, w in want.items()}
    assert_channels_close(got, want, atol=tol, what=f"linear vs nonlinear doublet response at {v_kt} kt")
