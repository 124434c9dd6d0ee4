"""The ACH designed where it flies: on the linear model of the coupled aircraft + autopilot + load
(conex_jsb.host.linearize), with the design tools of conex_jsb.control (margins, poles, root locus, schedule).

The plant is the channel ``y_cmd_ft -> phi_rad`` (the load's roll, as the flight loop measures it) of the coupled
model without its neutral along/cross-track translation (``CoupledLinearModel.design_sys``). The schedule's
objective is the smallest damping ratio among the closed-loop poles the hook can move: the longitudinal modes of
aircraft and load have residues below 1e-9 of the lateral ones in this channel (symmetric trim) and sit at
damping ratios near 0.04 that no lateral gain changes; counted, they flatten the objective and the search
returns arbitrary gains (measured: zeta jumping 0.77 -> 1.49 -> 1.40 between 70, 80 and 90 kt).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from conex_jsb.analysis.plots import pyplot, save_figure
from conex_jsb.config import Config
from conex_jsb.units import rad_to_deg


def design_ach_flight(cfg: Config, airspeed_kt: float, settings=None, kind: str = "lagged-roll"):
    """Margins and closed-loop poles (conex_jsb.control.design.AchAnalysis) of ``settings`` (default: the flight
    schedule's gains at ``airspeed_kt``) on the coupled model; returns (analysis, coupled model)."""
    from conex_jsb.control.design import design_ach
    from conex_jsb.control.ach import flight_schedule_settings
    from conex_jsb.host.linearize import linearize_flight
    if settings is None:
        sched = flight_schedule_settings(cfg)
        settings = sched.base.with_gains(*sched.schedule.gains_at(airspeed_kt))
    lm = linearize_flight(float(airspeed_kt), cfg)
    a = design_ach(cfg, airspeed_kt, kind, settings=settings, linear=lm.design_sys)
    a.notes.append("plant: coupled aircraft + autopilot + load, y_cmd_ft -> " + settings.measurement)
    return a, lm


def design_flight_schedule(cfg: Config, airspeeds_kt: Sequence[float] | None = None, kind: str = "lagged-roll",
                           progress: Callable[[str, int, int], None] | None = None):
    """(K, zeta, omega) of eq. (6) per airspeed on the coupled models (default breakpoints: the stored flight
    schedule's). Returns (GainSchedule, the coupled models)."""
    from conex_jsb.control.ach import flight_schedule
    from conex_jsb.control.schedule import design_schedule
    from conex_jsb.host.linearize import linearize_flight
    speeds = list(airspeeds_kt) if airspeeds_kt is not None else flight_schedule(cfg).airspeeds_kt
    models = []
    for i, v in enumerate(speeds):        # trim with the load, then linearize: ~1-2 s each
        models.append(linearize_flight(float(v), cfg))
        if progress is not None:
            progress("linearize", i + 1, len(speeds))
    sched = design_schedule(cfg, kind, speeds, [m.design_sys for m in models], reachable_only=True,
                            progress=None if progress is None else lambda i, n: progress("design", i, n))
    return sched, models


def schedule_toml(schedule, kind: str = "lagged-roll") -> str:
    """The ``[controllers.ach_flight]`` section for presets/controllers.toml, with its provenance. Only the
    feasible designs become breakpoints (the block holds the end gains beyond them); the others are named."""
    def fmt(vals, nd):
        return "[" + ", ".join(f"{v:.{nd}f}" for v in vals) + "]"
    rows = [(v, e) for v, e in zip(schedule.airspeeds_kt, schedule.designs) if e.feasible]
    left = [f"{v:g} kt" for v, e in zip(schedule.airspeeds_kt, schedule.designs) if not e.feasible]
    if len(rows) < 2:
        raise ValueError(f"only {len(rows)} feasible design(s): no schedule to store")
    d = [e for _, e in rows]
    note = f"\n# no admissible design at {', '.join(left)}: held at the last breakpoint's gains" if left else ""
    return (f"[controllers.ach_flight]          # calibrated: designed on the coupled aircraft + load linear model by\n"
            f"                                  # 'conex-jsb design-ach --flight --schedule' (conex_jsb/host/ach_design.py)"
            f"{note}\n"
            f'structure = "{kind}"\n'
            f"airspeeds_kt = {fmt([v for v, _ in rows], 1)}\n"
            f"k_ft_per_rad = {fmt([e.k_ft_per_rad for e in d], 2)}\n"
            f"zeta = {fmt([e.zeta for e in d], 3)}\n"
            f"omega_rad_s = {fmt([e.omega_rad_s for e in d], 3)}\n")


def root_locus_figure(settings, model, path):
    """Root locus of eq. (6) over K (zeta, omega of ``settings``) on the coupled plant, written to ``path``."""
    plt = pyplot()
    from conex_jsb.control.design import ach_plant, root_locus
    plant = ach_plant(model.design_sys, settings.measurement)
    gains = np.geomspace(0.5, 200.0, 120)
    rl = root_locus(settings, plant, gains)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    sc = None
    for col in range(rl.shape[1]):
        sc = ax.scatter(rl[:, col].real, rl[:, col].imag, c=np.log10(gains), s=4, cmap="viridis")
    ol = plant.poles()
    ax.plot(ol.real, ol.imag, "rx", label="open loop")
    k = settings.k_ft_per_rad
    cl = root_locus(settings, plant, [k])[0]
    ax.plot(cl.real, cl.imag, "ko", mfc="none", label=f"K = {k:.1f} ft/rad")
    ax.set_xlim(-3.0, 1.0)
    ax.set_ylim(-0.5, 20.0)
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("real, rad/s")
    ax.set_ylabel("imaginary, rad/s")
    ax.set_title(f"ACH root locus on the coupled aircraft + load at {model.airspeed_kt:g} kt "
                 f"(zeta = {settings.zeta:.2f}, omega = {settings.omega_rad_s:.2f} rad/s)", fontsize=10)
    fig.colorbar(sc, ax=ax, label="log10 K (ft/rad)")
    ax.legend(loc="upper left")
    return save_figure(fig, path)


def bode_figure(settings, model, path):
    """Bode plot of the loop L = C P at the model's airspeed, coupled plant beside the isolated load's."""
    plt = pyplot()
    from conex_jsb.control.design import ach_plant, loop_tf
    w = np.logspace(-1.5, 1.6, 600)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    curves = [("coupled aircraft + load", model.design_sys, settings, "tab:blue")]
    if model.isolated is not None:
        curves.append(("isolated load (flight hook geometry)", model.isolated.sys, settings, "tab:orange"))
    for label, sys, s, color in curves:
        resp = np.asarray(loop_tf(s, ach_plant(sys, s.measurement))(1j * w)).reshape(-1)
        a1.semilogx(w, 20 * np.log10(np.abs(resp)), color=color, label=label)
        a2.semilogx(w, np.mod(rad_to_deg(np.angle(resp)), 360.0) - 360.0, ".", ms=1.5, color=color)  # (-360, 0]
    a1.axhline(0.0, color="0.6", lw=0.8)
    a1.set_ylabel("|L|, dB")
    a2.set_ylabel("phase L, deg (mod 360)")
    a2.axhline(-180.0, color="0.6", lw=0.8)
    a2.set_xlabel("frequency, rad/s")
    a1.set_title(f"ACH loop at {model.airspeed_kt:g} kt: K = {settings.k_ft_per_rad:.1f} ft/rad, "
                 f"zeta = {settings.zeta:.2f}, omega = {settings.omega_rad_s:.2f} rad/s", fontsize=10)
    a1.legend()
    return save_figure(fig, path)
