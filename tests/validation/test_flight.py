"""Flight-test data: a measured run of a host flight (the aircraft's motion plus the load's channels) replays
with the recorded hook motion driving the load, and goes through the same attribution."""

from __future__ import annotations

import numpy as np
import pytest

from conex_jsb.load.model import IX, N_STATES
from conex_jsb.runfile import columns_from_internal, read_run, write_run
from conex_jsb.validation.measured import prepare
from conex_jsb.validation.replay import Replayer

AIRSPEED_KT = 60.0
FLIGHT_S = 23.0
RIGID = {"p": "p_radps", "q": "q_radps", "r": "r_radps", "psi": "psi_rad", "theta": "theta_rad", "phi": "phi_rad",
         "u": "u_fps", "v": "v_fps", "w": "w_fps", "x": "x_ft", "y": "y_ft", "z": "z_ft"}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A CH-47 flight at 60 kt with the load released swinging (lateral velocity and yaw rate), written by
    ``fly`` and read back: time, channels (internal units), sidecar."""
    from conex_jsb.host.flight_job import fly
    out = fly(AIRSPEED_KT, FLIGHT_S, tmp_path_factory.mktemp("flight") / "flight.csv",
              perturb={"v_fps": 4.0, "r_radps": float(np.radians(3.0))})
    run = read_run(out)
    return run.t_s, run.channels, run.sidecar


def _write(path, t, channels, sidecar):
    cols = {"t_s": t, **columns_from_internal(channels)}
    write_run(path, cols, sidecar)
    return path


def test_replay_of_a_clean_flight_reproduces_its_load_channels(flight, tmp_path):
    """The recorded aircraft motion, interpolated, moves the hooks: started from the flight's own load state at
    release (the aerodynamic and cable filter states then at rest, so the recorded rigid states are all of it),
    the replay reproduces every load channel of the flight (the flight ran at JSBSim's 1/120 s step, the
    replay at the model's own step from 20 Hz aircraft samples)."""
    t, ch, side = flight
    run = prepare(_write(tmp_path / "clean.csv", t, ch, side))
    assert run.hook_stations_b_ft is not None
    rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    x0 = np.zeros(N_STATES)
    for q, n in RIGID.items():
        x0[IX[n]] = run.channels[q][0]
    x0[IX["y_hook_fwd_ft"]] = run.channels["y_hook_fwd"][0]
    res = rp.run(x0=x0)
    assert res.diverged_at_s is None
    worst = {}
    for q in rp.outputs:
        e = res.channels[q] - run.channels[q]
        worst[q] = (float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e)) / np.std(run.channels[q])))
    print("\nflight replay, worst deviation (internal units) and NRMS per channel:")
    for q, (w, n) in worst.items():
        print(f"  {q:11s} worst {w:.3g}  nrms {100 * n:.3f} %")
    bad = {q: v for q, v in worst.items() if not v[1] < 0.01}
    assert not bad, f"channels replayed above 1 % NRMS: {bad}"


