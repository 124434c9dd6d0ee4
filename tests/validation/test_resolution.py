"""The instruments' resolution (presets/validation.toml ``instrument_resolution_<kind>_<unit>``): a record with
no noise at all, a simulator's own, is reproduced by the replay to its numerical residue (1e-6 deg/s, 1e-4 lb);
the statistical tests, scaled by the residual itself, find that residue "significant". An effect that changes
no channel by as much as its instrument resolves is not added, and a residual line smaller than that is not
reported. The flight is flown once (JSBSim, the CH-47 at 60 kt, the load released swinging, no noise)."""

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


@pytest.fixture(scope="module")
def exact(tmp_path_factory):
    path = flight_run(tmp_path_factory.mktemp("res") / "exact.csv", duration_s=20.0, start_s=3.0,
                      noise_scale=0.0, aircraft_noise_scale=0.0)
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
    att = _attribute(exact, exact.cfg)
    reasons = [f.reason for st in att.steps for f in st.candidates]
    print("\nreasons:", sorted({r.split(":")[0].split(" (")[0] for r in reasons}))
    assert [a.effect.name for a in att.applied] == []
    assert any(r.startswith("below the instruments' resolution") for r in reasons)
    rep = build_report(exact, att)
    assert rep["verdict"].startswith(NO_EFFECT), rep["verdict"]
    assert "unexplained periodic residual" not in rep["verdict"]


def test_without_the_resolution_the_numerical_residue_is_taken_for_an_effect(exact):
    """The same record with every resolution 0 (what the search did before): a sensor effect of the replay's
    numerical residue is added. The search adds an effect if and only if its first step does (each later step
    only adds to it), so it stops after that step."""
    cfg = exact.cfg.replace({**{f"validation.instrument_resolution_{k}": 0.0 for k in RESOLUTION_KEYS},
                             "validation.max_effects_count": 1})
    att = _attribute(exact, cfg)
    print("\nadded:", [(a.effect.name, a.values) for a in att.applied])
    assert att.applied
