"""Metrics of one run, from its recorded channels (internal units: rad, lb, g, ft/s).

All functions are pure; a metric that the run cannot give (no sample in the window, never slack) is NaN.
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis.lco import half_peak_to_peak
from ..units import DEG_PER_RAD, fps_to_kt

# The channels a time-domain run records for its metrics (OUTPUT_NAMES of conex_jsb.load.model).
CHANNELS = ("airspeed_fps", "psi_rad", "phi_rad", "T1_lb", "T2_lb", "T3_lb", "T4_lb", "tau_fwd_g", "tau_rear_g",
            "y_cmd_ft")
_C = {n: i for i, n in enumerate(CHANNELS)}


def time_metrics(t_s: np.ndarray, rec: np.ndarray, metrics: dict) -> dict[str, float]:
    """Metrics of a recorded run ``rec`` (n_samples, len(CHANNELS)); ``metrics`` is the study's [metrics].

    - lco_psi_deg / lco_phi_deg: half peak-to-peak over the last ``window_s`` (LCO amplitude);
    - lco_amplitude_deg: the larger of the two;
    - min_rear_tension_lb, min_tension_lb, peak_hook_force_g: over ``t >= settle_s``;
    - peak_tension_lb: the largest tension of any cable after ``settle_s`` (against the sling's rated load);
    - rear_slack_fraction: the fraction of the samples after ``settle_s`` with a rear cable (1 or 2) at or below
      ``slack_threshold_lb``;
    - peak_hook_travel_ft / peak_hook_rate_fps: the largest forward hook command ``|y_cmd|`` after ``settle_s``
      and its largest rate (finite differences between samples), against the actuator's travel and rate;
    - slack_onset_kt: airspeed at the first sample (``t >= settle_s``) with a cable at or below
      ``slack_threshold_lb``; NaN if none.
    """
    t_end = t_s[-1]
    win = t_s >= t_end - metrics["window_s"] - 1e-9
    after = t_s >= metrics["settle_s"] - 1e-9
    psi = half_peak_to_peak(rec[win, _C["psi_rad"]]) * DEG_PER_RAD
    phi = half_peak_to_peak(rec[win, _C["phi_rad"]]) * DEG_PER_RAD
    tens = rec[after][:, [_C["T1_lb"], _C["T2_lb"], _C["T3_lb"], _C["T4_lb"]]]
    hook = rec[after][:, [_C["tau_fwd_g"], _C["tau_rear_g"]]]
    out = {
        "lco_psi_deg": psi,
        "lco_phi_deg": phi,
        "lco_amplitude_deg": max(psi, phi) if not (math.isnan(psi) or math.isnan(phi)) else math.nan,
        "min_rear_tension_lb": float(np.min(tens[:, :2])) if tens.size else math.nan,
        "min_tension_lb": float(np.min(tens)) if tens.size else math.nan,
        "peak_hook_force_g": float(np.max(hook)) if hook.size else math.nan,
        "peak_tension_lb": float(np.max(tens)) if tens.size else math.nan,
        "rear_slack_fraction": (float(np.mean(np.min(tens[:, :2], axis=1) <= metrics["slack_threshold_lb"]))
                                if tens.size else math.nan),
    }
    y = rec[after][:, _C["y_cmd_ft"]]
    out["peak_hook_travel_ft"] = float(np.max(np.abs(y))) if y.size else math.nan
    out["peak_hook_rate_fps"] = (float(np.max(np.abs(np.diff(y) / np.diff(t_s[after])))) if y.size > 1
                                 else math.nan)
    slack = np.nonzero(np.min(tens, axis=1) <= metrics["slack_threshold_lb"])[0] if tens.size else []
    out["slack_onset_kt"] = float(fps_to_kt(rec[after][slack[0], _C["airspeed_fps"]])) if len(slack) else math.nan
    return out


def static_slack_onset_kt(cfg, v_max_kt: float) -> float:
    """Airspeed where a rear cable goes slack in static equilibrium; NaN if taut up to ``v_max_kt``."""
    from ..analysis.trim import slack_airspeed_kt
    v = slack_airspeed_kt(cfg, v_max_kt=v_max_kt)
    return math.nan if v is None else float(v)


def modal_metrics(cfg, airspeed_kt: float) -> dict:
    """Open-loop modal metrics of the linear model about the static equilibrium at ``airspeed_kt``.

    Closed-loop damping needs the ACH controller blocks (conex_jsb.control) wired into the linear model."""
    from ..load.linearize import linearize
    from ..analysis.modes import modes
    ms = modes(linearize(cfg, airspeed_kt))
    osc = [m for m in ms if abs(m.imag_rad_s) > 1e-9]
    worst = min(osc, key=lambda m: m.damping) if osc else None
    return {"min_damping": worst.damping if worst else math.nan,
            "min_damping_mode": worst.name if worst else "",
            "max_real_rad_s": max(m.real_rad_s for m in ms) if ms else math.nan}
