"""Beyond the library on flight-test data: an effect nobody put in the library, on a host flight whose measured
hook motion drives the replay, is proposed as a force or moment term on the load (regressor and axis, fitted,
error before and after); a clean flight proposes nothing.

The truth: the CH-47 flown by ``conex-jsb fly``, the load then re-flown under the flight's hooks with the extra
load by the generator's own RK4 loop (``synthetic.load_under_flown_hooks``), recorded from 3 s into the swing
with coloured noise on the load's channels and GPS/INS-grade errors on the aircraft's."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.runfile import read_run
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import NO_EFFECT, build_report
from conex_jsb.validation.residuals import display_name
from conex_jsb.validation.synthetic import AFFECTED_SNR, NOISE, flight_run, load_under_flown_hooks

START_S, RECORD_S = 3.0, 20.0
OMEGA, AMP = 2.2, 50.0   # a lateral gust force on the load, Fy = AMP sin(OMEGA t) [lb]
NO_LOAD = lambda t, x: (np.zeros(3), np.zeros(3))
GUST = lambda t, x: (np.array([0.0, AMP * np.sin(OMEGA * t), 0.0]), np.zeros(3))


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    from conex_jsb.host.flight_job import fly
    out = fly(60.0, START_S + RECORD_S + 0.1, tmp_path_factory.mktemp("flight") / "flown.csv",
              perturb={"v_fps": 4.0, "r_radps": float(np.radians(3.0))})
    return read_run(out)


def _validate(path):
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    return build_report(run, att)


def _record(flown):
    t = np.asarray(flown.t_s, float) - float(flown.t_s[0])
    return (t >= START_S - 1e-9) & (t <= START_S + RECORD_S + 1e-9)


def test_the_generator_without_extra_load_is_the_flight(flown):
    """Re-flown without the extra load, the load's channels are the flown ones (worst channel within 0.1 x the
    noise rms): the generator's own loop and the host flight agree, so the effect is all the truth adds."""
    again = load_under_flown_hooks(flown, NO_LOAD)
    keep = _record(flown)
    dev = {q: float(np.sqrt(np.mean((v - flown.channels[q])[keep] ** 2)) / NOISE[q]) for q, v in again.items()
           if NOISE.get(q, 0) > 0}
    assert dev and max(dev.values()) < 0.1, {q: round(v, 3) for q, v in dev.items()}


def test_a_periodic_gust_on_a_flight_is_proposed_as_a_sinusoid_on_fy(flown, tmp_path):
    """Fy = 50 lb sin(2.2 t) on the load in flight: sin(2.2 t) on Fy ranked first, frequency and amplitude
    right, the error of the channels it affects (noise-free effect >= AFFECTED_SNR x the noise) at least halved,
    and no library effect stands in for it."""
    gust, clean = load_under_flown_hooks(flown, GUST), load_under_flown_hooks(flown, NO_LOAD)
    keep = _record(flown)
    affected = [q for q in gust if NOISE.get(q, 0) > 0
                and np.sqrt(np.mean((gust[q] - clean[q])[keep] ** 2)) >= AFFECTED_SNR * NOISE[q]]
    assert affected
    rep = _validate(flight_run(tmp_path / "gust.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                               load_fn=GUST))
    terms = rep["proposed_terms"]
    assert terms, (rep["verdict"], rep["proposal_ranking"])
    first = terms[0]
    print(f"\nflight gust: {first['expression']} +- {first['coefficient']['std']:.3g} at "
          f"{first['frequency_rad_s']:.4f} rad/s; added {[e['name'] for e in rep['effects_added']]}")
    assert first["axis"] == "Fy" and first["regressor"].startswith("sin("), first
    assert abs(first["frequency_rad_s"] - OMEGA) <= 0.02, first["frequency_rad_s"]
    assert abs(first["coefficient"]["value"] - AMP) <= 0.1 * AMP, first["coefficient"]
    assert rep["effects_added"] == [], [e["name"] for e in rep["effects_added"]]
    imp = first["improvement"]
    ratio = {display_name(q): imp[display_name(q)]["nrms_after"] / imp[display_name(q)]["nrms_before"]
             for q in affected}
    print("  nrms after / before:", {k: round(v, 3) for k, v in ratio.items()})
    assert float(np.mean(list(ratio.values()))) <= 0.5, ratio
    assert "not added to the model" in rep["verdict"], rep["verdict"]


def test_a_clean_flight_proposes_nothing(flown, tmp_path):
    rep = _validate(flight_run(tmp_path / "clean.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                               seed=3))
    assert rep["proposed_terms"] == [], [t["expression"] for t in rep["proposed_terms"]]
    assert rep["effects_added"] == [] and rep["verdict"].startswith(NO_EFFECT), rep["verdict"]
