"""The yaw-rate damper, a controller added as one module and its preset section: on the linear model it moves
the weakest oscillatory mode at 78 kt (the LCO's airspeed) from unstable to damped; in the nonlinear tunnel the yaw oscillation decays
where the open loop's holds; its parameters are the ground station's like the others'."""

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.control import yaw_damper
from conex_jsb.control.params import PARAMS, ControllerParameters, ParameterError
from conex_jsb.control.registry import ControllerSet
from conex_jsb.load.linearize import OUTPUTS, linearize
from conex_jsb.sim.closed_loop import simulate_closed_loop
from conex_jsb.sim.inputs import AirspeedSchedule
from conex_jsb.units import kt_to_fps

AIRSPEED_KT = 78.0            # the tunnel's roll-yaw LCO (docs/model.md; controllers.toml's settling_s is measured here)
OSCILLATORY_IMAG_RAD_S = 0.05


@pytest.fixture(scope="module")
def cfg():
    return load_config("conex-2k")


def _min_damping(a):
    e = np.linalg.eigvals(a)
    osc = e[e.imag > OSCILLATORY_IMAG_RAD_S]
    return float(np.min(-osc.real / np.abs(osc)))


def test_the_damper_damps_the_weakest_mode_of_the_linear_model(cfg):
    """Closed form: ``u = -K r`` on the linear model, ``A_cl = A - K B C_r``; the preset's gain turns the open
    loop's unstable oscillatory mode into a damped one. The damper's limits do not act on a linear model."""
    lm = linearize(cfg, AIRSPEED_KT)
    a, b, c, _ = lm.abcd
    s = yaw_damper.settings(cfg)
    c_r = c[OUTPUTS.index(yaw_damper.MEASUREMENT)][None, :]
    open_loop, closed = _min_damping(a), _min_damping(a - s.gain_ft_per_radps * b @ c_r)
    assert open_loop < 0.0 < closed, (open_loop, closed)


def test_the_damper_makes_the_tunnels_yaw_oscillation_decay(cfg):
    """The nonlinear tunnel from a 0.1 rad yaw: with the damper on from the start the psi amplitude falls from
    the first 10 s to the last, where the open loop's holds in its LCO."""
    sched = AirspeedSchedule(kt_to_fps(AIRSPEED_KT))
    ctl = ControllerSet(yaw_damper=yaw_damper.settings(cfg, on_s=0.0))
    damped = simulate_closed_loop(cfg, sched, 60.0, ctl, perturb={"psi_rad": 0.1})
    opened = simulate_closed_loop(cfg, sched, 60.0, ControllerSet(), perturb={"psi_rad": 0.1})

    def amp(r, t0, t1):
        m = (r.t_s >= t0) & (r.t_s < t1)
        return 0.5 * np.ptp(r.output("psi_rad")[m])

    assert amp(damped, 50, 60) < 0.5 * amp(damped, 0, 10), (amp(damped, 0, 10), amp(damped, 50, 60))
    assert amp(damped, 50, 60) < 0.5 * amp(opened, 50, 60), (amp(opened, 50, 60), amp(damped, 50, 60))
    y = damped.signal(yaw_damper.COMMAND)
    assert np.max(np.abs(y)) <= yaw_damper.settings(cfg).travel_limit_ft
    assert np.allclose(damped.output("y_cmd_ft"), y)      # no other hook input: the load flies its command


def test_its_parameters_are_the_ground_stations(cfg):
    block = yaw_damper.settings(cfg, on_s=1e6).make_block(0.01, cfg)
    p = ControllerParameters(block)
    assert set(p.names()) == {"YRD_ENABLE", "YRD_GAIN", "YRD_TRAVEL", "YRD_RATE"} <= {q.name for q in PARAMS}
    assert p.get("YRD_GAIN") == block.settings.gain_ft_per_radps and p.get("YRD_ENABLE") == 0.0
    with pytest.raises(ParameterError, match=r"YRD_TRAVEL=-1 refused; allowed \(0, 100\]"):
        p.set("YRD_TRAVEL", -1.0)
    old = p.get("YRD_GAIN")
    assert p.set("YRD_GAIN", 2.0) == (old, 2.0) and block.settings.gain_ft_per_radps == 2.0
    p.set("YRD_ENABLE", 1.0)
    cmd = block.step(0.01, {"t_s": 0.0, yaw_damper.MEASUREMENT: 0.1})
    assert cmd == pytest.approx(-min(0.2, block.settings.rate_limit_ft_s * 0.01))   # at the rate limit
