"""The one closed-loop driver: any ordered list of registered controllers, hook stages adding up, at most one
stage on the rear cables, and a controller the registry does not know refused by name."""

import numpy as np
import pytest

from conex_jsb.config import ConfigError, load_config
from conex_jsb.control.registry import BY_KEY, CONTROLLERS, ControllerSet
from conex_jsb.sim.stages import HOOK_LATERAL, REAR_LENGTH, Stages
from conex_jsb.control.signals import SWITCHES, TELEMETRY_SIGNALS
from conex_jsb.sim.closed_loop import simulate_closed_loop
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.units import kt_to_fps


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def test_every_registered_controller_flies_together_and_the_hook_commands_add_up(cfg):
    ctl = ControllerSet(**{s.key: s.settings(cfg, on_s=0.5) for s in CONTROLLERS})
    r = simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(78.0)), 3.0, ctl, perturb={"psi_rad": 0.05})
    hook = [s.command.name for s in CONTROLLERS if s.output == HOOK_LATERAL]
    assert len(hook) >= 2                                 # the ACH and the yaw-rate damper
    np.testing.assert_allclose(r.output("y_cmd_ft"), sum(r.signal(n) for n in hook), rtol=1e-12, atol=1e-15)
    assert all(np.any(r.signal(n) != 0.0) for n in hook)
    assert list(r.meta["controllers"]) == [s.key for s in CONTROLLERS]
    assert set(TELEMETRY_SIGNALS) == {n for s in CONTROLLERS for n in (s.command.name, s.on.name)}
    assert [label for _, label in SWITCHES] == [s.label for s in CONTROLLERS]


def test_two_rear_length_stages_and_an_unknown_controller_are_refused(cfg):
    rear = next(s for s in CONTROLLERS if s.output == REAR_LENGTH)
    block = rear.settings(cfg).make_block(0.01, cfg)
    with pytest.raises(ConfigError, match="command the rear cables' length .* allowed: at most one"):
        Stages([block, rear.settings(cfg).make_block(0.01, cfg)])
    with pytest.raises(ConfigError, match=f"controller 'winch' is unknown; allowed: {', '.join(BY_KEY)}"):
        ControllerSet(winch=object())
