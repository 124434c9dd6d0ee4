"""Self-regression snapshots of a tunnel run. Regenerate only on purpose:

    CONEX_REGEN_SNAPSHOTS=1 .venv/bin/python -m pytest tests/test_core_snapshot.py

The reference preset keeps the snapshot of the model before the joint calibration (the file is unchanged
since then: the reference preset reproduces it); the calibrated default has its own.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from conex_jsb.config import load_config
from conex_jsb.sim.inputs import AirspeedSchedule, HookInput
from conex_jsb.sim.run import simulate_tunnel
from conex_jsb.units import kt_to_fps
from helpers import assert_channels_close

SNAPS = Path(__file__).parent / "snapshots"
CASES = {"conex-2k-reference": SNAPS / "tunnel_91kt_sweep_hysteretic.json",
         "conex-2k": SNAPS / "tunnel_91kt_sweep_hysteretic_calibrated.json"}
CHANNELS = ("phi_rad", "theta_rad", "psi_rad", "tau_fwd_g", "tau_rear_g", "T1_lb", "T3_lb", "y_hook_fwd_ft",
            "phi_fwd_rad", "theta_rear_rad")


def _run(load):
    cfg = load_config(load, overrides={"cable.model": "hysteretic", "sim.sample_rate_hz": 2.0})
    sweep = HookInput("sweep", start_s=1.0, amplitude_ft=0.5, sweep_omega_start_rad_s=0.5,
                      sweep_omega_end_rad_s=8.0, sweep_duration_s=12.0)
    run = simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(91.0)), 15.0, sweep, {"psi_rad": 0.03})
    return {name: run.output(name).tolist() for name in CHANNELS}


@pytest.mark.parametrize("load", list(CASES))
def test_tunnel_run_matches_snapshot(load):
    snap = CASES[load]
    got = _run(load)
    if os.environ.get("CONEX_REGEN_SNAPSHOTS") == "1":
        snap.write_text(json.dumps(got, indent=1))
    want = json.loads(snap.read_text())
    scale = {k: 1e-6 * max(1.0, float(np.max(np.abs(v)))) for k, v in want.items()}
    assert_channels_close({k: np.array(v) for k, v in got.items()}, {k: np.array(v) for k, v in want.items()},
                          atol=scale, what=f"snapshot {snap.stem} ({load})")
