"""Frequency responses from time data, in the spirit of CIFER (Tischler & Remple).

Single-input/single-output estimates ``H = G_xy / G_xx`` with coherence ``g^2 = |G_xy|^2 / (G_xx G_yy)`` from
Welch cross-spectra (scipy.signal.csd) at several window lengths, combined into one composite response on
a log frequency grid: at each frequency the windows are weighted by the inverse of their random-error
variance, ``e_r = sqrt(1 - g^2) / (|g| sqrt(2 n_d))`` (n_d = number of averaged segments).

The fit cost of a model against the data is CIFER's
``J = 20/n sum W_g (W_mag (|H_d|_dB - |H_m|_dB)^2 + W_ph (angle_d - angle_m)_deg^2)``,
``W_mag = 1``, ``W_ph = 0.01745``, ``W_g = (1.58 (1 - exp(-g^2)))^2``, over the points with g^2 >= 0.6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..units import rad_to_deg

COHERENCE_MIN = 0.6


@dataclass
class FrequencyResponse:
    omega_rad_s: np.ndarray
    h: np.ndarray              # complex, output units per input unit
    coherence: np.ndarray      # g^2 in [0, 1]

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20 * np.log10(np.abs(self.h))

    @property
    def phase_deg(self) -> np.ndarray:
        return rad_to_deg(np.unwrap(np.angle(self.h)))


def _detrend_linear(x: np.ndarray) -> np.ndarray:
    """Remove each segment's least-squares line (segments along the last axis), in closed form: the same
    result as ``signal.detrend(x, type="linear")`` without a least-squares solve per call."""
    k = np.arange(x.shape[-1], dtype=float)
    k -= k.mean()
    slope = (x @ k) / (k @ k)
    return x - x.mean(axis=-1, keepdims=True) - slope[..., None] * k


def _single_window(u, y, fs_hz, nperseg):
    """Welch auto- and cross-spectra at one window length (Hann, 80 % overlap, each segment linearly
    detrended): each signal's segments are transformed once (``signal.stft``) and the three spectra formed
    from them; their common scaling cancels in the ratio and the coherence."""
    noverlap = int(0.8 * nperseg)
    kw = dict(fs=fs_hz, window="hann", nperseg=nperseg, noverlap=noverlap, detrend=_detrend_linear, boundary=None,
              padded=False)
    f, _, zu = signal.stft(u, **kw)
    _, _, zy = signal.stft(y, **kw)
    gxx = np.mean(np.abs(zu) ** 2, axis=-1)
    gyy = np.mean(np.abs(zy) ** 2, axis=-1)
    gxy = np.mean(np.conj(zu) * zy, axis=-1)
    n_avg = max(1, 1 + (len(u) - nperseg) // (nperseg - noverlap))
    with np.errstate(divide="ignore", invalid="ignore"):
        h = gxy / gxx
        coh = np.clip(np.abs(gxy) ** 2 / (gxx * gyy), 0.0, 1.0)
    return 2 * np.pi * f, h, coh, n_avg


def excited_band(u: np.ndarray, fs_hz: float, duration_s: float, n: int = 120, floor: float = 0.01) -> np.ndarray:
    """A log grid over the band where the input's spectrum is at least ``floor`` of its peak."""
    f, gxx = signal.welch(u, fs_hz, window="hann", nperseg=min(len(u), int(fs_hz * duration_s / 4)))
    om = 2 * np.pi * f
    lo_limit = 2 * 2 * np.pi / duration_s
    band = om[(gxx >= floor * gxx.max()) & (om >= lo_limit)]
    if band.size < 2:
        raise ValueError("the input has no excited frequency band (is it a sweep?)")
    return np.logspace(np.log10(band.min()), np.log10(min(band.max(), np.pi * fs_hz)), n)


