"""The tunnel's LCO amplitude as a nonlinear calibration target (the revised split's ``lco_80kt_deg``): parsed into
two targets with the split's aims, measured by a tunnel run inside the fit; a run that tumbles has no amplitude and
costs the missing-target penalty."""

import math

import numpy as np

from conex_jsb.analysis.calibrate import (MISSING_PENALTY, lco_amplitudes_deg, measure, parse_targets, residuals,
                                          split_targets_tree)
from conex_jsb.config import load_config

MODEL_SCALE = {"aero.unsteady_yaw.time_base": "model-scale"}


def test_an_lco_split_entry_is_two_targets_with_the_split_aims_and_a_held_out_one_is_skipped():
    tree = {"targets": {"lco_80kt_deg": {"psi": 20, "phi": 15, "aim_fraction": 0.35}},
            "held_out": {"lco_100kt_deg": {"psi": 27, "phi": 20, "aim_fraction": 0.35, "why": "second speed"}}}
    ts = parse_targets(split_targets_tree(tree))
    got = {t.name: (t.value, t.tolerance, t.mode, t.airspeed_kt, t.part) for t in ts.targets}
    assert got == {"lco_80kt_psi_deg": (20.0, 7.0, "lco", 80.0, "psi"),
                   "lco_80kt_phi_deg": (15.0, 5.25, "lco", 80.0, "phi")}
    assert list(ts.skipped) == ["lco_100kt_deg"]


def test_a_tumbling_run_costs_the_penalty_and_the_bounded_law_gives_a_cycle():
    """Model-scale seconds, linear law: the 80 kt run tumbles (measured 18.7 s), so the target has no value; the
    saturated law at half the static curve's peak keeps a finite cycle there (measured psi 15.7, phi 11.8 deg)."""
    targets = parse_targets(split_targets_tree(
        {"targets": {"lco_80kt_deg": {"psi": 20, "phi": 15, "aim_fraction": 0.35}}})).targets
    values = measure(load_config("conex-2k", overrides=MODEL_SCALE), targets)
    assert all(math.isnan(v) for v in values.values())
    np.testing.assert_array_equal(residuals(values, targets), [MISSING_PENALTY, MISSING_PENALTY])
    bounded = load_config("conex-2k", overrides={**MODEL_SCALE, "aero.unsteady_yaw.law": "saturated",
                                                 "aero.unsteady_yaw.increment_max_fraction": 0.5})
    amp = lco_amplitudes_deg(bounded, [80.0])[80.0]
    assert 5.0 < amp["phi"] < amp["psi"] < 90.0
