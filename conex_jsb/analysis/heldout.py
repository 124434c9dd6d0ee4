"""The held-out checks of a calibration split file (``[held_out]`` of ``calibration_split_revised.toml``, the
split the default presets are fitted on, or of the earlier ``calibration_split.toml``): the paper's
numbers a calibration never fits, measured on a model and judged by the file's aims.

Each check returns a :class:`HeldOut` with the measured number(s), the aim and whether it is met. The nonlinear
ones run tunnel simulations (full scale, the LCO seeded by a 3 deg yaw offset, as ``conex-jsb report`` does);
``quick`` shortens them for the test suite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Config
from ..sim.inputs import AirspeedSchedule, HookInput
from ..sim.job import channels_by_quantity
from ..sim.run import simulate_tunnel
from ..units import deg_to_rad, kt_to_fps, rad_to_deg
from .lco import lco_analysis

LCO_PERTURB = {"psi_rad": deg_to_rad(3.0)}
ACH_PERTURB = {"psi_rad": 0.05}   # seeds the LCO before the ACH is switched on
ACH_ON_S = 90.0                   # the open-loop LCO has settled by then at the paper's speeds
ACH_MIN_LCO_DEG = 2.0             # a cut is judged only on a developed LCO: psi and phi above this before switch-on
PRINTED_EQ5_DT_S = 0.002          # RK4 step for eq. (5) as printed: its filter has a fast real pole, -1/(b2' ...)
                                  # ~ -770 1/s at 80 kt and ~ -1000 1/s at 105 kt; RK4 is stable for |lambda dt| < 2.78,
                                  # so the default 0.01 s diverges at once (measured: at 0.04 s of an 80 kt run)


def printed_eq5(cfg: Config) -> Config:
    """``cfg`` with the unsteady yaw moment in eq. (5)'s printed form (``aero.unsteady_yaw.scaling = "printed"``),
    integrated with a step its fast filter pole allows (``PRINTED_EQ5_DT_S``): the held-out checks of that form."""
    return cfg.replace({"aero.unsteady_yaw.scaling": "printed", "sim.dt_s": min(cfg.sim.dt_s, PRINTED_EQ5_DT_S)})


@dataclass
class HeldOut:
    name: str
    measured: dict            # the numbers, by what they are
    paper: str                # the paper's number or band, as text
    within: bool
    detail: str = ""


def lco_run(cfg: Config, airspeed_kt: float, duration_s: float = 200.0, window_s: float = 40.0) -> dict:
    """Amplitudes (deg) and frequency (rad/s) of the open-loop LCO at ``airspeed_kt`` over the last window, with
    ``status`` "ok"; a run whose load tumbled has ``status`` "tumbled", its ``t_tumble_s`` and ``verdict``, and no
    amplitude (NaN, never reported: :func:`lco_text`)."""
    run = simulate_tunnel(cfg.replace({"sim.sample_rate_hz": 50.0}), AirspeedSchedule(kt_to_fps(airspeed_kt)),
                          duration_s, perturb=LCO_PERTURB)
    row = {"airspeed_kt": airspeed_kt, "status": run.meta["status"],
           **lco_analysis(run.t_s, channels_by_quantity(run), window_s).as_dict()}
    if row["status"] == "tumbled":
        nan = float("nan")
        row.update(t_tumble_s=run.meta["t_tumble_s"], verdict=run.meta["verdict"], lco_frequency_rad_s=nan,
                   amplitude_deg={q: nan for q in row["amplitude_deg"]})
    return row


def lco_text(row: dict) -> str:
    """An LCO row as reported: its psi and phi amplitudes, or that the load tumbled and when."""
    if row.get("status") == "tumbled":
        return f"tumbled at t = {row['t_tumble_s']:.1f} s"
    a = row["amplitude_deg"]
    return f"psi {a['psi']:.1f}, phi {a['phi']:.1f} deg"


def amplitude_deg(result, name: str, t0_s: float, t1_s: float) -> float:
    """Half the peak-to-peak (deg) of a run's output ``name`` (rad) over ``t0_s <= t < t1_s``."""
    m = (result.t_s >= t0_s) & (result.t_s < t1_s)
    return float(rad_to_deg(0.5 * np.ptp(result.output(name)[m])))


