"""The two rulings of docs/model.md on the unsteady yaw moment as model options, in closed form: Table 1's time base
(model-scale seconds = V_ref times sqrt(N)) and the bounded large-amplitude law (the filter driven by the static
curve's shape, the increment saturated at dCn_max): equal to eqs. (4)-(5) to first order, bounded, never larger
than the static curve's range; ``config show --json`` names them with their parameters."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conex_jsb.config import ConfigError, load_config
from conex_jsb.load.aero import box_aero_one, unsteady_increment, yaw_transfer_function
from conex_jsb.load.model import kernel_params
from conex_jsb.units import DEG_PER_RAD, kt_to_fps
from helpers import ROOT

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
BOUNDED = {"aero.unsteady_yaw.law": "saturated", "aero.unsteady_yaw.filter_input": "static-shape"}
V_FPS = kt_to_fps(80.0)


def _cn(ap, beta_rad, x1_deg, x2_dps):
    """(x1_dot, x2_dot, Cn) of the box at sideslip ``beta_rad`` with the filter states given (kernel)."""
    v_air = np.array([V_FPS * math.cos(beta_rad), V_FPS * math.sin(beta_rad), 0.0])
    return box_aero_one(v_air, V_FPS, x1_deg, x2_dps, ap, np.zeros(3), np.zeros(3), np.zeros(3))


def _static_cn(ap, beta_rad):
    return _cn(ap._replace(unsteady=0.0), beta_rad, 0.0, 0.0)[2]


def test_saturated_increment_is_the_linear_one_to_first_order_odd_and_bounded():
    dcn_max = 0.05
    for x in (1e-6, 1e-4, 1e-3):
        assert unsteady_increment(x, dcn_max) == pytest.approx(x, rel=(x / dcn_max) ** 2 / 3 + 1e-15)
        assert unsteady_increment(-x, dcn_max) == -unsteady_increment(x, dcn_max)
    for x in (0.1, 1.0, 1e6):
        assert abs(unsteady_increment(x, dcn_max)) <= dcn_max
    assert unsteady_increment(0.3, 0.0) == 0.3                       # law "linear": eqs. 4-5 unchanged


def test_bounded_law_equals_eqs_4_5_to_first_order_in_the_kernel():
    """Small sideslip and filter states: the bounded law's yaw moment and filter rates are the linear law's to
    O(delta^3)."""
    lin = kernel_params(load_config("conex-2k"))
    bnd = kernel_params(load_config("conex-2k", overrides=BOUNDED))
    rel = []
    for eps in (1e-3, 1e-4):
        beta, x1, x2 = eps, -0.7 * eps * DEG_PER_RAD, 2.0 * eps * DEG_PER_RAD
        a, b = _cn(lin.aero, beta, x1, x2), _cn(bnd.aero, beta, x1, x2)
        d_lin, d_bnd = a[2] - _static_cn(lin.aero, beta), b[2] - _static_cn(bnd.aero, beta)
        assert b[0] == a[0]
        rel.append(max(abs(d_bnd / d_lin - 1.0), abs(b[1] / a[1] - 1.0)))
    # the relative difference is O(delta^2): small, and 100 times smaller for a 10 times smaller delta
    assert rel[0] < 1e-3 and rel[1] < rel[0] / 50.0, rel


def test_bounded_law_never_exceeds_the_static_curve_range():
    """Whatever the sideslip and filter states, the increment stays below dCn_max <= a0/2 (the static curve's peak),
    and the static-shape input stays within sin(2 beta)/2 rad (28.6 deg)."""
    cfg = load_config("conex-2k", overrides={**BOUNDED, "aero.unsteady_yaw.increment_max_fraction": 1.0})
    ap = kernel_params(cfg).aero
    peak = 0.5 * cfg.aero.unsteady_yaw.a0_per_deg * DEG_PER_RAD
    assert ap.increment_max == pytest.approx(peak)
    rng = np.random.default_rng(3)
    for beta, x1, x2 in zip(rng.uniform(-math.pi / 2, math.pi / 2, 200), rng.normal(0, 1e3, 200),
                            rng.normal(0, 1e4, 200)):
        x1d, x2d, cn = _cn(ap, beta, x1, x2)
        assert abs(cn - _static_cn(ap, beta)) <= peak * (1 + 1e-12)
    # the filter driven by the static shape: its input is at most 90 / pi deg (at beta = 45 deg)
    x2d_45 = _cn(ap, math.pi / 4, 0.0, 0.0)[1]
    x2d_80 = _cn(ap, math.radians(80.0), 0.0, 0.0)[1]
    assert abs(x2d_80) < abs(x2d_45)
    assert x2d_45 * ap.b2_s2 * (ap.v_ref_fps / V_FPS) ** 2 == pytest.approx(90.0 / math.pi)
    # the linear law has no such bound
    lin = kernel_params(load_config("conex-2k", overrides={"aero.unsteady_yaw.law": "linear"})).aero
    assert abs(_cn(lin, 0.3, -1e3, 0.0)[2] - _static_cn(lin, 0.3)) > 10 * peak


def test_model_scale_time_base_is_v_ref_times_sqrt_n():
    full = load_config("conex-2k", overrides={"aero.unsteady_yaw.time_base": "full-scale"})
    model = load_config("conex-2k", overrides={"aero.unsteady_yaw.time_base": "model-scale"})
    n = model.aero.unsteady_yaw.model_scale_n
    assert n == 11.0
    assert kernel_params(model).aero.v_ref_fps == pytest.approx(kernel_params(full).aero.v_ref_fps * math.sqrt(n))
    w = np.linspace(0.5, 8.0, 7)
    for v_kt in (60.0, 91.0):      # the model-scale filter at V is the full-scale one at V / sqrt(N)
        np.testing.assert_allclose(yaw_transfer_function(kt_to_fps(v_kt), kernel_params(model).aero, w),
                                   yaw_transfer_function(kt_to_fps(v_kt / math.sqrt(n)), kernel_params(full).aero, w),
                                   rtol=1e-12)
    hyp = load_config("conex-2k", config_file=ROOT / "configs" / "unsteady-yaw-model-scale-seconds.toml")
    assert hyp.aero.unsteady_yaw.time_base == "model-scale" and hyp.aero.unsteady_yaw.v_ref_kt == 60.0


def test_config_show_names_the_laws_and_their_parameters(tmp_path):
    f = tmp_path / "bounded.toml"
    f.write_text('[aero.unsteady_yaw]\ntime_base = "model-scale"\nlaw = "saturated"\n'
                 'filter_input = "static-shape"\nincrement_max_fraction = 0.3\n')
    res = subprocess.run([CLI, "config", "show", "--json", "--config", f], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    uy = json.loads(res.stdout)["aero"]["unsteady_yaw"]
    assert {k: uy[k] for k in ("time_base", "model_scale_n", "law", "filter_input", "increment_max_fraction")} == \
        {"time_base": "model-scale", "model_scale_n": 11.0, "law": "saturated", "filter_input": "static-shape",
         "increment_max_fraction": 0.3}


@pytest.mark.parametrize("key, value", [("aero.unsteady_yaw.increment_max_fraction", 1.5),
                                        ("aero.unsteady_yaw.increment_max_fraction", 0.0),
                                        ("aero.unsteady_yaw.law", "clipped"),
                                        ("aero.unsteady_yaw.time_base", "tunnel")])
def test_bad_law_options_name_the_field(key, value):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config("conex-2k", overrides={key: value})