def test_a_flight_recorded_mid_swing_starts_right_after_the_output_error_start_fit(flight, tmp_path):
    """Recorded from 3 s into the swing the load's unsteady-yaw filter is not at rest (the first-instant start
    holds it there): the attribution's frame fits the start by output error over the run, every state but the
    hook's, and the clean flight's replay then leaves each channel's residual at the noise added (aircraft
    motion exact here: its errors are an input's, not the start's), and nothing outside the library is proposed."""
    from conex_jsb.load.model import N_RIGID
    from conex_jsb.runfile import MeasuredRun
    from conex_jsb.validation.attribution import Frame, Problem, Settings
    from conex_jsb.validation.proposal import propose
    from conex_jsb.validation.synthetic import NOISE, flight_run
    t, ch, side = flight
    flown = MeasuredRun(tmp_path / "flown.csv", t, ch, side)
    run = prepare(flight_run(tmp_path / "mid.csv", duration_s=FLIGHT_S - 3.5, start_s=3.0, flight=flown,
                             aircraft_noise_scale=0.0))
    pr = Problem(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    rp = pr.replayer
    with rp.starts_kept():        # the first-instant start itself: a held refinement of zero moves it nowhere
        rp.hold_refinement, rp._held = True, {0: np.zeros(N_RIGID)}
        first = rp.run()
    rp.hold_refinement = False
    frame = Frame(pr, [], 2)

    def ratio(res):
        return {q: float(np.sqrt(np.mean((res.channels[q] - run.channels[q]) ** 2)) / NOISE[q]) for q in pr.channels}

    before, after = ratio(first), ratio(frame.base)
    print("\nresidual rms / noise, first-instant start -> fitted start:")
    for q in pr.channels:
        print(f"  {q:11s} {before[q]:8.2f} -> {after[q]:5.2f}")
    assert max(before.values()) > 3.0, before   # the first-instant start is off (the check can fail)
    bad = {q: round(v, 2) for q, v in after.items() if not v < 1.25}
    assert not bad, f"channels above 1.25 x the noise after the start fit: {bad}"
    prop = propose(pr, frame, Settings.from_config(run.cfg))
    assert prop["terms"] == [], [t.as_dict()["expression"] for t in prop["terms"]]


def test_a_rear_hook_station_offset_moves_the_flights_rear_hook_by_that_much_in_body_axes(flight, tmp_path):
    """On a flight the library holds the rear hook's station offset (body x, z) in place of the tunnel's fixed-
    hook offsets, which have nothing to act on there; applied, it moves the rear hook by R_eb ds at every step
    and the forward hook not at all."""
    from conex_jsb.effects import Applied, library
    from conex_jsb.effects.hook_station import STATIONS, RearHookStation
    from conex_jsb.frames import dcm_l_to_e
    t, ch, side = flight
    run = prepare(_write(tmp_path / "clean.csv", t, ch, side))
    names = {e.name for e in library(run.cfg, run.channels)}
    assert {"rear_hook_station[x]", "rear_hook_station[z]"} <= names, names
    assert not names & {"rear_hook_height", "hook_separation"}, names
    rp = Replayer(run.t_s, run.channels, run.cfg, run.hook_stations_b_ft)
    for axis, ds in (("x", np.array([-0.5, 0.0, 0.0])), ("z", np.array([0.0, 0.0, -0.3]))):
        stations = rp.inputs([Applied(RearHookStation(axis=axis), (float(ds[0] + ds[2]),))])[STATIONS]
        assert np.allclose(stations - run.hook_stations_b_ft, [np.zeros(3), ds]), stations
        moved, declared = rp.flight_for(stations), rp.flight
        assert np.allclose(moved.r_e_ft[:, 0], declared.r_e_ft[:, 0])
        for i in (0, len(moved.r_e_ft) // 2, len(moved.r_e_ft) - 1):
            tt = min(i * run.cfg.sim.dt_s, float(run.t_s[-1] - run.t_s[0]))
            R = dcm_l_to_e(*(np.interp(tt, run.t_s - run.t_s[0], np.unwrap(run.channels[f"ac_{a}"]) if a == "psi"
                                       else run.channels[f"ac_{a}"]) for a in ("psi", "theta", "phi")))
            assert np.allclose(moved.r_e_ft[i, 1] - declared.r_e_ft[i, 1], R @ ds, atol=2e-3), (axis, i)


def test_the_per_window_start_basis_projects_as_the_whole_records_svd():
    """A windowed flight's initial-state sensitivities are block-diagonal (a window's samples change only with its
    own start): the per-window SVD bases project a residual exactly as the SVD of the whole N C x (states x
    windows) matrix, the rank cut (relative to the largest singular value of all) included."""
    from conex_jsb.validation.attribution import Frame
    rng = np.random.default_rng(4)
    n, c = 90, 3
    windows = [(0, 30), (30, 60), (60, 90)]
    frame = object.__new__(Frame)
    frame._windows, frame.w = windows, rng.uniform(0.5, 2.0, c)
    sens = [(w, i, rng.normal(size=(i1 - i0, c)) * (1e-9 if i == 4 else 1.0))   # one state without signal
            for w, (i0, i1) in enumerate(windows) for i in range(5)]
    frame._basis(sens)
    dense = np.zeros((n * c, len(sens)))
    for j, (w, _, d) in enumerate(sens):
        i0, i1 = windows[w]
        dense[i0 * c:i1 * c, j] = (d * np.sqrt(frame.w)).ravel()
    u, s, _ = np.linalg.svd(dense, full_matrices=False)
    q = u[:, s > 1e-6 * s[0]]
    r = rng.normal(size=(n, c))
    want = (r.ravel() - q @ (q.T @ r.ravel())).reshape(n, c)
    assert frame.rank == q.shape[1] == 12
    np.testing.assert_allclose(frame.project(r), want, atol=1e-12)


def test_the_replayers_fitted_starts_are_restored_after_a_trial():
    """``Replayer.starts_kept``: the fitted starts as on entry come back on exit (a candidate's own-start refit),
    or only when the block fails (``on_error_only``: a start-fit round that left the model's reach)."""
    rp = object.__new__(Replayer)
    rp.start_correction, rp.window_starts, rp.window_ref_eq, rp._held = np.zeros(N_STATES), None, None, {}
    with rp.starts_kept():
        rp.start_correction = rp.start_correction + 1.0
        rp.window_starts = np.ones((2, N_STATES))
        rp._held[0] = np.ones(3)   # the held start refinement of the trial's model
    assert not rp.start_correction.any() and rp.window_starts is None and rp._held == {}
    with rp.starts_kept(on_error_only=True):
        rp.start_correction = rp.start_correction + 2.0
    assert np.all(rp.start_correction == 2.0)
    with pytest.raises(RuntimeError), rp.starts_kept(on_error_only=True):
        rp.start_correction = rp.start_correction + 3.0
        raise RuntimeError("diverged")
    assert np.all(rp.start_correction == 2.0)
