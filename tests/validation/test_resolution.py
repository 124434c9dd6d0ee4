"""The instruments' resolution (presets/validation.toml ``instrument_resolution_<kind>_<unit>``): a record with
no noise at all, a simulator's own, is reproduced by the replay to its numerical residue; the statistical tests,
scaled by the residual itself, find anything above that residue "significant", however small. An effect that
changes no channel by as much as its instrument resolves is not added, and a residual line smaller than that is
not reported. The flight is flown once (JSBSim, the CH-47 at 60 kt, the load released swinging, no noise), its
roll read with a constant error a fifth of the roll instrument's resolution (:data:`SUB_RESOLUTION_BIAS_DEG`)."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.effects.instruments import resolution
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import NO_EFFECT, build_report
from conex_jsb.validation.synthetic import flight_run

RESOLUTION_KEYS = ("angle_deg", "angular_rate_dps", "force_ratio_g", "force_lb", "length_ft", "velocity_fps")
SUB_RESOLUTION_BIAS_DEG = 0.002     # the roll error: a fifth of presets/validation.toml's 0.01 deg


def _roll_reads_high(t, ch):
    return {"phi": ch["phi"] + np.radians(SUB_RESOLUTION_BIAS_DEG)}


@pytest.fixture(scope="module")
def exact(tmp_path_factory):
    path = flight_run(tmp_path_factory.mktemp("res") / "exact.csv", duration_s=20.0, start_s=3.0,
                      noise_scale=0.0, aircraft_noise_scale=0.0, sensor=_roll_reads_high)
    return prepare(path)


def _attribute(run, cfg):
    return attribute(run.t_s, run.channels, cfg, Settings.from_config(cfg), instruments=run.instruments,
                     hook_stations_b_ft=run.hook_stations_b_ft)


def test_resolution_is_read_per_quantity_kind_in_internal_units():
    cfg = load_config()
    assert resolution(cfg, "phi") == pytest.approx(np.radians(0.01), rel=1e-15)
    assert resolution(cfg, "r") == pytest.approx(np.radians(0.01), rel=1e-15)
    assert resolution(cfg, "tau_fwd") == 1e-4 and resolution(cfg, "T3") == 0.1 and resolution(cfg, "z") == 0.001


def test_a_noise_free_flight_adds_nothing_below_the_instruments_resolution(exact):
    """The roll error is below what the roll instrument resolves: it is found, and refused for that reason."""
    att = _attribute(exact, exact.cfg)
    reasons = [f.reason for st in att.steps for f in st.candidates]
    print("\nreasons:", sorted({r.split(":")[0].split(" (")[0] for r in reasons}))
    assert [a.effect.name for a in att.applied] == []
    assert any(f.name == "sensor_bias[phi]" and f.reason.startswith("below the instruments' resolution")
               for st in att.steps for f in st.candidates)
    rep = build_report(exact, att)
    assert rep["verdict"].startswith(NO_EFFECT), rep["verdict"]
    assert "unexplained periodic residual" not in rep["verdict"]


def test_without_the_resolution_the_numerical_residue_is_taken_for_an_effect(exact):
    """The same record with every resolution 0 (what the search did before): the roll error, a fifth of what the
    instrument resolves, is added as an effect. The search adds an effect if and only if its first step does
    (each later step only adds to it), so it stops after that step."""
    cfg = exact.cfg.replace({**{f"validation.instrument_resolution_{k}": 0.0 for k in RESOLUTION_KEYS},
                             "validation.max_effects_count": 1})
    att = _attribute(exact, cfg)
    print("\nadded:", [(a.effect.name, a.values) for a in att.applied])
    assert [a.effect.name for a in att.applied] == ["sensor_bias[phi]"]
    assert np.degrees(att.applied[0].values[0]) == pytest.approx(SUB_RESOLUTION_BIAS_DEG, rel=0.1)
