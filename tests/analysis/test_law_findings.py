"""The law-by-law findings of docs/paper-comparison.md ("Why the paper's limit cycle is missed"): eq. (5) as printed
needs a smaller step, and the time-base hypothesis of Table 1 reproduces the paper's linear roll-yaw picture."""

import math

import pytest

from conex_jsb.analysis.heldout import PRINTED_EQ5_DT_S, lco_run, printed_eq5
from conex_jsb.load.linearize import linearize
from conex_jsb.analysis.modes import find_mode, modes
from conex_jsb.config import load_config
from conex_jsb.sim.run import SimulationDiverged


def test_printed_eq5_is_integrated_with_the_smaller_step_and_the_default_step_diverges():
    cfg = load_config("conex-2k")
    printed = printed_eq5(cfg)
    assert printed.aero.unsteady_yaw.scaling == "printed" and printed.sim.dt_s == PRINTED_EQ5_DT_S
    assert printed_eq5(cfg.replace({"sim.dt_s": 0.001})).sim.dt_s == 0.001   # never coarser than asked
    row = lco_run(printed, 80.0, duration_s=60.0, window_s=20.0)
    assert all(math.isfinite(row["amplitude_deg"][q]) for q in ("psi", "phi"))
    with pytest.raises(SimulationDiverged):   # why the step is smaller: the fast real pole of the printed filter
        lco_run(cfg.replace({"aero.unsteady_yaw.scaling": "printed"}), 80.0, duration_s=5.0, window_s=2.0)


def _roll_yaw(cfg, airspeed_kt):
    return find_mode(modes(linearize(cfg, airspeed_kt)), "roll-yaw coupled")


def test_the_lag_is_the_only_destabilising_term_and_model_scale_seconds_would_give_the_papers_growth():
    """Static yaw moment alone: the roll-yaw mode is damped at 91 kt; eqs. (4)-(5) make it barely unstable;
    Table 1 read in model-scale seconds (configs/unsteady-yaw-model-scale-seconds.toml, nothing fitted) puts it
    within the paper's aims (0.342 +- 0.10, 4.40 +- 15 %) -- the hypothesis the docs report, not the default."""
    from helpers import ROOT
    cfg = load_config("conex-2k")
    static = _roll_yaw(cfg.replace({"aero.model": "static"}), 91.0).real_rad_s
    default = _roll_yaw(cfg, 91.0)
    hyp_cfg = load_config("conex-2k", config_file=ROOT / "configs" / "unsteady-yaw-model-scale-seconds.toml")
    hyp = _roll_yaw(hyp_cfg, 91.0)
    assert static < -0.05 < 0.0 < default.real_rad_s < 0.1           # measured -0.076, +0.026
    assert abs(hyp.real_rad_s - 0.342) <= 0.10 and abs(hyp.imag_rad_s - 4.40) <= 0.15 * 4.40   # 0.310, 3.94
    assert _roll_yaw(hyp_cfg, 50.0).real_rad_s < 0.0 < _roll_yaw(hyp_cfg, 65.0).real_rad_s      # onset 56.4 kt