def sweep_run_91kt(cfg: Config, sweep_s: float = 200.0):
    """A 50 Hz tunnel run at 91 kt under paper Fig. 13's hook sweep (0.3 ft, 0.3-12 rad/s over ``sweep_s``)."""
    sweep_in = HookInput("sweep", start_s=5.0, amplitude_ft=0.3, sweep_omega_start_rad_s=0.3,
                         sweep_omega_end_rad_s=12.0, sweep_duration_s=sweep_s)
    return simulate_tunnel(cfg.replace({"sim.sample_rate_hz": 50.0}), AirspeedSchedule(kt_to_fps(91.0)),
                           sweep_s + 10.0, sweep_in)


def roll_yaw_onset(cfg: Config, spec: dict) -> HeldOut:
    from .sweep import modal_sweep, onset_airspeed_kt
    v = onset_airspeed_kt(cfg, "roll-yaw coupled", modal_sweep(cfg, np.arange(0.0, 150.0 + 1e-9, 5.0)))
    ok = v is not None and abs(v - spec["value"]) <= spec["aim"]
    return HeldOut("roll_yaw_onset_kt", {"onset_kt": v}, f"{spec['value']} +- {spec['aim']} kt", ok,
                   "never unstable below 150 kt" if v is None else f"{v:.1f} kt")


def lco_amplitude(name: str, row: dict, spec: dict) -> HeldOut:
    a = row["amplitude_deg"]
    f = spec["aim_fraction"]
    ok = all(abs(a[q] - spec[q]) <= f * spec[q] for q in ("psi", "phi"))      # a tumble (NaN) is never within
    measured = ({"t_tumble_s": row["t_tumble_s"]} if row.get("status") == "tumbled" else
                {"psi_deg": a["psi"], "phi_deg": a["phi"], "frequency_rad_s": row["lco_frequency_rad_s"]})
    return HeldOut(name, measured, f"psi {spec['psi']}, phi {spec['phi']} deg +- {100 * f:.0f} %", ok,
                   f"{lco_text(row)} at {row['airspeed_kt']:.0f} kt")


def lco_frequency(rows: list[dict], spec: dict, min_amplitude_deg: float = 1.0) -> HeldOut:
    lco = [r for r in rows if r.get("status") != "tumbled"
           and max(r["amplitude_deg"]["psi"], r["amplitude_deg"]["phi"]) > min_amplitude_deg]
    freqs = [r["lco_frequency_rad_s"] for r in lco]
    ok = bool(freqs) and spec["low"] <= min(freqs) and max(freqs) <= spec["high"]
    measured = {f"{r['airspeed_kt']:.0f}kt": r["lco_frequency_rad_s"] for r in lco}
    return HeldOut("lco_frequency_rad_s", measured, f"{spec['low']}-{spec['high']} rad/s", ok,
                   f"{min(freqs):.2f}-{max(freqs):.2f} rad/s over {len(freqs)} speeds with an LCO" if freqs
                   else "no LCO above 1 deg")


def lco_growth(rows: dict[float, dict], spec: dict) -> HeldOut:
    """The cycle's growth with speed (the revised split's ``lco_growth_with_speed``): over the split's speeds the
    psi amplitude never falls from one speed to the next, and no run below 100 kt tumbles (a tumble is no
    amplitude: it fails the check wherever it is)."""
    speeds = [float(v) for v in spec["speeds"]]
    psi = [rows[v]["amplitude_deg"]["psi"] if rows[v].get("status") != "tumbled" else float("nan") for v in speeds]
    falls = [f"{a:.0f} -> {b:.0f} kt" for a, b, pa, pb in zip(speeds, speeds[1:], psi, psi[1:]) if not pb >= pa]
    ok = not falls
    text = ", ".join(_amp(rows[v], "psi") for v in speeds)
    return HeldOut("lco_growth_with_speed", {f"psi_{v:.0f}kt_deg": a for v, a in zip(speeds, psi)},
                   f"psi not falling over {speeds[0]:.0f}-{speeds[-1]:.0f} kt, no tumble", ok,
                   f"psi {text} deg at {', '.join(f'{v:.0f}' for v in speeds)} kt"
                   + (f": falls {', '.join(falls)}" if falls else ""))


