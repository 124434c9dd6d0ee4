"""FlightLoop.run, the one flight loop of `conex-jsb fly`, the sweep (fixed speed and ramp) and the regression:
what its callbacks see and how it stops at a diverging step."""

import math

from conex_jsb.host.flight import FlightLoop, StepFailure, fly_with_load


def test_flight_loop_samples_every_state_and_stops_at_a_diverged_step():
    fdm, _, sl = fly_with_load(60.0, n_sub=1, iterations=1)
    loop = FlightLoop(fdm, sl, sl.cfg)
    dt, t0 = fdm.dt_s, fdm.get("sim_time_s")
    seen, progress = [], []
    assert loop.run(12, lambda k: seen.append((k, fdm.get("sim_time_s") - t0)), progress.append,
                    progress_every_s=4 * dt) is None
    assert [k for k, _ in seen] == list(range(13))            # before each step, then after the last
    assert all(abs(t - k * dt) < 1e-9 for k, t in seen)
    assert [round(p / dt) for p in progress] == [4, 8, 12]
    assert abs(loop.t_s - 12 * dt) < 1e-12
    sl.perturb({"r_radps": 1e154})                             # the load's yaw rate overflows at once
    seen.clear()
    stopped = loop.run(5, seen.append)
    assert isinstance(stopped, StepFailure) and isinstance(stopped.error, FloatingPointError)
    assert seen == [0] and abs(stopped.t_s - 12 * dt) < 1e-12 and abs(loop.t_s - 12 * dt) < 1e-12
    assert "diverged" in stopped.reason() and len(stopped.reason()) <= 300 and "\n" not in stopped.reason()
    assert all(math.isfinite(v) for v in sl.x)                 # the state before the failed step is kept
