"""Attribution on synthetic "measured" runs holding an effect nobody declared (plus coloured noise).

The truth is built with plain configuration overrides or array transforms (tests/validation/synth.py), not
with the effect library. Default runs: the replay check, one hidden model effect, and clean data. Set
CONEX_SLOW_VALIDATION=1 for the rest of the library, two effects at once, the paper's story and an effect
outside the library.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from scipy import stats

from synth import BASELINE, make_run
from conex_jsb.config import load_config
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import NO_EFFECT, build_report
from conex_jsb.validation.attribution import Settings, attribute
from conex_jsb.validation.residuals import display_name

slow = pytest.mark.skipif(not os.environ.get("CONEX_SLOW_VALIDATION"), reason="set CONEX_SLOW_VALIDATION=1")


def _attribute(path):
    run = prepare(path)
    att = attribute(run.t_s, run.channels, run.cfg, Settings.from_config(run.cfg))
    return run, att, build_report(run, att)


def _affected_reduction(rep, syn):
    """Mean NRMS reduction over the channels the hidden effect affects: the generator's noise-free truth -
    declared difference is >= AFFECTED_SNR times the noise on them (synthetic.SyntheticRun.affected)."""
    keys = [display_name(q) for q in syn.affected]
    assert keys, f"the hidden effect stands out of the noise on no channel (truth/noise rms: {syn.snr}): too weak"
    red = {k: 1 - rep["final"][k]["nrms"] / rep["baseline"][k]["nrms"] for k in keys}
    return float(np.mean(list(red.values()))), red


def _check_found(rep, att, syn, name, truth):
    first = att.steps[0].candidates[0]
    assert first.name == name, f"ranked first: {first.name} ({[c.name for c in att.steps[0].candidates[:4]]})"
    added = [e["name"] for e in rep["effects_added"]]
    assert added and added[0] == name, f"added {added}"
    mean_red, red = _affected_reduction(rep, syn)
    assert mean_red >= 0.7, (f"NRMS of the affected channels cut by only {100 * mean_red:.0f} % (per channel, "
                             f"baseline -> final: " + ", ".join(f"{k} {rep['baseline'][k]['nrms']:.3g} -> "
                                                                f"{rep['final'][k]['nrms']:.3g}" for k in red) + ")")
    (par,) = rep["effects_added"][0]["parameters"].values()
    print(f"\n{name}: ranked {[c.name for c in att.steps[0].candidates[:3]]}, added {added}, fit {par['value']:.6g} "
          f"+- {par['std']:.2g} (truth {truth}), affected {syn.affected}: cut {100 * mean_red:.0f} % "
          + ", ".join(f"{k} {rep['baseline'][k]['nrms']:.3g} -> {rep['final'][k]['nrms']:.3g}" for k in red))
    # every library case checks its truth against its interval: at 95 % each, one of the 18 would miss by chance
    # in 60 % of suites; family-wise 95 % (Bonferroni over the cases) is +-2.99 sigma. The 95 % coverage itself is
    # measured over noise seeds in test_intervals.py
    z = float(stats.norm.isf(0.05 / (2 * len(LIBRARY_CASES))))
    assert abs(par["value"] - truth) <= z * par["std"], (
        f"{name}: truth {truth} outside the family-wise 95 % interval (+-{z:.2f} sigma: "
        f"[{par['value'] - z * par['std']:.5g}, {par['value'] + z * par['std']:.5g}]; fit {par['value']:.5g} "
        f"+- {par['std']:.2g}, {abs(par['value'] - truth) / par['std']:.2f} sigma off)")


def test_replay_reproduces_a_noise_free_run(tmp_path):
    p = make_run(tmp_path / "r.csv", noise_scale=0.0, duration_s=20.0)
    run = prepare(p)
    rp = Replayer(run.t_s, run.channels, run.cfg)
    res = rp.run()
    for q in rp.outputs:
        nrms = np.sqrt(np.mean((run.channels[q] - res.channels[q]) ** 2)) / np.std(run.channels[q])
        assert nrms < 0.01, f"{q}: replay NRMS {nrms:.4f} on its own noise-free run"


def test_rear_hook_higher_than_declared_is_found(tmp_path):
    p = make_run(tmp_path / "hook.csv", truth={"rig.rear_hook_raise_in": 26.0 + 0.8 * 12}, duration_s=20.0)
    run, att, rep = _attribute(p)
    _check_found(rep, att, p, "rear_hook_height", 0.8)
    assert len(rep["effects_added"]) == 1, rep["effects_added"]


def test_clean_data_adds_nothing(tmp_path):
    p = make_run(tmp_path / "clean.csv", duration_s=20.0, seed=7)
    run, att, rep = _attribute(p)
    assert rep["effects_added"] == [], [c["name"] for c in rep["effects_added"]]
    assert rep["proposed_terms"] == [], rep["proposed_terms"]
    assert rep["verdict"].startswith(NO_EFFECT)


LIBRARY_CASES = (
    "delay",
    "stiffness",
    "yaw_damping",
    "cg",
    "inertia",
    "airspeed",
    "hysteresis",
    "length_rear_front",
    "length_left_right",
    "hook_separation",
    "roll_damping",
    "pitch_damping",
    "actuator_lag",
    "bias",
    "scale",
    "cable_curve",
    "unsteady_yaw",
    "side_force",
)


@slow
@pytest.mark.parametrize("case", LIBRARY_CASES)
def test_library_effect_is_found(tmp_path, case):
    sensor, truth, name, value, kw = None, {}, "", 0.0, {}
    if case == "delay":
        sensor = lambda t, ch: {k: np.interp(t - 0.15, t, v) if k not in ("airspeed", "y_hook_fwd") else v
                                for k, v in ch.items()}
        name, value = "sensor_delay", 0.15
    elif case == "stiffness":
        # the effective configuration's cable points 30 % softer (as the effect scales them)
        cable = load_config(overrides=BASELINE).cable
        truth = {"cable.table_tension_lb": [0.7 * float(v) for v in cable.table_tension_lb], "cable.curve": "table"}
        name, value = "cable_stiffness", 0.7
    elif case == "yaw_damping":
        truth, name, value = {"aero.rate_damping_yaw_per_rad": -2.0}, "rate_damping_yaw", -2.0
    elif case == "cg":
        truth, name, value = {"load.cg_below_centre_ft": 0.6}, "cg_offset", 0.6
    elif case == "inertia":
        # the declared inertia 40 % larger (the effective configuration's, as the effect scales it)
        inertia = load_config(overrides=BASELINE).load.inertia_slug_ft2
        truth, name, value = {"load.inertia_slug_ft2": [1.4 * float(v) for v in inertia]}, "inertia_scale", 1.4
    elif case == "airspeed":
        kw, name, value = {"airspeed_recorded_scale": 1.1}, "airspeed_calibration", 0.1
    elif case == "hysteresis":
        # the presets' own Bouc-Wen loop half-width (cable.hysteresis_half_width = 0.12 of the averaged tension)
        truth = {"cable.model": "hysteretic", "cable.hysteresis_half_width": 0.12}
        name, value = "cable_hysteresis", 0.12
    elif case == "length_rear_front":
        # rear pair (cables 1, 2) 0.15 ft long, front pair 0.15 ft short: a 0.3 ft (3.6 in) rigging mismatch,
        # a few % of the sling legs, the size of a shackle or a missed link
        truth = {"rig.cable_length_offset_ft": [0.15, 0.15, -0.15, -0.15]}
        name, value = "cable_length_rear_minus_front", 0.3
    elif case == "length_left_right":
        # the same 0.3 ft mismatch between the left (1, 4) and right (2, 3) legs
        truth = {"rig.cable_length_offset_ft": [0.15, -0.15, -0.15, 0.15]}
        name, value = "cable_length_left_minus_right", 0.3
    elif case == "hook_separation":
        # hooks 6 in (0.5 ft) further apart than the declared 160 in: a rig built to another helicopter's spacing
        truth, name, value = {"rig.hook_separation_in": 166.0}, "hook_separation", 0.5
    elif case == "roll_damping":
        # the yaw case's -2 per rad on the roll axis; at 40 kt its truth/noise rms stays below 2 on every
        # channel (damping grows with V), so the run is at 78 kt, the paper's LCO range
        truth, name, value = {"aero.rate_damping_roll_per_rad": -2.0}, "rate_damping_roll", -2.0
        kw = {"airspeed_kt": 78.0}
    elif case == "pitch_damping":
        # the lateral hook sweep hardly moves the pitch axis: at 78 kt -2 per rad stays below 3.1 x the noise;
        # -4 (inside the bounds [-6, 0]) stands 5.5 x above it on q
        truth, name, value = {"aero.rate_damping_pitch_per_rad": -4.0}, "rate_damping_pitch", -4.0
        kw = {"airspeed_kt": 78.0}
    elif case == "actuator_lag":
        # the hook drive answers its (recorded) command with 0.25 s instead of the declared 0.1 s: a slower
        # hydraulic servo, 0.15 s of extra lag
        truth, name, value = {"actuator.fwd_hook.time_constant_s": 0.25}, "actuator_lag", 0.15
    elif case == "bias":
        # the attitude sensor mounted 0.5 deg nose-up on the load (a mounting misalignment); in rad
        sensor = lambda t, ch: {**ch, "theta": ch["theta"] + np.radians(0.5)}
        name, value = "sensor_bias[theta]", float(np.radians(0.5))
    elif case == "scale":
        # the forward load cell reads 5 % high (a calibration error)
        sensor = lambda t, ch: {**ch, "tau_fwd": 1.05 * ch["tau_fwd"]}
        name, value = "sensor_scale[tau_fwd]", 0.05
    elif case == "cable_curve":
        # alone (the paper story holds it with unsteady yaw): the paper's preliminary linear springs declared,
        # the measured table true; the effect's parameter scales the configured table, 1 = that table
        truth, name, value = {"cable.model": "table"}, "cable_curve", 1.0
        kw = {"declared": {"cable.model": "linear", "aero.model": "static"}}
    elif case == "unsteady_yaw":
        # alone: the paper's eqs. 4-5 with the paper's coefficients (gain 1) true, static yaw aerodynamics declared
        truth, name, value = {"aero.model": "unsteady"}, "unsteady_yaw", 1.0
    elif case == "side_force":
        # a side-force slope 0.6 per rad steeper than the declared one (the calibrated default holds -0.626, the
        # value fitted to the paper's ACH margins); it grows with V, so at 78 kt like the other aerodynamic cases
        slope = float(load_config(overrides=BASELINE).value("aero.side_force_slope_per_rad"))
        truth, name, value = {"aero.side_force_slope_per_rad": slope - 0.6}, "side_force_slope", -0.6
        kw = {"airspeed_kt": 78.0}
    p = make_run(tmp_path / f"{case}.csv", truth=truth, sensor=sensor, duration_s=25.0, **kw)
    run, att, rep = _attribute(p)
    _check_found(rep, att, p, name, value)


@slow
@pytest.mark.xfail(strict=True, reason="known gap, measured on the calibrated default: with the 0.15 s delay not yet "
                   "in the model, step 1 takes the 0.8 ft rear hook height for cable_length_rear_minus_front -0.79 ft "
                   "(AIC -926.8 against rear_hook_height -827.7); sensor_delay 0.134 s and hook_separation 0.059 ft "
                   "follow, and no later step swaps the first back")
def test_two_effects_at_once(tmp_path):
    sensor = lambda t, ch: {k: np.interp(t - 0.15, t, v) if k not in ("airspeed", "y_hook_fwd") else v
                            for k, v in ch.items()}
    p = make_run(tmp_path / "two.csv", truth={"rig.rear_hook_raise_in": 26.0 + 9.6}, sensor=sensor, duration_s=25.0)
    run, att, rep = _attribute(p)
    added = {e["name"] for e in rep["effects_added"]}
    assert {"rear_hook_height", "sensor_delay"} <= added, added


@slow
@pytest.mark.xfail(strict=True, reason="known gap, measured on the calibrated default: cable_curve is fitted at "
                   "0.589 +- 0.018 (truth 1) and absorbs the unsteady yaw, which is then not significant (gain 0.16, "
                   "p = 0.13); sensor_scale[theta_rear] -0.023 is added and a 15.6 rad/s residual line (6.7 % of "
                   "tau_fwd's variance) is left")
def test_paper_story(tmp_path):
    """Measured: table cables + unsteady yaw; declared: linear + static (the preliminary model). At 78 kt (the
    paper's LCO range, 65-105 kt) a hook sweep, then 15 s without input in which the truth holds its limit
    cycle: both fixes are found, and the report's LCO section shows the oscillation the baseline missed."""
    from synth import sweep
    hook = sweep(22.0)   # sweep 1-21 s, then the command holds still
    p = make_run(tmp_path / "paper.csv", truth={"cable.model": "table", "aero.model": "unsteady"},
                 declared={"cable.model": "linear", "aero.model": "static"}, airspeed_kt=78.0, duration_s=35.0,
                 hook=hook)
    run, att, rep = _attribute(p)
    added = {e["name"] for e in rep["effects_added"]}
    assert {"cable_curve", "unsteady_yaw"} <= added, added
    for name, truth in (("cable_curve", 1.0), ("unsteady_yaw", 1.0)):
        (par,) = next(e for e in rep["effects_added"] if e["name"] == name)["parameters"].values()
        lo, hi = par["ci95"]
        assert lo <= truth <= hi, f"{name}: truth {truth} outside [{lo:.5g}, {hi:.5g}] (fit {par['value']:.5g})"
    lco = rep["lco"]
    assert lco["input_free"], lco
    for q in ("phi_deg", "psi_deg"):
        m, b, f = (lco[k]["amplitude_deg"][q] for k in ("measured", "baseline", "final"))
        # the same criterion as the NRMS: the augmented model cuts the baseline's LCO amplitude error by >= 70 %
        assert abs(f - m) <= 0.3 * abs(b - m), f"{q} LCO amplitude: measured {m:.3g}, baseline {b:.3g}, final {f:.3g}"


@slow
def test_effect_outside_the_library_is_not_claimed(tmp_path):
    """A periodic lateral gust (like vortex shedding) at 2.2 rad/s, strong enough to stand out of the noise:
    no effect is claimed, and the verdict names the unexplained line at the gust's frequency (within the
    periodogram's resolution, the Hann main lobe of the 30 s record). A line elsewhere must be one of the
    declared model's own lightly damped modes, which the unmodelled gust excites (on the calibrated default
    tau_rear's residual holds the longitudinal cable stretching mode: 16.33 rad/s against the mode's 16.73,
    zeta 0.04)."""
    from conex_jsb.validation.synthetic import periodic_side_wind
    omega, duration = 2.2, 30.0
    p = make_run(tmp_path / "gust.csv", wind=periodic_side_wind(0.2, omega), duration_s=duration)
    assert p.affected, f"the gust stands out of the noise on no channel (truth/noise rms: {p.snr}): too weak"
    run, att, rep = _attribute(p)
    assert rep["effects_added"] == [], [(e["name"], e["parameters"]) for e in rep["effects_added"]]
    assert "unexplained periodic residual" in rep["verdict"], rep["verdict"]
    lines = {k: v["dominant_omega_rad_s"] for k, v in rep["residual"]["final"].items() if v["periodic"]}
    lobe = 2 * 2 * np.pi / duration
    assert any(display_name(q) in lines for q in p.affected), (lines, p.affected)
    from conex_jsb.analysis.modes import modes
    from conex_jsb.load.linearize import linearize
    own = {m.name: abs(m.eigenvalue.imag) for m in modes(linearize(run.cfg, 40.0))
           if m.eigenvalue.imag != 0 and -m.eigenvalue.real / abs(m.eigenvalue) < 0.1}
    assert lines and min(lines.values(), key=lambda w: abs(w - omega)) == pytest.approx(omega, abs=lobe), lines
    assert sum(abs(w - omega) <= lobe for w in lines.values()) > len(lines) / 2, lines
    off = {k: w for k, w in lines.items() if abs(w - omega) > lobe and not any(abs(w - f) <= lobe for f in own.values())}
    assert not off, f"lines away from the gust's {omega} rad/s and the model's modes {own} (+-{lobe:.2f}): {off}"
