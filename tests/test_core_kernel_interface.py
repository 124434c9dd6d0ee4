"""The kernels' indices come from the tables by name: every output named like a state reads that state, and
the tensions and hook forces read what the derivative kernel computed (a swinging, off-equilibrium state)."""

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.load.equilibrium import static_equilibrium
from conex_jsb.load.model import IX, N_STATES, OUTPUT_NAMES, STATE_NAMES, LoadForces, LoadModel, system_derivs
from conex_jsb.units import kt_to_fps


def test_outputs_read_the_states_and_forces_they_are_named_after():
    model = LoadModel(load_config("conex-2k"))
    v = kt_to_fps(78.0)
    x = static_equilibrium(model, v)
    rng = np.random.default_rng(3)
    x += rng.normal(size=N_STATES) * np.array([s.scale for s in model.state_table])
    y_cmd = 0.3
    out = model.outputs(x, (y_cmd, v))
    shared = [n for n in OUTPUT_NAMES if n in STATE_NAMES]
    assert len(shared) == 13          # rates, attitude, velocity, position, forward hook
    for name in shared:
        assert out[name] == x[IX[name]], name
    assert out["y_cmd_ft"] == y_cmd and out["airspeed_fps"] == v
    tension, fh = np.zeros(4), np.zeros((2, 3))
    system_derivs(x, 0.0, model.inputs((y_cmd, v)), model.params, np.zeros(N_STATES), LoadForces(tension, fh))
    np.testing.assert_array_equal(out.tension_lb, tension)
    np.testing.assert_array_equal(out.hook_force_e_lb, fh)
    np.testing.assert_allclose([out["tau_fwd_g"], out["tau_rear_g"]], np.linalg.norm(fh, axis=1) / model.weight_lb,
                               rtol=1e-15)
