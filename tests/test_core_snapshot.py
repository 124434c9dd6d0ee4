"""Self-regression snapshots of a tunnel run. Regenerate only on purpose, saying why:

    CONEX_REGEN_SNAPSHOTS=1 CONEX_REGEN_REASON="..." .venv/bin/python -m pytest tests/test_core_snapshot.py

The reason, the date and the library versions are written into the file's ``_regenerated`` entry.
The reference preset keeps the model before the joint calibration; the calibrated default has its own file.

Tolerance: each channel to 1e-12 of its peak |value| over the run (a relative tolerance per sample is meaningless
at the angles' zero crossings). Measured on this machine: two runs, a fresh numba cache and NUMBA_DISABLE_JIT=1
all agree bitwise; the reference file written in another environment differed by at most 3.0e-14 of a channel's
peak (present from the first sample, the initial equilibrium, with the code of that day too); a 1e-12 relative
change of the weight, cable length or cd_x moves some channel by 2.9e-12 to 2.2e-11 of its peak.
"""

import datetime
import json
import os
import platform
from pathlib import Path

import numba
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
REL_TO_PEAK = 1e-12


def _run(load, **overrides):
    cfg = load_config(load, overrides={"cable.model": "hysteretic", "sim.sample_rate_hz": 2.0, **overrides})
    sweep = HookInput("sweep", start_s=1.0, amplitude_ft=0.5, sweep_omega_start_rad_s=0.5,
                      sweep_omega_end_rad_s=8.0, sweep_duration_s=12.0)
    run = simulate_tunnel(cfg, AirspeedSchedule(kt_to_fps(91.0)), 15.0, sweep, {"psi_rad": 0.03})
    return {name: run.output(name) for name in CHANNELS}


def _regenerate(snap: Path, got: dict) -> None:
    reason = os.environ.get("CONEX_REGEN_REASON", "").strip()
    if not reason:
        pytest.fail("CONEX_REGEN_SNAPSHOTS=1 needs CONEX_REGEN_REASON: why the snapshot is regenerated")
    meta = {"reason": reason, "date": datetime.date.today().isoformat(), "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__, "machine": platform.machine()}
    snap.write_text(json.dumps({"_regenerated": meta, **{k: v.tolist() for k, v in got.items()}}, indent=1))


def _compare(got: dict, snap: Path, what: str) -> None:
    want = {k: np.array(v) for k, v in json.loads(snap.read_text()).items() if not k.startswith("_")}
    atol = {k: REL_TO_PEAK * float(np.max(np.abs(v))) for k, v in want.items()}
    assert_channels_close(got, want, atol=atol, what=what)


@pytest.mark.parametrize("load", list(CASES))
def test_tunnel_run_matches_snapshot(load):
    snap = CASES[load]
    got = _run(load)
    if os.environ.get("CONEX_REGEN_SNAPSHOTS") == "1":
        _regenerate(snap, got)
    _compare(got, snap, f"snapshot {snap.stem} ({load})")


def test_snapshot_comparison_catches_a_1e12_change():
    """The tolerance is tight enough: the weight 1e-12 heavier fails (measured 4.3e-12 of tau_rear_g's peak)."""
    load = "conex-2k-reference"
    got = _run(load, **{"load.weight_lb": load_config(load).load.weight_lb * (1.0 + 1e-12)})
    with pytest.raises(AssertionError, match="out of tolerance"):
        _compare(got, CASES[load], "perturbed")