def theta_fwd_change(cfg: Config, spec: dict) -> HeldOut:
    from .trim import trim_sweep
    pts = trim_sweep(cfg, np.array([0.0, 105.0]))
    recs = [p.record() for p in pts]
    d = recs[-1]["theta_fwd_deg"] - recs[0]["theta_fwd_deg"]
    return HeldOut("theta_fwd_change_0_105kt_deg", {"change_deg": d}, f"{spec['value']} +- {spec['aim']} deg",
                   abs(d - spec["value"]) <= spec["aim"], f"{d:.1f} deg")


def ach_cut(cfg: Config, airspeed_kt: float, on_s: float = ACH_ON_S, after_s: float = 30.0) -> dict:
    """The paper's lagged-roll ACH (its gains, unscheduled) switched on at ``on_s`` into the developed LCO:
    psi and phi amplitude 10 s before switch-on, 10 s before that (settled?) and 20-30 s after."""
    from ..control.ach import ach_settings
    from ..control.registry import ControllerSet
    from ..sim.closed_loop import simulate_closed_loop
    ach = ach_settings(cfg, "lagged-roll", on_s=on_s)
    r = simulate_closed_loop(cfg, AirspeedSchedule(kt_to_fps(airspeed_kt)), on_s + after_s, ControllerSet(ach=ach),
                             perturb=ACH_PERTURB)
    out = {"airspeed_kt": airspeed_kt, "gains": (ach.k_ft_per_rad, ach.zeta, ach.omega_rad_s),
           "y_cmd_max_ft": float(np.max(np.abs(r.output("y_cmd_ft")))), "travel_limit_ft": ach.travel_limit_ft,
           "y_cmd_before_on_ft": float(np.max(np.abs(r.output("y_cmd_ft")[r.t_s < on_s])))}
    for q in ("psi", "phi"):
        before = amplitude_deg(r, f"{q}_rad", on_s - 10, on_s)
        earlier = amplitude_deg(r, f"{q}_rad", on_s - 20, on_s - 10)
        after = amplitude_deg(r, f"{q}_rad", on_s + after_s - 10, on_s + after_s)
        out[q] = {"earlier_deg": earlier, "before_deg": before, "after_deg": after,
                  "cut": 1.0 - after / before if before > 0 else float("nan")}
    return out


def ach_acceptance(cuts: list[dict], spec: dict) -> HeldOut:
    """Met when at every speed the open-loop LCO is developed (psi and phi above ``ACH_MIN_LCO_DEG``) and the
    paper's gains cut both by at least the split file's fraction."""
    f = spec["min_cut_fraction"]
    measured = {f"{c['airspeed_kt']:.0f}kt": min(c["psi"]["cut"], c["phi"]["cut"]) for c in cuts}
    small = {f"{c['airspeed_kt']:.0f}kt": min(c["psi"]["before_deg"], c["phi"]["before_deg"]) for c in cuts}
    ok = all(v >= f for v in measured.values()) and all(a > ACH_MIN_LCO_DEG for a in small.values())
    return HeldOut("ach_acceptance_kt", measured, f"cut >= {100 * f:.0f} % at {spec['speeds']} kt", ok,
                   ", ".join(f"{k} {100 * v:.0f} %" + (f" (LCO only {small[k]:.1f} deg before: not judged)"
                                                      if small[k] <= ACH_MIN_LCO_DEG else "")
                             for k, v in measured.items()))


