"""Limit-cycle analysis of a time history (paper Figs. 7-8).

Over the steady part (the last ``window_s``): amplitude (half peak-to-peak about the mean) and frequency of
phi, theta, psi; the roll-yaw relative phase at the LCO frequency from the cross-spectrum; whether pitch
runs at twice the lateral frequency; the minimum rear-cable tension and the fraction of time any cable is slack.
A run in which the load tumbled (:func:`run_tumble`) has no limit cycle: it reports the time it tumbled instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..units import DEG_PER_RAD, deg_to_rad, rad_to_deg

MIN_WINDOW_SAMPLES = 64     # the least samples an LCO window may hold


def run_tumble(run, tumble_yaw_deg: float) -> dict | None:
    """``{"t_tumble_s", "verdict"}`` of a recorded run (a conex_jsb.runfile run) whose load tumbled, else None:
    its sidecar's ``run.status = "tumbled"`` (a simulated run stops there), or, for a record without that
    verdict, the first sample yawed beyond ``tumble_yaw_deg`` from the record's first yaw (the tumble criterion
    of conex_jsb.sim.integrate)."""
    from ..sim.integrate import first_tumble_index, tumble_verdict
    side = run.sidecar.get("run", {})
    if side.get("status") == "tumbled":
        return {"t_tumble_s": float(side["t_tumble_s"]), "verdict": str(side["verdict"])}
    if side.get("mode") == "flight" or not all(q in run.channels for q in ("psi", "theta", "phi")) \
            or not len(run.t_s):
        return None
    psi, theta, phi = (np.ascontiguousarray(run.channels[q], dtype=float) for q in ("psi", "theta", "phi"))
    i = first_tumble_index(psi, theta, phi, float(psi[0]), float(deg_to_rad(tumble_yaw_deg)))
    if i < 0:
        return None
    return {"t_tumble_s": float(run.t_s[i]), "verdict": tumble_verdict(float(run.t_s[i]))}


@dataclass
class LcoResult:
    window_s: tuple[float, float]
    amplitude_deg: dict[str, float]
    frequency_rad_s: dict[str, float]
    lco_frequency_rad_s: float
    roll_yaw_phase_deg: float
    pitch_at_twice_lateral: bool
    pitch_to_lateral_frequency_ratio: float
    min_rear_tension_lb: float | None
    slack_fraction: float | None

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def half_peak_to_peak(y: np.ndarray) -> float:
    """The amplitude of an oscillation: half the peak-to-peak of the finite values of ``y``; NaN if none."""
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    return float(0.5 * np.ptp(y)) if y.size else math.nan


def _dominant_frequency(t, y):
    """Peak of the periodogram (Hann window, zero-padded x8, parabolic interpolation), rad/s; NaN when ``y``
    does not move (a run at rest has no frequency)."""
    y = signal.detrend(y)
    n = len(y)
    fs = 1.0 / np.mean(np.diff(t))
    spec = np.abs(np.fft.rfft(y * np.hanning(n), 8 * n))
    f = np.fft.rfftfreq(8 * n, 1.0 / fs)
    if not np.any(spec[1:] > 1e-12 * max(1.0, float(np.max(np.abs(y))) * n)):
        return float("nan")
    k = int(np.argmax(spec[1:])) + 1
    if 1 <= k < len(spec) - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        if a - 2 * b + c != 0.0:
            k = k + 0.5 * (a - c) / (a - 2 * b + c)
    return float(2 * np.pi * k * (f[1] - f[0]))


def lco_analysis(t_s: np.ndarray, channels: dict[str, np.ndarray], window_s: float = 30.0) -> LcoResult:
    """LCO metrics of channels in internal units (``phi``, ``theta``, ``psi`` in rad; ``T1``..``T4`` in lb)."""
    t_s = np.asarray(t_s, dtype=float)
    missing = [q for q in ("phi", "theta", "psi") if q not in channels]
    if missing:
        raise ValueError(f"LCO analysis needs the channels phi, theta, psi; missing: {', '.join(missing)}")
    t1 = t_s[-1]
    t0 = max(t_s[0], t1 - window_s)
    sel = t_s >= t0
    if sel.sum() < MIN_WINDOW_SAMPLES:
        raise ValueError(f"LCO window [{t0:.2f}, {t1:.2f}] s holds {sel.sum()} samples; need >= {MIN_WINDOW_SAMPLES}")
    t = t_s[sel]
    amp, freq = {}, {}
    for q in ("phi", "theta", "psi"):
        y = np.asarray(channels[q])[sel]
        amp[q] = float(0.5 * np.ptp(y) * DEG_PER_RAD)
        freq[q] = _dominant_frequency(t, y)
    lateral = "psi" if amp["psi"] >= amp["phi"] else "phi"
    w_lco = freq[lateral]
    fs = 1.0 / np.mean(np.diff(t))
    if np.isfinite(w_lco):
        nper = min(len(t), int(fs * 2 * 2 * np.pi / max(w_lco, 1e-3) * 4))
        f, gxy = signal.csd(channels["psi"][sel], channels["phi"][sel], fs, nperseg=nper, detrend="linear")
        phase = float(rad_to_deg(np.angle(gxy[int(np.argmin(np.abs(2 * np.pi * f - w_lco)))])))
    else:                                   # no lateral motion: no LCO, no phase
        phase = float("nan")
    ratio = freq["theta"] / w_lco if w_lco > 0 else float("nan")
    tensions = [np.asarray(channels[f"T{i}"])[sel] for i in range(1, 5) if f"T{i}" in channels]
    if len(tensions) == 4:
        min_rear = float(min(tensions[0].min(), tensions[1].min()))
        slack = float(np.mean(np.any(np.vstack(tensions) <= 0.0, axis=0)))
    else:
        min_rear, slack = None, None
    return LcoResult((float(t0), float(t1)), amp, freq, w_lco, phase, bool(abs(ratio - 2.0) < 0.15), float(ratio),
                     min_rear, slack)
