"""The held-out picture (``conex-jsb report --lco-figure configs/heldout-lco.toml``): its stored data agree with a
fresh run of the same protocol at two speeds, the docs block is what that data renders to, and a tumble is drawn as
a tumble mark with no amplitude."""

import json

import numpy as np
import pytest

from conex_jsb.analysis import lco_speed
from conex_jsb.config import load_config
from helpers import ROOT

SPEC = ROOT / "configs" / "heldout-lco.toml"
STORED = json.loads((ROOT / "docs" / lco_speed.RESULT_FILE).read_text())
CHECKED_KT = [80.0, 100.0]               # the paper's two points


@pytest.fixture(scope="module")
def fresh():
    """The default and the model-scale fit at the checked speeds: one batch of four 150 s tunnel runs."""
    cfgs = lco_speed.model_configs(lco_speed.read_figure_spec(SPEC))
    names = ["default (model-scale seconds, saturated law, Ixx <= Iyy)", "revised fit, model-scale seconds"]
    return dict(zip(names, lco_speed.lco_rows([cfgs[n] for n in names], CHECKED_KT)))


def test_the_stored_figure_data_is_what_a_fresh_run_measures(fresh):
    for name, rows in fresh.items():
        stored = {r["airspeed_kt"]: r for r in STORED["models"][name]}
        for row in rows:
            s = stored[row["airspeed_kt"]]
            assert row["status"] == s["status"] == "ok", (name, row)
            for q in ("psi", "phi"):
                assert row["amplitude_deg"][q] == pytest.approx(s["amplitude_deg"][q], rel=1e-3, abs=0.05), (name, q)


def test_the_docs_block_and_figure_are_what_the_stored_data_renders_to():
    text = (ROOT / "docs" / "paper-comparison.md").read_text()
    block = text[text.index(lco_speed.BEGIN):text.index(lco_speed.END) + len(lco_speed.END)] + "\n"
    assert block == lco_speed.render(STORED, "configs/heldout-lco.toml", str(lco_speed.RESULT_FILE),
                                     str(lco_speed.FIGURE_FILE))
    assert (ROOT / "docs" / lco_speed.FIGURE_FILE).stat().st_size > 20000
    paper = lco_speed.read_figure_spec(SPEC).paper           # the paper's numbers as the spec reads them today
    assert STORED["paper"]["points"]["80"] == paper["points"][80.0] == {"psi": 20, "phi": 15}
    assert STORED["paper"]["points"]["100"] == paper["points"][100.0] == {"psi": 27, "phi": 20}
    assert STORED["paper"]["slack_kt"] == paper["slack_kt"] == 104 and STORED["paper"]["onset_kt"] == 50


def test_a_tumble_is_a_mark_without_an_amplitude(tmp_path):
    """Table 1 in model-scale seconds with the linear law: the load tumbles at 80 kt (docs/calibration.md)."""
    cfg = load_config("conex-2k", ROOT / "configs" / "unsteady-yaw-model-scale-linear.toml")
    (row,) = lco_speed.lco_rows([cfg], [80.0])[0]
    assert row["status"] == "tumbled" and "amplitude_deg" not in row and row["t_tumble_s"] < 150.0
    taut = {"airspeed_kt": 60.0, "status": "ok", "amplitude_deg": {"psi": 5.0, "phi": 2.0, "theta": 0.1},
            "lco_frequency_rad_s": 4.0, "slack_fraction": 0.0}
    data = {**STORED, "speeds_kt": [60.0, 80.0], "models": {"tumbling": [taut, row]}}
    assert lco_speed.row_text(row) == f"tumbled at t = {row['t_tumble_s']:.1f} s"
    lco_speed.plot(data, tmp_path / "f.png")
    import matplotlib.pyplot as plt
    from unittest import mock
    with mock.patch.object(plt, "close"):                    # keep the figure to read what was drawn
        lco_speed.plot(data, tmp_path / "g.png")
    fig = plt.gcf()
    for ax in fig.axes[:2]:
        amplitude = [ln for ln in ax.get_lines() if ln.get_label() == "tumbling"][0]
        assert np.isnan(amplitude.get_ydata()[1]) and amplitude.get_ydata()[0] > 0     # no amplitude at 80 kt
        marks = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
        assert [list(m.get_xdata()) for m in marks] == [[80.0]]
    plt.close(fig)


# ---------------------------------------------------------------- held-out closed-loop checks on the revised fit
FIT = "revised fit, model-scale seconds"      # the time base the fitted targets choose (docs/calibration.md)


@pytest.fixture(scope="module")
def fit_checks():
    """The split's ACH acceptance (four closed-loop tunnel runs) and 91 kt coherence (one sweep) on the fit."""
    spec = lco_speed.read_figure_spec(SPEC)
    return {c.name: c for c in lco_speed.closed_loop_checks(lco_speed.model_configs(spec)[FIT], spec.held_out)}


def test_the_stored_closed_loop_checks_are_what_a_fresh_run_measures(fit_checks):
    for name, c in fit_checks.items():
        stored = STORED["held_out"][FIT][name]
        assert c.detail == stored["detail"] and c.within == stored["within"], name
        for key, value in c.measured.items():
            assert value == pytest.approx(stored["measured"][key], rel=1e-3, abs=1e-3), (name, key)


@pytest.mark.xfail(strict=True, reason="measured on the model-scale fit: cut 98 % at 65 kt (not judged: the cycle is "
                                       "0.3 deg before, below its 66.7 kt onset), 96 % at 78, 97 % at 91 and -33 % at "
                                       "105 kt, the hook on its 3 ft stop (paper: the same gains stabilise 65-105 kt)")
def test_held_out_ach_acceptance_on_the_revised_fit(fit_checks):
    c = fit_checks["ach_acceptance_kt"]
    assert c.within, c.detail


@pytest.mark.xfail(strict=True, reason="measured 0.36 on the model-scale fit near 1.2-1.6 rad/s (paper: well above "
                                       "0.6; the default 0.42)")
def test_held_out_coherence_at_91kt_on_the_revised_fit(fit_checks):
    c = fit_checks["coherence_phi_ycmd_lateral_pendulum_91kt"]
    assert c.within, c.detail