def conex_4k_ordering(rows_2k: dict[float, dict], rows_4k: dict[float, dict]) -> HeldOut:
    measured, ok = {}, True
    for v in (80.0, 100.0):
        for q in ("psi", "phi"):
            a2, a4 = rows_2k[v]["amplitude_deg"][q], rows_4k[v]["amplitude_deg"][q]
            measured[f"{q}_{v:.0f}kt_4k_deg"], measured[f"{q}_{v:.0f}kt_2k_deg"] = a4, a2
            ok = ok and a4 < a2                     # a tumble (NaN) orders nothing
    return HeldOut("conex_4k_ordering", measured, "4K amplitude below the 2K's at 80 and 100 kt", ok,
                   "; ".join(f"{v:.0f} kt psi 4K {_amp(rows_4k[v], 'psi')} / 2K {_amp(rows_2k[v], 'psi')}, phi 4K "
                             f"{_amp(rows_4k[v], 'phi')} / 2K {_amp(rows_2k[v], 'phi')} deg" for v in (80.0, 100.0)))


def _amp(row: dict, q: str) -> str:
    """One axis's amplitude (deg, one decimal) of an LCO row, or "tumbled"."""
    return "tumbled" if row.get("status") == "tumbled" else f"{row['amplitude_deg'][q]:.1f}"


def coherence_at_lateral_pendulum(cfg: Config, spec: dict, sweep_s: float = 200.0) -> HeldOut:
    from .freqresp import frequency_response
    run = sweep_run_91kt(cfg, sweep_s)
    frf = frequency_response(run.t_s, run.output("y_cmd_ft"), run.output("phi_rad"))
    near = (frf.omega_rad_s > 1.2) & (frf.omega_rad_s < 1.6)
    coh = float(np.mean(frf.coherence[near]))
    return HeldOut("coherence_phi_ycmd_lateral_pendulum_91kt", {"coherence": coh}, f">= {spec['min']}",
                   coh >= spec["min"], f"{coh:.2f} (1.2-1.6 rad/s)")


LCO_SPEEDS_KT = (30.0, 40.0, 50.0, 65.0, 80.0, 91.0, 100.0, 105.0)


def held_out_checks(cfg: Config, cfg_4k: Config, split: dict, quick: bool = False) -> tuple[list[HeldOut], dict]:
    """Every ``[held_out]`` check of ``split`` (the parsed split file: calibration_split.toml, where both LCO
    amplitudes are held out, or its revision, where the 80 kt one is a target and the growth with speed is held out)
    on the 2K model ``cfg`` and the 4K model ``cfg_4k`` (same aerodynamic and cable values). Returns the checks and
    the LCO rows (for the plot)."""
    h = split["held_out"]
    duration, window = (120.0, 30.0) if quick else (200.0, 40.0)
    growth = [float(v) for v in h.get("lco_growth_with_speed", {}).get("speeds", [])]
    speeds = sorted(set(LCO_SPEEDS_KT) | {80.0, 100.0} | set(growth))
    rows = {v: lco_run(cfg, v, duration, window) for v in speeds}
    rows_4k = {v: lco_run(cfg_4k, v, duration, window) for v in (80.0, 100.0)}
    checks = [roll_yaw_onset(cfg, h["roll_yaw_onset_kt"]),
              *(lco_amplitude(name, rows[v], h[name]) for name, v in (("lco_80kt_deg", 80.0),
                                                                      ("lco_100kt_deg", 100.0)) if name in h),
              *([lco_growth(rows, h["lco_growth_with_speed"])] if growth else []),
              lco_frequency(list(rows.values()), h["lco_frequency_rad_s"]),
              theta_fwd_change(cfg, h["theta_fwd_change_0_105kt_deg"]),
              ach_acceptance([ach_cut(cfg, v) for v in h["ach_acceptance_kt"]["speeds"]], h["ach_acceptance_kt"]),
              conex_4k_ordering(rows, rows_4k),
              coherence_at_lateral_pendulum(cfg, h["coherence_phi_ycmd_lateral_pendulum_91kt"],
                                            120.0 if quick else 200.0)]
    return checks, {"lco_2k": list(rows.values()), "lco_4k": list(rows_4k.values())}
