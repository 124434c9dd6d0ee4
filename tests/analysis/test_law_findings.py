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
    """Table 1 in full-scale seconds (its fast printed pole; read in model-scale seconds, as the default does, the
    pole is sqrt(11) slower and the default step integrates it)."""
    from helpers import ROOT
    cfg = load_config("conex-2k", config_file=ROOT / "configs" / "unsteady-yaw-full-scale-linear.toml")
    printed = printed_eq5(cfg)
    assert printed.aero.unsteady_yaw.scaling == "printed" and printed.sim.dt_s == PRINTED_EQ5_DT_S
    assert printed_eq5(cfg.replace({"sim.dt_s": 0.001})).sim.dt_s == 0.001   # never coarser than asked
    row = lco_run(printed, 80.0, duration_s=60.0, window_s=20.0)
    assert all(math.isfinite(row["amplitude_deg"][q]) for q in ("psi", "phi"))
    with pytest.raises(SimulationDiverged):   # why the step is smaller: the fast real pole of the printed filter
        lco_run(cfg.replace({"aero.unsteady_yaw.scaling": "printed"}), 80.0, duration_s=5.0, window_s=2.0)


def _roll_yaw(cfg, airspeed_kt):
    return find_mode(modes(linearize(cfg, airspeed_kt)), "roll-yaw coupled")


def test_the_lag_is_the_only_destabilising_term_and_model_scale_seconds_give_the_papers_growth():
    """On the default's values: the static yaw moment alone damps the roll-yaw mode at 91 kt; eqs. (4)-(5) with
    Table 1 in full-scale seconds (configs/unsteady-yaw-full-scale-linear.toml) damp it less; read in model-scale
    seconds, as the default does, they put it within the paper's aims (0.342 +- 0.10, 4.40 +- 15 %), unstable from
    between 60 and 70 kt."""
    from helpers import ROOT
    cfg = load_config("conex-2k")
    static = _roll_yaw(cfg.replace({"aero.model": "static"}), 91.0).real_rad_s
    full = _roll_yaw(load_config("conex-2k", config_file=ROOT / "configs" / "unsteady-yaw-full-scale-linear.toml"),
                     91.0).real_rad_s
    hyp = _roll_yaw(cfg, 91.0)
    assert static < -0.1 < full < 0.0 < hyp.real_rad_s                  # measured -0.161, -0.034, +0.307
    assert abs(hyp.real_rad_s - 0.342) <= 0.10 and abs(hyp.imag_rad_s - 4.40) <= 0.15 * 4.40   # 0.307, 4.04
    assert _roll_yaw(cfg, 60.0).real_rad_s < 0.0 < _roll_yaw(cfg, 70.0).real_rad_s              # onset 65.2 kt
