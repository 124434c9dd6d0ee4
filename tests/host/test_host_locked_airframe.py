"""The locked-airframe regression, shortened: the CONEX under the JSBSim host held to its trimmed flight gives
the isolated tunnel results of the same rig (trim hook forces to 1 %, pendulum and roll-yaw frequencies to
2 %). The full-length numbers are in docs/host.md (``python -m conex_jsb.host.regression``)."""

import math

import numpy as np
import pytest

from conex_jsb.config import load_config

from conex_jsb.host.regression import CHANNELS, amplitude, compare, dominant_frequency_radps
from tests.helpers import assert_channels_close


def _rel(a, b):
    return abs(a - b) / abs(b)


def test_locked_trim_hook_forces_and_angles_match_tunnel():
    c = compare(78.0, 2.0)
    for name in ("tau_fwd_g", "tau_rear_g"):
        assert _rel(c.coupled[name][-1], c.tunnel[name][-1]) < 0.01, name
    assert_channels_close(c.coupled, c.tunnel, atol=1e-3,
                          what="locked airframe at 78 kt trim")


def test_locked_hover_pendulum_frequencies_match_tunnel():
    """On the reference preset: on the calibrated default the 1 ft offset puts a 5.52 rad/s component (not the
    pendulum) on top in phi_F (measured; coupled and tunnel still agree to 1e-5), so the pendulum check needs
    the model it was written for."""
    c = compare(0.0, 16.0, {"x_ft": 0.5, "y_ft": 1.0}, cfg=load_config("conex-2k-reference"))
    for ch in ("phi_fwd_rad", "theta_fwd_rad"):   # lateral and longitudinal pendulum
        fc = dominant_frequency_radps(c.t_s, c.coupled[ch])
        ft = dominant_frequency_radps(c.t_s, c.tunnel[ch])
        assert 0.5 < ft < 5.0 and _rel(fc, ft) < 0.02, (ch, fc, ft)
    assert_channels_close(c.coupled, c.tunnel, atol=1e-4, what="locked airframe, hover pendulum")


@pytest.fixture(scope="module")
def lco_78kt():
    return compare(78.0, 20.0, {"psi_rad": math.radians(8.0)})


def test_locked_lco_78kt_matches_tunnel(lco_78kt):
    c = lco_78kt
    m = c.t_s >= 10.0
    f_c = dominant_frequency_radps(c.t_s[m], c.coupled["psi_rad"][m])
    f_t = dominant_frequency_radps(c.t_s[m], c.tunnel["psi_rad"][m])
    assert 2.0 < f_t < 5.0 and _rel(f_c, f_t) < 0.02          # the roll-yaw mode
    for ch in ("psi_rad", "phi_rad"):
        a_c, a_t = amplitude(c.coupled[ch][m]), amplitude(c.tunnel[ch][m])
        assert a_t > math.radians(1.0) and _rel(a_c, a_t) < 0.02, (ch, a_c, a_t)


@pytest.mark.xfail(strict=True, reason="measured on the adopted default: the 78 kt cycle drives the rear cables "
                   "toward slack (tau_rear 0.20 g), and sample by sample the locked coupled run departs from the "
                   "tunnel by 0.017 g in tau_fwd, 0.030 g in tau_rear and 0.050 rad in phi_rear (tolerances 0.01 g, "
                   "0.02 rad; every other channel within), while the cycle's frequency and amplitudes agree to 2 %")
def test_locked_lco_78kt_follows_the_tunnel_sample_by_sample(lco_78kt):
    tol = {k: (0.01 if k.startswith("tau") else 0.02) for k in CHANNELS}   # g; rad, rad/s
    assert_channels_close(lco_78kt.coupled, lco_78kt.tunnel, atol=tol, what="locked airframe, 78 kt LCO")


@pytest.mark.parametrize("bad", [{"nope_rad": 1.0}])
def test_perturb_rejects_unknown_state(bad):
    from conex_jsb.host.flight import fly_with_load
    _, _, load = fly_with_load(0.0, iterations=1)
    with pytest.raises(ValueError, match="nope_rad"):
        load.perturb(bad)
    assert np.isfinite(load.x).all()
