"""The controllers' parameters as a ground station sees them: names, ranges from the settings' own bounds,
refusals that keep the old value, a gain change that keeps the filter's state, and engaging by hand."""

from dataclasses import replace

import numpy as np
import pytest

from conex_jsb.config import ConfigError, load_config
from conex_jsb.control.ach import LaggedFeedbackACH, ach_settings
from conex_jsb.control.cable_length import CableLengthController, cable_length_settings
from conex_jsb.control.params import PARAMS, ControllerParameters, ParameterError
from conex_jsb.control.registry import CONTROLLERS
from conex_jsb.control.registry import ControllerSet
from conex_jsb.sim.closed_loop import simulate_closed_loop
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.units import kt_to_fps

DT = 0.01


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


@pytest.fixture
def params(cfg):
    ach = LaggedFeedbackACH(ach_settings(cfg, "lagged-roll", on_s=1e6), DT)
    clc = CableLengthController(cable_length_settings(cfg, on_s=1e6), DT, cfg.load.weight_lb)
    return ControllerParameters(ach, clc), ach, clc


def test_names_are_ardupilot_style_and_values_are_the_settings(params, cfg):
    p, ach, clc = params
    names = p.names()
    assert {"ACH_ENABLE", "ACH_K", "ACH_ZETA", "ACH_OMEGA", "CLC_ENABLE", "CLC_KP", "CLC_KI"} <= set(names)
    assert all(len(n) <= 16 and n == n.upper() for n in names)
    v = p.values()
    assert v["ACH_K"] == ach.settings.k_ft_per_rad and v["CLC_KI"] == clc.settings.ki
    assert v["ACH_ENABLE"] == 0.0 and v["CLC_ENABLE"] == 0.0


@pytest.mark.parametrize("param", [q for q in PARAMS if q.field is not None and q.allowed != "0 or 1"],
                         ids=lambda q: q.name)
def test_the_range_is_the_settings_own(cfg, param):
    """Just outside the parameter's range the settings themselves refuse the value (one source of bounds)."""
    spec = next(s for s in CONTROLLERS if s.prefix == param.block)
    block = spec.settings(cfg, on_s=1e6).make_block(DT, cfg)
    p = ControllerParameters(block)
    b = param.bounds
    outside = b.hi * 1.5 + 1.0 if b.hi > 0 else b.hi + 1.0
    with pytest.raises(ConfigError):
        replace(block.settings, **{param.field: outside})
    old = p.get(param.name)
    with pytest.raises(ParameterError, match=rf"{param.name}=.* refused; allowed [\[(]"):
        p.set(param.name, outside)
    assert p.get(param.name) == old


def test_refusals_name_the_parameter_and_range_and_keep_the_old_value(params):
    p, ach, _ = params
    with pytest.raises(ParameterError, match=r"ACH_K=100000 refused; allowed \[-10000, 10000\]"):
        p.set("ACH_K", 1e5)
    with pytest.raises(ParameterError, match="ACH_ENABLE=0.5 refused; allowed 0 or 1"):
        p.set("ACH_ENABLE", 0.5)
    with pytest.raises(ParameterError, match="ACH_ZETA=nan refused"):
        p.set("ACH_ZETA", float("nan"))
    with pytest.raises(ParameterError, match="NO_SUCH: no such parameter; known: ACH_ENABLE"):
        p.set("NO_SUCH", 1.0)
    assert ach.enabled is None


def test_a_new_gain_scales_the_command_and_keeps_the_filter_state(cfg):
    """K is in the numerator only: after retune(K') the filter output is exactly K'/K times what it would be."""
    s = replace(ach_settings(cfg, "lagged-roll", on_s=0.0), travel_limit_ft=99.0, rate_limit_ft_s=999.0)
    a, b = LaggedFeedbackACH(s, DT), LaggedFeedbackACH(s, DT)
    for k in range(300):
        m = {"t_s": k * DT, s.measurement: 0.05 * np.sin(1.3 * k * DT)}
        a.step(DT, m), b.step(DT, m)
    ControllerParameters(b, None).set("ACH_K", 2.0 * s.k_ft_per_rad)
    m = {"t_s": 3.0, s.measurement: 0.05 * np.sin(1.3 * 3.0)}
    ya, yb = a.filter.output(m[s.measurement]), b.filter.output(m[s.measurement])
    assert abs(ya) > 1e-3
    assert yb == pytest.approx(2.0 * ya, rel=1e-9)


def test_engaging_by_hand_in_a_closed_loop_run_kills_the_lco(cfg):
    """ACH_ENABLE = 1 at 20 s (the ACH's own on-time is never): the settled yaw LCO (about 4 deg at 78 kt on
    the calibrated model) falls >= 80 % within 30 s."""
    ach = ach_settings(cfg, "lagged-roll", on_s=1e6)
    calls = []

    def station(t_s, parameters):
        calls.append(t_s)
        if abs(t_s - 20.0) < 1e-9:
            assert parameters.set("ACH_ENABLE", 1) == (0.0, 1.0)

    r = simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(78.0)), 50.0, ControllerSet(ach=ach),
                             perturb={"psi_rad": np.radians(8.0)}, on_control_step=station)
    assert len(calls) == round(50.0 / DT) + 1
    psi = r.output("psi_rad")
    before = 0.5 * np.ptp(psi[(r.t_s >= 10) & (r.t_s < 20)])
    after = 0.5 * np.ptp(psi[(r.t_s >= 40) & (r.t_s < 50)])
    a1, a2 = (0.5 * np.ptp(psi[(r.t_s >= t0) & (r.t_s < t0 + 5)]) for t0 in (10, 15))
    assert np.degrees(before) > 2.0 and abs(a2 / a1 - 1) < 0.1, (np.degrees(a1), np.degrees(a2))  # a settled LCO
    assert after <= 0.2 * before, (np.degrees(before), np.degrees(after))
    assert np.all(r.signal("ach_y_cmd_ft")[r.t_s < 20.0] == 0.0)
