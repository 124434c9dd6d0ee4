"""The tunnel's LCO amplitude as a nonlinear calibration target (the revised split's ``lco_80kt_deg``): parsed into
two targets with the split's aims, measured by a tunnel run inside the fit; a run that tumbles has no amplitude and
costs the missing-target penalty."""

import json
import math

import numpy as np
import pytest

from conex_jsb.analysis.calibrate import (MISSING_PENALTY, _overrides, lco_amplitudes_deg, load_targets, measure,
                                          parse_targets, read_spec, residuals, split_targets_tree)
from conex_jsb.config import load_config
from helpers import ROOT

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
    """The default (model-scale seconds) with the linear law: the 80 kt run tumbles (measured 26.2 s), so the target
    has no value; the saturated law at half the static curve's peak keeps a finite cycle there (measured psi 12.8,
    phi 11.0 deg)."""
    targets = parse_targets(split_targets_tree(
        {"targets": {"lco_80kt_deg": {"psi": 20, "phi": 15, "aim_fraction": 0.35}}})).targets
    values = measure(load_config("conex-2k", overrides={**MODEL_SCALE, "aero.unsteady_yaw.law": "linear"}), targets)
    assert all(math.isnan(v) for v in values.values())
    np.testing.assert_array_equal(residuals(values, targets), [MISSING_PENALTY, MISSING_PENALTY])
    bounded = load_config("conex-2k", overrides={**MODEL_SCALE, "aero.unsteady_yaw.law": "saturated",
                                                 "aero.unsteady_yaw.increment_max_fraction": 0.5})
    amp = lco_amplitudes_deg(bounded, [80.0])[80.0]
    assert 5.0 < amp["phi"] < amp["psi"] < 90.0


@pytest.mark.parametrize("result, spec, config", [
    ("calibration-revised-model-scale.json", "calibration-revised.toml", "unsteady-yaw-model-scale-seconds.toml"),
    ("calibration-revised-full-scale.json", "calibration-revised.toml", "unsteady-yaw-full-scale-linear.toml"),
    ("calibration-revised-physical.json", "calibration-revised-physical.toml", "unsteady-yaw-model-scale-seconds.toml"),
    ("calibration.json", "calibration.toml", None)])
def test_the_joint_fits_in_the_docs_are_what_their_spec_gives(result, spec, config):
    """docs/calibration.md's joint fits: their spec's start, fixed choices and fitted values give the targets' values
    the JSON reports (one evaluation, with its tunnel run where the spec has the LCO target: the shipped numbers come
    from the command, not by hand). The full-scale fit ran on the default of its day, whose yaw model the config file
    gives back; the first calibration starts from the reference preset, which keeps it."""
    spec = read_spec(ROOT / "configs" / spec)
    doc = json.loads((ROOT / "docs" / result).read_text())
    cfg = load_config(spec.load, None if config is None else ROOT / "configs" / config, overrides=spec.fixed)
    keys = list(doc["parameters"])
    cfg = cfg.replace(_overrides(cfg, keys, [doc["parameters"][k]["fitted"] for k in keys]))
    targets = load_targets(*spec.targets).targets
    assert [t.name for t in targets] == [r["target"] for r in doc["targets"]]
    values = measure(cfg, targets)
    for row in doc["targets"]:
        assert values[row["target"]] == pytest.approx(row["after"], rel=1e-6, abs=1e-9), row["target"]
