"""The two-way coupling: momentum balance through the hooks, and a short free flight with the load."""

import math

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.host.coupling import SlungLoad
from conex_jsb.host.flight import fly_with_load
from conex_jsb.host.properties import Fdm
from conex_jsb.host.trim import trim
from conex_jsb.load.model import IX


def test_momentum_exchanged_through_the_hooks_balances():
    """Hover, no aero, no cable damping, the load released 1 ft off its equilibrium: the impulse the
    hooks give the airframe equals minus the cable impulse on the load (its momentum change minus gravity)."""
    cfg = load_config("conex-2k", overrides={"aero.enabled": False, "cable.damping_lb_s_ft": 0.0,
                                             "cable.model": "linear"})
    fdm = Fdm.load()
    trim(fdm, 0.0)
    load = SlungLoad.attach(fdm, cfg=cfg, n_sub=8)
    load.x[IX["z_ft"]] -= 0.3
    load.x[IX["x_ft"]] += 0.5
    p0 = load.momentum_e_lbs()
    m = load.model.params.mass_slug
    for _ in range(240):
        load.step()
        fdm.run()
    t = load.time_s
    cable_impulse_on_load = load.momentum_e_lbs() - p0 - m * np.array([0.0, 0.0, cfg.environment.g_ft_s2]) * t
    exchanged = np.abs(load.impulse_on_airframe_e_lbs).max()
    assert exchanged > 1000.0      # the hooks did work hard (about the load weight times 2 s)
    np.testing.assert_allclose(load.impulse_on_airframe_e_lbs, -cable_impulse_on_load,
                               atol=1e-3 * exchanged)


def test_short_free_flight_with_load_stays_trimmed():
    fdm, res, load = fly_with_load(80.0)
    assert res.max_residual_g < 1e-3
    tau0 = load.outputs()["tau_fwd_g"]
    for _ in range(int(10.0 / fdm.dt_s)):
        load.step()
        fdm.run()
    assert abs(fdm.get("vtrue_kt") - 80.0) < 1.0
    assert abs(fdm.get("h_sl_ft") - 1000.0) < 5.0
    assert abs(load.outputs()["tau_fwd_g"] - tau0) < 0.02
    assert abs(math.degrees(load.x[IX["phi_rad"]])) < 1.0


def test_ach_command_moves_the_jsbsim_hook():
    fdm, _, load = fly_with_load(0.0, iterations=1)
    y0 = load.hooks[0].location_struct_in()[1]
    for _ in range(240):
        load.step(y_cmd_ft=1.0)
        fdm.run()
    y_hook = load.x[IX["y_hook_fwd_ft"]]
    assert y_hook > 0.5
    assert load.hooks[0].location_struct_in()[1] - y0 == pytest.approx(12.0 * y_hook)
    with pytest.raises(ValueError, match="y_cmd_ft"):
        load.step(y_cmd_ft=99.0)
