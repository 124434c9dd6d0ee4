"""The yaw-rate damper flies on the aircraft through the one closed-loop driver (FlightLoop's stages, as in
the tunnel): the load flies its command, which is -K r of the yaw rate measured at the step."""

import pytest

from conex_jsb.config import load_config
from conex_jsb.control import yaw_damper
from conex_jsb.control.registry import ControllerSet
from conex_jsb.host.flight import FlightLoop, fly_with_load


def test_the_flight_loop_flies_the_yaw_damper():
    cfg = load_config("conex-2k")
    fdm, _, sl = fly_with_load(60.0, cfg=cfg, n_sub=1, iterations=1)
    sl.perturb({"psi_rad": 0.05})
    s = yaw_damper.settings(cfg, on_s=0.0)
    loop = FlightLoop(fdm, sl, cfg, ControllerSet(yaw_damper=s))
    assert set(loop.parameters.names()) == {p.name for p in yaw_damper.SPEC.all_params}
    seen = []

    def sample(k):
        if k:
            seen.append((loop.measurements[yaw_damper.MEASUREMENT], loop.signals(), sl.y_cmd_ft,
                         loop.stages.switches()[yaw_damper.ON]))

    assert loop.run(240, sample) is None                                   # 2 s at JSBSim's 120 Hz
    assert all(on == 1.0 for *_, on in seen)
    for r, sig, flown, _ in seen:
        assert sig["yrd_input_radps"] == r and sig[yaw_damper.COMMAND] == flown
    settled = [(r, sig[yaw_damper.COMMAND]) for r, sig, _, _ in seen[len(seen) // 2:]]
    assert any(abs(y) > 1e-4 for _, y in settled)
    for r, y in settled:        # the rate limit let go after the switch-on: the command is the law's
        assert y == pytest.approx(-s.gain_ft_per_radps * r, rel=1e-9, abs=1e-12)
