"""The effect library's interface: names with units, bounds, absent = no change, errors on bad values."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.effects import Applied, all_effects, apply_model_effects, apply_sensors, library
from conex_jsb.load.model import kernel_params

ALL_CHANNELS = {q: None for q in ("phi", "psi", "tau_fwd", "y_cmd")}


def test_every_effect_has_named_bounded_parameters():
    for e in all_effects():
        assert e.name and e.description and e.place in ("model", "input", "sensor")
        assert e.n_params == 1
        for p in e.parameters:
            assert p.lower < p.upper and p.lower <= p.absent <= p.upper
            assert "_" in p.name, f"{e.name}: parameter '{p.name}' carries no unit/kind suffix"


@pytest.mark.parametrize("declared", [{"cable.model": "table", "aero.model": "static"},
                                      {"cable.model": "linear", "aero.model": "unsteady"}])
def test_absent_changes_nothing(declared):
    cfg = load_config("conex-2k", overrides=declared)
    ref = kernel_params(cfg)
    for e in library(cfg, ALL_CHANNELS):
        if e.switch and e.name != "unsteady_yaw" and e.name != "cable_hysteresis":
            continue   # switching a cable law is a change by construction
        a = [Applied(e, tuple(e.absent_values()))]
        got = kernel_params(apply_model_effects(cfg, a))
        for f in ref._fields:
            x, y = getattr(ref, f), getattr(got, f)
            if hasattr(x, "_fields"):
                for g in x._fields:
                    xv, yv = np.asarray(getattr(x, g), float), np.asarray(getattr(y, g), float)
                    if e.name == "cable_hysteresis" and g in ("kind", "half_width"):  # width unused by table cables
                        continue
                    if e.name == "unsteady_yaw" and g in ("unsteady", "a2_s2_per_deg", "a1_s_per_deg"):
                        continue   # checked below through the transfer function itself
                    assert np.allclose(xv, yv), f"{e.name} at absent changed {f}.{g}"
            else:
                assert np.allclose(np.asarray(x, float), np.asarray(y, float)), f"{e.name} at absent changed {f}"
        if e.name == "unsteady_yaw":
            from conex_jsb.load.aero import yaw_transfer_function
            om = np.logspace(-1, 1.5, 20)
            h = yaw_transfer_function(100.0, got.aero, om)
            assert np.allclose(h, cfg.aero.unsteady_yaw.a0_per_deg, rtol=1e-9), "gain 0 is not the static slope"
        t = np.linspace(0, 1, 11)
        out = apply_sensors(t, {"phi": np.sin(t)}, a)
        assert np.allclose(out["phi"], np.sin(t))


def test_each_effect_moves_the_model_away_from_absent():
    cfg = load_config("conex-2k", overrides={"cable.model": "table", "aero.model": "static"})
    ref = kernel_params(cfg)
    for e in library(cfg, ALL_CHANNELS):
        p = e.parameters[0]
        v = p.absent + 5 * p.typical if p.absent + 5 * p.typical <= p.upper else p.absent - 5 * p.typical
        a = [Applied(e, (v,))]
        if e.place == "model":
            new = apply_model_effects(cfg, a)
            assert new.to_dict() != cfg.to_dict(), f"{e.name} = {v} changed no configuration value"
        elif e.place == "sensor":
            t = np.linspace(0, 1, 11)
            out = apply_sensors(t, {q: np.sin(3 * t) + 1 for q in ALL_CHANNELS}, a)
            assert any(not np.allclose(out[q], np.sin(3 * t) + 1) for q in out), e.name


def test_out_of_bounds_value_is_an_error():
    e = next(e for e in all_effects() if e.name == "rear_hook_height")
    cfg = load_config("conex-2k")
    with pytest.raises(ValueError, match=r"rear_hook_raise_offset_ft.*out of bounds"):
        e.overrides(cfg, [99.0])


def test_unsteady_gain_one_reproduces_the_papers_coefficients():
    cfg = load_config("conex-2k", overrides={"aero.model": "static"})
    e = next(e for e in all_effects() if e.name == "unsteady_yaw")
    new = apply_model_effects(cfg, [Applied(e, (1.0,))])
    paper = load_config("conex-2k", overrides={"aero.model": "unsteady"})
    assert new.aero.model == "unsteady"
    assert new.aero.unsteady_yaw.a2_s2_per_deg == pytest.approx(paper.aero.unsteady_yaw.a2_s2_per_deg, rel=1e-12)
    assert new.aero.unsteady_yaw.a1_s_per_deg == pytest.approx(paper.aero.unsteady_yaw.a1_s_per_deg, rel=1e-12)
