"""The batch path is the one-by-one path over many runs: the same trajectories as simulate_tunnel, bit for bit
(one stepping loop, ``simulate_tunnel`` being a batch of one: each run's floating-point operations are the same
and in the same order whatever its companions, numba compiles without fast-math, so no reassociation or fused
multiply-add differs between a SIMD lane and a scalar run), the same divergence verdicts; runs in a batch do not
affect each other, a diverging run is masked, split over threads changes nothing."""

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.load.model import OUTPUT_NAMES
from conex_jsb.sim.batch import BatchRun, run_batch
from conex_jsb.sim.inputs import AirspeedSchedule, HookInput
from conex_jsb.sim.run import SimulationDiverged, simulate_tunnel
from conex_jsb.units import kt_to_fps

DUR, DT = 8.0, 0.01


def _cases():
    return [
        (load_config("conex-2k"), AirspeedSchedule(kt_to_fps(78.0)), HookInput(), {"psi_rad": 0.05}),
        (load_config("conex-4k", overrides={"rig.cable_length_ft": 12.0, "cable.model": "linear"}),
         AirspeedSchedule(kt_to_fps(40.0), kt_to_fps(110.0), 0.0, DUR), HookInput(), {}),
        (load_config("conex-2k", overrides={"cable.model": "hysteretic", "aero.model": "static"}),
         AirspeedSchedule(kt_to_fps(91.0)), HookInput(kind="doublet", start_s=1.0, amplitude_ft=0.5), {"y_ft": 0.5}),
    ]


def test_batch_matches_one_by_one():
    cases = _cases()
    n = int(round(DUR / DT))
    t = np.arange(n + 1) * DT
    runs = [BatchRun(cfg, sch(t), inp(t), pert) for cfg, sch, inp, pert in cases]
    # a companion that diverges early: masked, it must not disturb the others
    bad = BatchRun(load_config("conex-2k", overrides={"sim.max_rate_radps": 0.02}), runs[0].airspeed_steps_fps,
                   runs[0].y_cmd_steps_ft, {"psi_rad": 0.05})
    res = run_batch(runs[:2] + [bad] + runs[2:], DT, DUR, 1, OUTPUT_NAMES)
    assert list(res.status) == [0, 0, 2, 0]
    for k, (cfg, sch, inp, pert) in zip((0, 1, 3), cases):
        ref = simulate_tunnel(cfg, sch, DUR, inp, pert)
        np.testing.assert_array_equal(res.t_s, ref.t_s)
        np.testing.assert_array_equal(res.outputs[k], ref.outputs, err_msg=f"batch run {k} vs simulate_tunnel")
        np.testing.assert_array_equal(res.final_states[k], ref.states[-1])
    threaded = run_batch(runs[:2] + [bad] + runs[2:], DT, DUR, 1, OUTPUT_NAMES, threads=2)
    np.testing.assert_array_equal(threaded.outputs, res.outputs)
    # a run's result does not depend on its batch companions
    alone = run_batch(runs[1:2], DT, DUR, 5, ("psi_rad", "T1_lb"))
    np.testing.assert_array_equal(alone.outputs[0], res.outputs[1][::5][:, [OUTPUT_NAMES.index("psi_rad"),
                                                                             OUTPUT_NAMES.index("T1_lb")]])


def test_divergence_is_reported_per_run_like_simulate_tunnel():
    cfg_bad = load_config("conex-2k", overrides={"sim.max_rate_radps": 0.02})
    cfg_ok = load_config("conex-2k")
    n = int(round(DUR / DT))
    v = np.full(n + 1, kt_to_fps(78.0))
    runs = [BatchRun(cfg_ok, v, np.zeros(n + 1), {"psi_rad": 0.05}),
            BatchRun(cfg_bad, v, np.zeros(n + 1), {"psi_rad": 0.05})]
    res = run_batch(runs, DT, DUR, 10, ("psi_rad",))
    assert list(res.status) == [0, 2]
    with pytest.raises(SimulationDiverged) as info:
        simulate_tunnel(cfg_bad, AirspeedSchedule(v[0]), DUR, perturb={"psi_rad": 0.05})
    assert res.t_fail_s[1] == pytest.approx(info.value.t_s)
    assert "diverged" in res.errors[1] and res.errors[0] == ""
    assert np.isfinite(res.outputs[0]).all()
    k_fail = int(res.t_fail_s[1] / DT) // 10
    assert np.isnan(res.outputs[1][k_fail + 1:]).all()
