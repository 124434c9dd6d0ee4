"""Beyond the library: effects nobody put in the library are proposed as a force or moment term on the load
(named by regressor and axis, fitted, error before and after), never added to the model.

The truth runs come from an independent generator (``synthetic.external_load``: its own RK4 loop over the
kernel's derivative with the extra force or moment), driven by the effective configuration."""

from __future__ import annotations

import json

import numpy as np

from synth import make_run
from test_validation_html_report import _check_no_nan, _parse, png_size
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.report import NO_EFFECT, build_report, line_size, write_html, write_json
from conex_jsb.validation.residuals import display_name
from conex_jsb.validation.synthetic import external_load


def _validate(path, with_run=False):
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg), instruments=run.instruments)
    rep = build_report(run, att)
    return (att, rep, run) if with_run else (att, rep)


def _halved(rep, syn):
    """Mean ratio after / before of the first proposed term's NRMS over the channels the generator says the
    hidden effect affects (truth - declared >= AFFECTED_SNR x the noise)."""
    imp = rep["proposed_terms"][0]["improvement"]
    keys = [display_name(q) for q in syn.affected]
    assert keys, syn.snr
    ratio = {k: imp[k]["nrms_after"] / imp[k]["nrms_before"] for k in keys}
    return float(np.mean(list(ratio.values()))), ratio


def test_generator_without_extra_load_is_the_simulator(tmp_path):
    a = make_run(tmp_path / "a.csv", duration_s=3.0, noise_scale=0.0)
    b = make_run(tmp_path / "b.csv", duration_s=3.0, noise_scale=0.0,
                 wind=external_load(lambda t, x: (np.zeros(3), np.zeros(3))))
    ra, rb = prepare(a), prepare(b)
    for q in ra.channels:
        assert np.max(np.abs(ra.channels[q] - rb.channels[q])) <= 1e-9 * (1 + np.max(np.abs(ra.channels[q]))), q


def test_quadratic_yaw_damping_is_proposed_not_stood_in_for(tmp_path):
    """N = k r|r| (k = -300 ft lb s^2: a drag-like yaw damping the library's linear rate damping only
    approximates): the proposal names r*|r| on N first, halves the affected channels' error, and no library
    effect is added in its place."""
    k = -300.0
    p = make_run(tmp_path / "yaw.csv", duration_s=20.0,
                 wind=external_load(lambda t, x: (np.zeros(3), np.array([0.0, 0.0, k * x[2] * abs(x[2])]))))
    att, rep = _validate(p)
    assert rep["effects_added"] == [], [e["name"] for e in rep["effects_added"]]
    terms = rep["proposed_terms"]
    assert terms, (rep["verdict"], rep["proposal_ranking"])
    first = terms[0]
    print(f"\nyaw: {first['expression']} +- {first['coefficient']['std']:.3g} (truth {k}); gaps {rep['library_gaps']}")
    assert (first["regressor"], first["axis"]) == ("r*|r|", "N"), [(t["regressor"], t["axis"]) for t in terms]
    assert abs(first["coefficient"]["value"] - k) <= 0.15 * abs(k), first["coefficient"]
    mean, ratio = _halved(rep, p)
    assert mean <= 0.5, ratio
    assert "not added to the model" in rep["verdict"] and "r*|r|" in rep["verdict"], rep["verdict"]


def test_periodic_gust_is_proposed_as_a_sinusoid(tmp_path):
    """A lateral gust force Fy = 50 lb sin(2.2 t) on the load: sin(2.2 t) on Fy ranked first, frequency and
    amplitude right, the affected channels' error at least halved."""
    omega, amp = 2.2, 50.0
    p = make_run(tmp_path / "gust.csv", duration_s=20.0,
                 wind=external_load(lambda t, x: (np.array([0.0, amp * np.sin(omega * t), 0.0]), np.zeros(3))))
    att, rep, run = _validate(p, with_run=True)
    terms = rep["proposed_terms"]
    assert terms, (rep["verdict"], rep["proposal_ranking"])
    first = terms[0]
    # the report a test engineer reads: the proposal in the JSON (strict) and in the HTML
    write_json(rep, tmp_path / "report.json")
    back = json.loads((tmp_path / "report.json").read_text())
    assert back["proposed_terms"][0]["axis"] == "Fy" and back["proposed_terms"][0]["frequency_rad_s"] > 0
    html, doc = _parse(write_html(rep, run, att, tmp_path / "report.html"))
    assert "Proposed terms outside the library" in html and first["regressor"] in html and "not added" in html
    # per proposed term, a figure of the channels it affects: measured, model without and with the term (the
    # forced refit's trajectory, finite everywhere), captioned as a proposal; no trajectory in the JSON
    assert "forced_replay" not in back["proposed_terms"][0]
    traj = att.proposed[0]["forced_replay"]
    assert all(np.all(np.isfinite(traj[k])) for k in ("without", "with"))
    for i in range(1, len(terms) + 1):
        (png,) = doc.images.get(f"proposal-{i}", [])
        w, h = png_size(png)
        assert w >= 600 and h >= 200 and len(png) > 5000, (i, w, h, len(png))
    caption = next(el[2] for el in doc.elements if el[0] == "div" and el[1].get("id") == "proposal-1")
    assert "A proposal, not added to the model" in caption and "phi_deg" in caption, caption
    _check_no_nan(html)
    print(f"\ngust: {first['expression']} +- {first['coefficient']['std']:.3g} at {first['frequency_rad_s']:.4f} rad/s")
    assert first["axis"] == "Fy" and first["regressor"].startswith("sin("), first
    assert abs(first["frequency_rad_s"] - omega) <= 0.02, first["frequency_rad_s"]
    assert abs(first["coefficient"]["value"] - amp) <= 0.1 * amp, first["coefficient"]
    mean, ratio = _halved(rep, p)
    assert mean <= 0.5, ratio


def test_clean_run_proposes_nothing(tmp_path):
    p = make_run(tmp_path / "clean.csv", duration_s=20.0, seed=3)
    att, rep = _validate(p)
    assert rep["proposed_terms"] == [], rep["proposed_terms"]
    assert rep["effects_added"] == [] and rep["verdict"].startswith(NO_EFFECT), rep["verdict"]


def test_a_residual_line_is_sized():
    """A 0.1-amplitude sinusoid at 3.7 rad/s on white noise of rms 0.2, on a signal of rms 2: its rms is
    0.1 / sqrt(2), its share of the residual's variance 0.005 / (0.005 + 0.04), of the channel's 0.005 / 4."""
    rng = np.random.default_rng(5)
    t = np.arange(0, 60, 0.01)
    e = 0.1 * np.sin(3.7 * t + 0.4) + 0.2 * rng.standard_normal(t.size)
    y = 2.0 * np.sqrt(2) * np.sin(0.9 * t)
    d = line_size(t, e, y, 3.7)
    assert abs(d["rms"] - 0.1 / np.sqrt(2)) < 0.004, d
    assert abs(d["share_residual"] - 0.005 / 0.045) < 0.01, d
    assert abs(d["share_channel"] - 0.005 / 4.0) < 2e-4, d
