"""Controller blocks: frequency response vs the continuous transfer function, limits, anti-windup,
switching without jumps, and settings errors that name key, value and range."""

from dataclasses import replace

import numpy as np
import pytest

from conex_jsb.config import ConfigError, load_config
from conex_jsb.control.ach import AchSettings, LaggedFeedbackACH, ach_settings, ach_tf
from conex_jsb.control.cable_length import CableLengthController, CableLengthSettings, cable_length_settings, cable_length_tf

DT = 0.01          # the default loop step (cfg.sim.dt_s)
NYQUIST = np.pi / DT


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def _unlimited_ach(cfg, kind="lagged-roll"):
    return replace(ach_settings(cfg, kind, on_s=0.0), travel_limit_ft=99.0, rate_limit_ft_s=999.0)


def _fit_sine(t, y, w):
    """Complex amplitude of the e^{jwt} part of y (least squares on sin, cos and a constant)."""
    a = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c = np.linalg.lstsq(a, y, rcond=None)[0]
    return c[0] + 1j * c[1]


def _settle_s(w):
    return 120.0 if w < 2.0 else 60.0   # the wash-out / low-pass poles (0.1 rad/s) must have died out


@pytest.mark.parametrize("w", [0.3, 1.3, 3.35, 4.4, 12.0, 40.0, 150.0, 0.9 * NYQUIST])
def test_ach_frequency_response_matches_eq6(cfg, w):
    """The discrete block driven by a sine follows -C(jw) (negative feedback) up to half the loop rate."""
    s = _unlimited_ach(cfg)
    block = LaggedFeedbackACH(s, DT)
    settle = _settle_s(w)
    periods = max(4, int(np.ceil(10.0 * w / (2 * np.pi))))
    n = int(round((settle + periods * 2 * np.pi / w) / DT))
    t = np.arange(n) * DT
    y = np.array([block.step(DT, {"t_s": ti, s.measurement: np.sin(w * ti)}) for ti in t])
    keep = t >= settle
    got = _fit_sine(t[keep], y[keep], w)
    want = -complex(ach_tf(s)(1j * w))
    peak = np.max(np.abs(ach_tf(s)(1j * np.logspace(-1, 2, 400))))
    assert abs(got - want) <= 0.02 * abs(want) + 1e-3 * peak, (
        f"w = {w:.3g} rad/s: block {got:.5g}, eq. (6) {want:.5g} (|dev| {abs(got - want):.3g})")


@pytest.mark.parametrize("w", [0.05, 0.3, 2.0, 20.0, 0.9 * NYQUIST])
def test_cable_length_frequency_response_matches_fig22(cfg, w):
    """Length change per lb of force difference follows -(KP + KI/s)/(tau s + 1)."""
    s = replace(cable_length_settings(cfg, on_s=0.0), min_length_ft=1.0, max_length_ft=100.0,
                length_rate_limit_ft_s=1e3)
    weight = cfg.load.weight_lb
    block = CableLengthController(s, DT, weight)
    amp_lb = 100.0
    settle = 150.0 if w < 1 else 90.0
    periods = max(3, int(np.ceil(10.0 * w / (2 * np.pi))))
    n = int(round((settle + periods * 2 * np.pi / w) / DT))
    t = np.arange(n) * DT
    length = np.array([block.step(DT, {"t_s": ti, "tau_fwd_g": 0.5 + amp_lb * np.sin(w * ti) / weight,
                                       "tau_rear_g": 0.5}) for ti in t])
    keep = t >= settle
    got = _fit_sine(t[keep], length[keep] - s.reference_length_ft, w) / amp_lb
    want = -complex(cable_length_tf(s)(1j * w))
    scale = abs(cable_length_tf(s)(0.05j))      # the gain at the bottom of the tested band
    assert abs(got - want) <= 0.02 * abs(want) + 1e-3 * scale, f"w = {w:.3g}: block {got:.5g}, Fig. 22 {want:.5g}"


def test_ach_limits_hold_under_a_large_disturbance(cfg):
    s = ach_settings(cfg, on_s=0.0)
    block = LaggedFeedbackACH(s, DT)
    t = np.arange(0, 40, DT)
    meas = np.where(t < 20, 1.0 * np.sin(4.0 * t), 0.0)       # 57 deg of roll at the LCO frequency, then calm
    y = np.array([block.step(DT, {"t_s": ti, "phi_rad": m}) for ti, m in zip(t, meas)])
    assert np.max(np.abs(y)) <= s.travel_limit_ft + 1e-12
    assert np.max(np.abs(np.diff(y))) <= s.rate_limit_ft_s * DT + 1e-12
    assert np.max(np.abs(y[t < 20])) > 0.99 * s.travel_limit_ft          # it did hit the limit
    # no lock-up at the limit: once the disturbance is gone the command returns toward zero
    assert np.max(np.abs(y[t > 32])) < 0.1 * s.travel_limit_ft


