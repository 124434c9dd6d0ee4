"""The aircraft's GPS/INS as an instrument (group ``aircraft_ins``, an input: its error is in what drives a
flight's replay): an attitude bias of the recorded aircraft motion is undone before the hooks are placed, and a
flight whose recorded pitch reads high is attributed to the aircraft's attitude, not to the load's IMU. The
flight is flown once (JSBSim, the CH-47 at 60 kt, the load released swinging); each test cuts it."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.effects import library
from conex_jsb.effects.base import Applied
from conex_jsb.runfile import read_run
from conex_jsb.validation.attribution import STAND_IN_AIC_MARGIN, Frame, Problem, Settings, attribute, fit_candidate
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer
from conex_jsb.validation.report import build_report
from conex_jsb.validation.synthetic import NOISE, flight_run

RECORD_S = 20.0
START_S = 3.0
PITCH_BIAS_RAD = float(np.radians(0.2))   # the recorded aircraft pitch reads this much high


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The flown flight (``fly``'s record, the aircraft's motion exact)."""
    clean = flight_run(tmp_path_factory.mktemp("ins") / "clean.csv", duration_s=RECORD_S, start_s=START_S)
    return read_run(clean.with_name("clean-flown.csv"))


def _effect(run, name):
    lib = library(run.cfg, run.channels, run.instruments)
    return next(e for e in lib if e.name == name)


def _replay(run, applied=()):
    rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    return rp, rp.run(list(applied))