def frequency_response(t_s: np.ndarray, u: np.ndarray, y: np.ndarray,
                       omega_rad_s: np.ndarray | None = None) -> FrequencyResponse:
    """Composite-window estimate of y/u from uniformly sampled data, at ``omega_rad_s`` (default: a log grid
    over the excited band; the validation report passes its own, shared by the measured and replayed runs)."""
    t_s, u, y = (np.asarray(a, dtype=float) for a in (t_s, u, y))
    if not (len(t_s) == len(u) == len(y)) or len(t_s) < 64:
        raise ValueError(f"frequency response needs equal-length series of >= 64 samples; got {len(t_s)}, "
                         f"{len(u)}, {len(y)}")
    dt = np.diff(t_s)
    if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * dt.mean() + 1e-12:
        raise ValueError("frequency response needs uniformly increasing time stamps; resample first")
    fs = 1.0 / dt.mean()
    duration = t_s[-1] - t_s[0]
    windows_s = tuple(w for w in (duration / 2, duration / 4, duration / 8, duration / 16, 8.0) if w >= 4.0)
    omega_rad_s = excited_band(u, fs, duration) if omega_rad_s is None else np.asarray(omega_rad_s, float)
    num = np.zeros(len(omega_rad_s), dtype=complex)
    den = np.zeros(len(omega_rad_s))
    coh_acc = np.zeros(len(omega_rad_s))
    for w in windows_s:
        nperseg = min(len(u), int(round(w * fs)))
        om, h, coh, n_avg = _single_window(u, y, fs, nperseg)
        valid = np.isfinite(h) & (om > 0)
        if valid.sum() < 2:
            continue
        # a window resolves frequencies above ~2 cycles per window
        om_min = 2 * 2 * np.pi / (nperseg / fs)
        hr = np.interp(omega_rad_s, om[valid], h[valid].real)
        hi = np.interp(omega_rad_s, om[valid], h[valid].imag)
        cg = np.interp(omega_rad_s, om[valid], coh[valid])
        err = np.sqrt(np.clip(1 - cg, 1e-12, None)) / (np.sqrt(np.clip(cg, 1e-12, None)) * np.sqrt(2 * n_avg))
        weight = np.where(omega_rad_s >= om_min, 1.0 / err ** 2, 0.0)
        num += weight * (hr + 1j * hi)
        coh_acc += weight * cg
        den += weight
    ok = den > 0
    h = np.where(ok, num / np.where(ok, den, 1), np.nan)
    coh = np.where(ok, coh_acc / np.where(ok, den, 1), 0.0)
    return FrequencyResponse(omega_rad_s, h, coh)


def cifer_cost(data: FrequencyResponse, model_h: np.ndarray) -> float:
    """CIFER's J between measured ``data`` and a model response at the same frequencies (nan if no point)."""
    sel = (data.coherence >= COHERENCE_MIN) & np.isfinite(data.h)
    if not np.any(sel):
        return float("nan")
    hd, hm = data.h[sel], np.asarray(model_h)[sel]
    mag_err = 20 * np.log10(np.abs(hd)) - 20 * np.log10(np.abs(hm))
    ph_err = rad_to_deg(np.angle(hd / hm))
    w_g = (1.58 * (1 - np.exp(-data.coherence[sel] ** 2))) ** 2
    return float(20.0 / sel.sum() * np.sum(w_g * (mag_err ** 2 + 0.01745 * ph_err ** 2)))


# CIFER's guidelines for the cost J (Tischler & Remple, Aircraft and Rotorcraft System Identification, 2nd ed.,
# 2012, ch. 11): J <= 100 an acceptable model for flight dynamics, J <= 50 nearly indistinguishable from the data
CIFER_J_GOOD = 100.0
CIFER_J_VERY_GOOD = 50.0


def cifer_verdict(j: float) -> str:
    """What CIFER's cost ``j`` says of the model's fit (the guidelines above)."""
    if not np.isfinite(j):
        return "no coherent point to judge"
    if j <= CIFER_J_VERY_GOOD:
        return f"very good (J <= {CIFER_J_VERY_GOOD:g}: nearly indistinguishable from the data, Tischler)"
    if j <= CIFER_J_GOOD:
        return f"good (J <= {CIFER_J_GOOD:g}: acceptable for flight dynamics, Tischler)"
    return f"poor (J > {CIFER_J_GOOD:g}: the model misses the data, Tischler's acceptable is J <= {CIFER_J_GOOD:g})"


def align_phase_deg(ref: np.ndarray, ph: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``ph`` shifted by the multiple of 360 deg that brings it closest to ``ref`` over the points ``ok``: two
    unwrapped phases on the same branch (each unwrapped from its own start may differ by 360 deg)."""
    good = ok & np.isfinite(ref) & np.isfinite(ph)
    if not np.any(good):
        return ph
    k = np.round(np.median(ref[good] - ph[good]) / 360.0)
    return ph + 360.0 * k


def model_response(sys, output: str, omega_rad_s: np.ndarray) -> np.ndarray:
    """A python-control StateSpace's complex response of ``output`` to ``y_cmd_ft`` at ``omega_rad_s``."""
    return np.asarray(sys[output, "y_cmd_ft"](1j * np.asarray(omega_rad_s))).reshape(-1)