def test_cable_length_range_rate_and_anti_windup(cfg):
    s = cable_length_settings(cfg, on_s=0.0)
    w = cfg.load.weight_lb
    block = CableLengthController(s, DT, w)
    t = np.arange(0, 200, DT)
    diff_lb = np.where(t < 120, 5000.0, -600.0)     # far beyond what the range can absorb, then reversed
    length = np.array([block.step(DT, {"t_s": ti, "tau_fwd_g": 1.0 + d / w, "tau_rear_g": 1.0})
                       for ti, d in zip(t, diff_lb)])
    assert np.all(length >= s.min_length_ft - 1e-12) and np.all(length <= s.max_length_ft + 1e-12)
    assert np.max(np.abs(np.diff(length))) <= s.length_rate_limit_ft_s * DT + 1e-12
    assert length[t < 120][-1] == pytest.approx(s.min_length_ft)
    # with the integral held at the limit, the reversed error brings the length off the stop promptly:
    # the filtered error changes sign after ~tau ln(5600/600) = 22 s; an unclamped integral
    # (KI * 5000 lb * 120 s = 300 ft) would hold the length on the stop for many minutes
    left = t[(t > 120) & (length > s.min_length_ft + 0.05)]
    assert left.size and left[0] - 120.0 < 35.0, f"left the stop after {left[0] - 120 if left.size else 'never'} s"


def test_switching_on_and_off_never_jumps_more_than_the_rate_limit(cfg):
    s = ach_settings(cfg, on_s=5.0, off_s=12.0)
    block = LaggedFeedbackACH(s, DT)
    t = np.arange(0, 20, DT)
    y = np.array([block.step(DT, {"t_s": ti, "phi_rad": 0.3 + 0.2 * np.sin(4.2 * ti)}) for ti in t])
    assert np.all(y[t < 5.0 - 1e-9] == 0.0)
    assert np.max(np.abs(np.diff(y))) <= s.rate_limit_ft_s * DT + 1e-12
    assert np.max(np.abs(y[(t > 5) & (t < 12)])) > 0.1                 # it acted while on
    assert np.max(np.abs(y[t > 14])) == 0.0                             # and came back to zero when off
    c = cable_length_settings(cfg, on_s=5.0, off_s=30.0)
    clc = CableLengthController(c, DT, cfg.load.weight_lb)
    t = np.arange(0, 60, DT)
    length = np.array([clc.step(DT, {"t_s": ti, "tau_fwd_g": 1.2, "tau_rear_g": 0.1}) for ti in t])
    assert np.max(np.abs(np.diff(length))) <= c.length_rate_limit_ft_s * DT + 1e-12
    assert length[t < 5 - 1e-9].max() == c.reference_length_ft and length[-1] == c.reference_length_ft


@pytest.mark.parametrize("field, value, expect", [
    ("zeta", 0.0, "'controllers.ach_lagged_roll.zeta' = 0.0 is out of range; allowed: (0, 10]"),
    ("omega_rad_s", -1.0, "'controllers.ach_lagged_roll.omega_rad_s' = -1.0 is out of range"),
    ("travel_limit_ft", 0.0, "'controllers.ach_lagged_roll.travel_limit_ft' = 0.0 is out of range; allowed: (0, 100]"),
    ("measurement", "psi_deg", "'controllers.ach_lagged_roll.measurement' = 'psi_deg' is not an angle output"),
])
def test_ach_settings_errors_name_field_value_range(cfg, field, value, expect):
    with pytest.raises(ConfigError, match=None) as err:
        replace(ach_settings(cfg), **{field: value})
    assert expect in str(err.value)


def test_config_errors_for_controller_sections(cfg):
    bad = cfg.replace({"controllers.cable_length.min_length_ft": 17.0})
    with pytest.raises(ConfigError) as err:
        cable_length_settings(bad)
    assert "'controllers.cable_length.max_length_ft' = 16.0 is out of range; allowed: (17, 1000]" in str(err.value)
    with pytest.raises(ConfigError) as err:
        ach_settings(cfg, "lagged-pitch")
    assert "'lagged-pitch'" in str(err.value) and "lagged-roll, cable-angle" in str(err.value)
    with pytest.raises(ConfigError) as err:
        ach_settings(cfg, on_s=5.0, off_s=2.0)
    assert "'controllers.ach_lagged_roll.off_s' = 2.0 must be later than on_s = 5.0; allowed: (5, inf)" in str(err.value)
    with pytest.raises(ValueError, match="dt_s = 0"):
        LaggedFeedbackACH(ach_settings(cfg), 0.0)


@pytest.mark.parametrize("kind", ["lagged-roll", "cable-angle"])
def test_washout_comes_from_the_configuration(kind):
    """The wash-out pole of eq. (6) is the configuration's: a changed value reaches the block's filter."""
    section = {"lagged-roll": "ach_lagged_roll", "cable-angle": "ach_cable_angle"}[kind]
    cfg = load_config("conex-2k", overrides={f"controllers.{section}.washout_rad_s": 0.37})
    block = LaggedFeedbackACH(ach_settings(cfg, kind, on_s=0.0), DT)
    poles = np.roots(np.asarray(block.filter.tf_c.den[0][0], float))
    assert np.min(np.abs(poles + 0.37)) < 1e-9, f"poles {poles}: none at the configured wash-out -0.37 rad/s"
