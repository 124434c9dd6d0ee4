"""Figures for docs/controllers.md: the paper's Fig. 23 case (150 kt) and the 91 kt switch-on.

``python -m conex_jsb.analysis.controller_figures OUT_DIR`` writes ``controllers_150kt.png`` and ``controllers_91kt.png``
and prints the amplitudes it measured. (Plotting and files live here, outside the controller blocks.)
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..config import load_config
from ..control.registry import ControllerSet
from ..sim.closed_loop import simulate_closed_loop
from ..sim.inputs import AirspeedSchedule
from ..units import kt_to_fps, rad_to_deg
from ..control.ach import ach_settings
from ..control.cable_length import cable_length_settings
from .heldout import amplitude_deg
from .plots import pyplot, save_figure

OMEGA_RAISED_150KT_RAD_S = 4.0   # the paper's "slightly raised" lag frequency is not given; our choice


def case_150kt(cfg, duration_s=160.0, clc_on_s=40.0, ach_on_s=100.0):
    ach = ach_settings(cfg, "lagged-roll", on_s=ach_on_s)
    ach = ach.with_gains(ach.k_ft_per_rad, ach.zeta, OMEGA_RAISED_150KT_RAD_S)
    ctl = ControllerSet(ach=ach, cable_length=cable_length_settings(cfg, on_s=clc_on_s))
    return simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(150.0)), duration_s, ctl, perturb={"psi_rad": 0.05})


def case_91kt(cfg, schedule, duration_s=150.0, on_s=90.0):
    """The paper's gains and ``schedule`` (a GainSchedule), each switched on at ``on_s`` into the 91 kt LCO."""
    from ..control.ach import ScheduledAchSettings
    base = ach_settings(cfg, "lagged-roll", on_s=on_s)
    return {label: simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(91.0)), duration_s, ControllerSet(ach=ach),
                                        perturb={"psi_rad": 0.05})
            for label, ach in (("paper gains", base), ("schedule", ScheduledAchSettings(base, schedule)))}


def main(argv=None) -> int:
    plt = pyplot()
    from ..control.schedule import design_schedule
    out = Path((argv or sys.argv[1:] or ["docs"])[0])
    cfg = load_config()
    r = case_150kt(cfg)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for n in ("psi_rad", "phi_rad", "theta_rad"):
        ax[0].plot(r.t_s, rad_to_deg(r.output(n)), lw=0.7, label=n.split("_")[0])
    ax[0].set_ylabel("attitude, deg")
    ax[0].legend(loc="upper right")
    ax[1].plot(r.t_s, r.output("tau_fwd_g"), lw=0.7, label="tau_fwd")
    ax[1].plot(r.t_s, r.output("tau_rear_g"), lw=0.7, label="tau_rear")
    ax[1].set_ylabel("hook force, g")
    ax[1].legend(loc="upper right")
    ax[2].plot(r.t_s, r.signal("clc_length_rear_ft"), lw=0.9)
    ax[2].set_ylabel("rear cable L0, ft")
    ax[3].plot(r.t_s, r.output("y_cmd_ft"), lw=0.7)
    ax[3].set_ylabel("Y_cmd, ft")
    ax[3].set_xlabel("t, s")
    for a in ax:
        a.axvline(40, color="k", ls=":", lw=0.8)
        a.axvline(100, color="k", ls="--", lw=0.8)
    fig.suptitle("2K CONEX at 150 kt: cable-length control on at 40 s, ACH (omega 4.0) on at 100 s")
    save_figure(fig, out / "controllers_150kt.png")
    for t0 in (30, 90, 150):
        print(f"150 kt [{t0}-{t0 + 10}] s: psi {amplitude_deg(r, 'psi_rad', t0, t0 + 10):.2f} deg, "
              f"phi {amplitude_deg(r, 'phi_rad', t0, t0 + 10):.2f} deg, "
              f"tau_fwd {r.output('tau_fwd_g')[(r.t_s >= t0) & (r.t_s < t0 + 10)].mean():.3f} g, "
              f"tau_rear {r.output('tau_rear_g')[(r.t_s >= t0) & (r.t_s < t0 + 10)].mean():.3f} g, "
              f"L0_rear {r.signal('clc_length_rear_ft')[(r.t_s >= t0) & (r.t_s < t0 + 10)].mean():.2f} ft")
    runs = case_91kt(cfg, design_schedule(cfg, airspeeds_kt=[78.0, 91.0, 105.0]))
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for label, run in runs.items():
        ax[0].plot(run.t_s, rad_to_deg(run.output("psi_rad")), lw=0.7, label=label)
        ax[1].plot(run.t_s, rad_to_deg(run.output("phi_rad")), lw=0.7, label=label)
        ax[2].plot(run.t_s, run.output("y_cmd_ft"), lw=0.7, label=label)
    for a, lab in zip(ax, ("psi, deg", "phi, deg", "Y_cmd, ft")):
        a.set_ylabel(lab)
        a.axvline(90, color="k", ls=":", lw=0.8)
    ax[0].legend(loc="upper right")
    ax[2].set_xlabel("t, s")
    fig.suptitle("2K CONEX at 91 kt: lagged-roll ACH on at 90 s")
    save_figure(fig, out / "controllers_91kt.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