def test_an_aircraft_attitude_bias_is_undone_before_the_hooks_are_placed(flown, tmp_path):
    """No noise: a record whose aircraft pitch reads 0.2 deg high, replayed with ``sensor_bias[ac_theta]`` at
    0.2 deg, is the exact record's replay (the hooks from the corrected attitude; to the start refinement's
    convergence); without it the replayed load
    theta moves by 1.2-1.6 times the bias, and the tensions and longitudinal gimbal angles move too (a load-IMU
    theta bias moves theta alone)."""
    exact = prepare(flight_run(tmp_path / "exact.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                               noise_scale=0.0, aircraft_noise_scale=0.0))
    biased = prepare(flight_run(tmp_path / "biased.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                                noise_scale=0.0, aircraft_noise_scale=0.0,
                                aircraft_bias={"ac_theta": PITCH_BIAS_RAD}))
    _, ref = _replay(exact)
    rp, corrected = _replay(biased, [Applied(_effect(biased, "sensor_bias[ac_theta]"), (PITCH_BIAS_RAD,))])
    _, uncorrected = _replay(biased)
    worst = {q: float(np.max(np.abs(corrected.channels[q] - ref.channels[q]))) for q in rp.outputs}
    print("\ncorrected minus exact, worst per channel:", {q: f"{v:.2g}" for q, v in worst.items()})
    # the same replay but for the start's output-error refinement, an iterative fit of two records that differ
    # by round-off: within a thousandth of what the channel's instrument resolves
    from conex_jsb.effects.instruments import resolution
    assert all(v < 1e-3 * resolution(biased.cfg, q) for q, v in worst.items()), worst
    shift = {q: float(np.mean(uncorrected.channels[q] - ref.channels[q])) for q in rp.outputs}
    moved = {q: float(np.sqrt(np.mean((uncorrected.channels[q] - ref.channels[q]) ** 2)) / NOISE[q])
             for q in rp.outputs}
    print("uncorrected: theta shifted by", f"{shift['theta'] / PITCH_BIAS_RAD:.3f}", "x the bias; rms / noise",
          {q: f"{v:.2g}" for q, v in moved.items()})
    assert 1.2 < shift["theta"] / PITCH_BIAS_RAD < 1.6, shift["theta"]
    assert min(moved[q] for q in ("tau_fwd", "theta_fwd", "theta_rear")) > 0.3, moved


def test_on_a_flight_the_recorded_airspeed_drives_nothing_so_no_airspeed_candidate_is_offered(flown, tmp_path):
    """The hooks' speed through the air is a flight's airspeed: the recorded airspeed scaled by 1.2 replays the
    same channels exactly, and the library offers no airspeed candidate there; the aircraft's INS candidates are
    offered on the flight (the attitude biases within ``validation.aircraft_attitude_bias_max_deg``) and not on a
    tunnel run."""
    run = prepare(flight_run(tmp_path / "f.csv", duration_s=RECORD_S, start_s=START_S, flight=flown))
    rp, ref = _replay(run)
    scaled = dict(run.channels, airspeed=1.2 * run.channels["airspeed"])
    alt = Replayer(run.t_s, scaled, run.cfg, run.hook_stations_b_ft).run()
    assert all(np.array_equal(alt.channels[q], ref.channels[q]) for q in rp.outputs)
    names = {e.name for e in library(run.cfg, run.channels, run.instruments)}
    assert not names & {"airspeed_calibration", "sensor_delay[air_data]", "sensor_bias[air_data]"}, names
    ins = {"sensor_delay[aircraft_ins]", "sensor_bias[ac_phi]", "sensor_bias[ac_theta]", "sensor_bias[ac_psi]"}
    assert ins <= names, names
    # the attitude biases are bounded by the declared grade of the aircraft's attitude solution
    bound = float(np.radians(run.cfg.value("validation.aircraft_attitude_bias_max_deg")))
    for e in library(run.cfg, run.channels, run.instruments):
        if e.name.startswith("sensor_bias[ac_"):
            assert e.parameters[0].lower == pytest.approx(-bound) and e.parameters[0].upper == pytest.approx(bound)
    tunnel = {q: v for q, v in run.channels.items() if not q.startswith("ac_")}
    names = {e.name for e in library(run.cfg, tunnel, run.instruments)}
    assert not names & ins and "airspeed_calibration" in names, names


def test_a_flight_whose_aircraft_pitch_reads_high_is_attributed_to_the_hook_lines_tilt_not_the_load_imu(flown, tmp_path):
    """The recorded aircraft pitch reads 0.2 deg high (plus the GPS/INS's coloured errors; the load's noise).
    On a steady flight a constant pitch error turns both hook stations about the c.g.: to first order the rear
    hook ``(x_fwd - x_rear) dtheta`` lower relative to the forward one (and both shifted alike, which moves the
    load with them), which is ``rear_hook_station[z]`` at ``-(x_fwd - x_rear) dtheta``. So the first-ranked
    effect is the aircraft INS's pitch bias or that station offset, the only effect added, its 95 % interval
    holding the truth in its own terms; the load IMU's ``sensor_bias[theta]`` (which moves theta alone) is
    neither added nor a rival, and ranks far behind.

    Which of the two equivalent effects ranks first, and whether the other is fitted close enough in the
    step's shared start to be named as a rival, is a near tie (1-2 AIC): it moves with the numerical library
    versions, so it is not asserted. What is decidable is the equivalence itself: each of the two, fitted from
    its own start (as the attribution refits its best-ranked candidates), explains the record within
    ``STAND_IN_AIC_MARGIN`` of the other, at its equivalent value."""
    run = prepare(flight_run(tmp_path / "pitch.csv", duration_s=RECORD_S, start_s=START_S, flight=flown,
                             aircraft_bias={"ac_theta": PITCH_BIAS_RAD}))
    settings = Settings.from_config(run.cfg)
    att = attribute(run.t_s, run.channels, run.cfg, settings, instruments=run.instruments,
                    hook_stations_b_ft=run.hook_stations_b_ft)
    rep = build_report(run, att)
    ranked = [(c.name, round(c.aic, 1)) for c in att.steps[0].candidates[:4]]
    added = [e["name"] for e in rep["effects_added"]]
    print(f"\nflight, aircraft pitch 0.2 deg high: ranked {ranked}; added {added}; {rep['verdict']}")
    for e in rep["effects_added"]:
        for name, par in e["parameters"].items():
            print(f"  {e['name']} {name} = {par['value']:.5g} +- {par['std']:.2g}, 95 % {par['ci95']}")
    lever_ft = float(run.hook_stations_b_ft[0, 0] - run.hook_stations_b_ft[1, 0])
    truth = {"sensor_bias[ac_theta]": PITCH_BIAS_RAD, "rear_hook_station[z]": -lever_ft * PITCH_BIAS_RAD}
    first = ranked[0][0]
    assert first in truth, ranked
    assert added == [first], added
    (par,) = rep["effects_added"][0]["parameters"].values()
    lo, hi = par["ci95"]
    assert lo <= truth[first] <= hi, f"{par['value']:.5g} +- {par['std']:.2g}: truth {truth[first]:.5g} " \
                                     f"outside [{lo:.5g}, {hi:.5g}]"
    rivals = {r["name"]: r for r in rep["effects_added"][0]["about_as_well_explained_by"]}
    assert "sensor_bias[theta]" not in rivals, rivals
    imu = next(c for c in att.steps[0].candidates if c.name == "sensor_bias[theta]")
    assert imu.aic - att.steps[0].candidates[0].aic > 50, (imu.aic, ranked)
    # the equivalence, each fitted from its own start in the step's frame
    problem = Problem(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft, settings)
    frame = Frame(problem, [])
    lib = {e.name: e for e in library(run.cfg, problem.measured, run.instruments)}
    own = {}
    for name, value in truth.items():
        with problem.replayer.starts_kept():
            Frame(problem, [Applied(lib[name], (value,))])   # sets the starts for the model with it in
            own[name] = fit_candidate(problem, frame, lib[name], [], None, settings)
    print("  from their own starts:", {n: (f"{f.values[0]:.5g}", round(f.aic, 1)) for n, f in own.items()})
    aics = [f.aic for f in own.values()]
    assert max(aics) - min(aics) < STAND_IN_AIC_MARGIN, own
    for name, f in own.items():
        assert abs(f.values[0] - truth[name]) < 0.1 * abs(truth[name]), (name, f.values[0], truth[name])
    assert imu.aic - max(aics) > 50, (imu.aic, aics)
