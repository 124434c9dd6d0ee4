"""Residuals of a replay against a measured run: the "error" before and after augmentation. Pure.

Per channel, time domain: NRMS (rms residual over the measured channel's standard deviation, or over its
instrument resolution where the channel moves less: a channel that never moves has a standard deviation of
~0, and a residual of 1e-10 over it would read as an NRMS of 1e5), Theil's inequality coefficient
``U = rms(e) / (rms(y) + rms(y_hat))`` (0 = perfect, 1 = no skill; its denominator held to the resolution
alike), trim offset (mean residual). Frequency domain (when the run has a hook input): the measured and replayed frequency
responses from the hook to each channel with coherence, and CIFER's cost J over coherence >= 0.6 (from
:mod:`conex_jsb.analysis.freqresp`). The residual's spectrum (Welch) with its dominant line, and its
correlation with the inputs and measured channels. The effective sample count of a coloured residual is
``N / tau_int`` with ``tau_int = 1 + 2 sum rho_k`` (its integrated autocorrelation time, in samples);
:func:`long_run_variance` is the same sum for any series (the attribution's colour-robust statistics).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from scipy import signal

from ..runfile import QUANTITIES
from ..units import from_internal


def display_name(q: str) -> str:
    """Channel key of the report, in the unit the simulation writes: ``phi`` -> ``phi_deg``."""
    return f"{q}_{QUANTITIES[q][1]}"


def nrms(y: np.ndarray, y_hat: np.ndarray, floor: float = 0.0) -> float:
    """rms(y - y_hat) / max(std(y), ``floor``) (``floor``: the channel's instrument resolution, same units)."""
    e = y - y_hat
    s = max(float(np.std(y)), floor)
    return float(np.sqrt(np.nanmean(e * e)) / s) if s > 0 else float("nan")


def theil(y: np.ndarray, y_hat: np.ndarray, floor: float = 0.0) -> float:
    """rms(e) / max(rms(y) + rms(y_hat), ``floor``): two channels that both sit at 0 agree (U ~ 0), not U = 1."""
    e = y - y_hat
    den = max(float(np.sqrt(np.nanmean(y * y)) + np.sqrt(np.nanmean(y_hat * y_hat))), floor)
    return float(np.sqrt(np.nanmean(e * e)) / den) if den > 0 else float("nan")


def long_run_variance(s: np.ndarray) -> float:
    """``lim Var(sum s_t) / N`` of a stationary series (the spectral density at zero times 2 pi), per sample.

    Geyer's initial positive sequence: ``-gamma_0 + 2 sum_m (gamma_2m + gamma_2m+1)`` over the pairs of
    autocovariances while they stay positive. Positive; at least ``gamma_0 / N``. For an oscillatory
    autocorrelation it stops at the first negative lobe, which errs on the large (conservative) side."""
    s = np.asarray(s, float)
    s = s[np.isfinite(s)]
    n = s.size
    if n < 8:
        return float(np.var(s)) if n else 0.0
    s = s - s.mean()
    f = np.fft.rfft(s, 2 * n)
    acov = np.fft.irfft(f * np.conj(f))[:n] / n
    g0 = float(acov[0])
    if g0 <= 0:
        return 0.0
    m = n // 2
    pairs = acov[0:2 * m:2] + acov[1:2 * m:2]
    stop = np.flatnonzero(pairs <= 0.0)
    k = int(stop[0]) if stop.size else pairs.size
    lrv = -g0 + 2.0 * float(np.sum(pairs[:k]))
    return float(max(lrv, g0 / n))


def integrated_correlation_samples(e: np.ndarray) -> float:
    """tau_int = (long-run variance) / variance, in samples (Geyer's initial positive sequence), >= 1."""
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    if e.size < 8 or np.var(e) <= 0:
        return 1.0
    return float(max(long_run_variance(e) / np.var(e), 1.0))


def effective_samples(e: np.ndarray) -> float:
    n = int(np.sum(np.isfinite(e)))
    return float(max(min(n, n / integrated_correlation_samples(e)), 2.0))


def spectrum(t_s: np.ndarray, e: np.ndarray, band_max_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(omega rad/s, one-sided PSD per rad/s) of a residual, Welch with 8 s Hann windows."""
    dt = float(t_s[1] - t_s[0])
    e = np.nan_to_num(np.asarray(e, float) - np.nanmean(e))
    nper = int(min(e.size, max(64, round(8.0 / dt))))
    f, pxx = signal.welch(e, 1.0 / dt, window="hann", nperseg=nper)
    om = 2 * np.pi * f
    keep = (om > 0) & (om <= band_max_rad_s)
    return om[keep], pxx[keep] / (2 * np.pi)


def main_lobe_rad_s(t_s: np.ndarray) -> float:
    """The Hann window's main-lobe half-width over the whole record ``t_s`` (rad/s): +-2 bins of its periodogram;
    lines closer than this are one line."""
    return 2.0 * 2 * np.pi / (len(t_s) * float(t_s[1] - t_s[0]))


def periodogram(t_s: np.ndarray, e: np.ndarray, band_max_rad_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(omega rad/s, one-sided PSD per rad/s, Hann main-lobe half-width rad/s) of the whole record: the
    finest resolution the run allows, for line detection (a line's power grows with the record, the noise
    floor's does not). Each bin is ~chi2(2) about the local spectrum."""
    dt = float(t_s[1] - t_s[0])
    e = np.nan_to_num(np.asarray(e, float) - np.nanmean(e))
    f, pxx = signal.periodogram(e, 1.0 / dt, window="hann")
    om = 2 * np.pi * f
    keep = (om > 0) & (om <= band_max_rad_s)
    return om[keep], pxx[keep] / (2 * np.pi), main_lobe_rad_s(t_s)


# Hann window: equivalent noise bandwidth 1.5 bins, so neighbouring periodogram bins are correlated; the
# neighbourhood's median is counted with this many bins per independent one
_HANN_ENBW_BINS = 1.5


def line_p_value(ratio: float, n_ref: float) -> float:
    """P(a chi2(2) bin exceeds ``ratio`` times the median of ``n_ref`` independent chi2(2) bins of the same
    spectrum): with m the sample median (order statistic k = ceil(n/2) of n unit exponentials, a sum of
    independent exponentials of rates n, n-1, ..., n-k+1), ``P(X > r m) = E exp(-r m) = prod_j (n-j)/(n-j+r)``.
    Tends to 2^-r for a large neighbourhood; a small one makes a high ratio much likelier."""
    n = max(int(math.floor(n_ref)), 1)
    k = int(math.ceil(n / 2))
    j = np.arange(k)
    return float(np.prod((n - j) / (n - j + max(ratio, 0.0))))


def dominant_line(om: np.ndarray, psd: np.ndarray, lobe_rad_s: float = 0.0, min_bins: int = 8) -> dict:
    """The most line-like bin of a periodogram: the smallest :func:`line_p_value` of a bin's ratio to its
    neighbourhood [omega/2, 2 omega] without the line's own main lobe (+-max(25 %, ``lobe_rad_s``)), the
    geometric mean of the medians below and above. A periodic forcing or a limit cycle gives a sharp line far above a smooth (coloured)
    noise spectrum. Bins whose neighbourhood holds fewer than ``min_bins`` are not tested (the lowest
    frequencies of a short record). ``tests``: the number of bins tested (for a Bonferroni threshold)."""
    best = {"omega_rad_s": float("nan"), "peak_to_median": float("nan"), "p_value": 1.0, "tests": 0}
    if om.size < min_bins:
        return best
    lo = np.searchsorted(om, om / 2, side="left")
    hi = np.searchsorted(om, 2 * om, side="right")
    tests = 0
    for i in range(om.size):
        w = om[i]
        seg = slice(lo[i], hi[i])
        excl = max(0.25 * w, lobe_rad_s)
        below = psd[seg][om[seg] < w - excl]
        above = psd[seg][om[seg] > w + excl]
        n = below.size + above.size
        if n < min_bins or below.size < 2 or above.size < 2:
            continue
        tests += 1
        # geometric mean of the medians below and above: unbiased for a power-law (coloured) spectrum, where
        # one median over the band would sit below the line's level (more bins lie above w than below)
        med = float(math.sqrt(np.median(below) * np.median(above)))
        r = float(psd[i] / med) if med > 0 else float("inf")
        pv = line_p_value(r, n / _HANN_ENBW_BINS) if math.isfinite(r) else 0.0
        if pv < best["p_value"] or math.isnan(best["omega_rad_s"]):
            best = {"omega_rad_s": float(w), "peak_to_median": r, "p_value": pv}
    best["tests"] = tests
    return best


def correlations(e: np.ndarray, signals: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Zero-lag correlation coefficient of a residual with each signal (inputs and measured channels)."""
    out = {}
    ee = np.nan_to_num(e - np.nanmean(e))
    se = float(np.std(ee))
    for k, s in signals.items():
        ss = np.asarray(s, float) - np.mean(s)
        d = se * float(np.std(ss))
        out[k] = float(np.mean(ee * ss) / d) if d > 0 else 0.0
    return out


def channel_errors(measured: Mapping[str, np.ndarray], predicted: Mapping[str, np.ndarray],
                   channels, floor: Mapping[str, float] | None = None) -> dict[str, dict[str, float]]:
    """``{"phi_deg": {"nrms": ..., "theil": ..., "trim_offset_deg": ...}, ...}`` for the report; ``floor``:
    each channel's instrument resolution (internal units), below which its motion is no motion."""
    out = {}
    for q in channels:
        y, yh = measured[q], predicted[q]
        unit = QUANTITIES[q][1]
        off = float(np.nanmean(y - yh))
        f = float((floor or {}).get(q, 0.0))
        out[display_name(q)] = {"nrms": nrms(y, yh, f), "theil": theil(y, yh, f),
                                f"trim_offset_{unit}": float(from_internal(off, unit))}
    return out


def frequency_errors(t_s: np.ndarray, u: np.ndarray | None, measured: Mapping[str, np.ndarray],
                     predicted: Mapping[str, np.ndarray], channels, measured_cache: dict | None = None) -> dict:
    """Per channel: measured and replayed responses to the hook input, coherence, CIFER J (coherence >= 0.6).
    Empty when there is no hook input with an excited band. ``measured_cache`` keeps the measured responses
    between calls on the same run (before and after: they are the same)."""
    from ..analysis.freqresp import cifer_cost, excited_band, frequency_response
    if u is None or np.std(u) <= 0:
        return {}
    dt = float(t_s[1] - t_s[0])
    try:
        om = excited_band(np.asarray(u, float), 1.0 / dt, float(t_s[-1] - t_s[0]), n=60)
    except ValueError:
        return {}
    out = {}
    for q in channels:
        try:
            key = (q, om.tobytes())
            data = measured_cache.get(key) if measured_cache is not None else None
            if data is None:
                data = frequency_response(t_s, u, measured[q], om)
                if measured_cache is not None:
                    measured_cache[key] = data
            model = frequency_response(t_s, u, np.nan_to_num(predicted[q]), om)
        except ValueError:
            continue
        j = cifer_cost(data, model.h)
        out[display_name(q)] = {"cifer_j": None if not math.isfinite(j) else j,
                                "omega_rad_s": om.tolist(),
                                "measured": {"magnitude_db": _finite(data.magnitude_db), "phase_deg": _finite(data.phase_deg),
                                             "coherence": _finite(data.coherence)},
                                "replay": {"magnitude_db": _finite(model.magnitude_db), "phase_deg": _finite(model.phase_deg)}}
    return out


def _finite(a) -> list:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(a, float)]


def profile_cost(r: np.ndarray) -> float:
    """Output-error cost with an unknown noise variance per channel (profile likelihood, up to a constant):
    ``(N/2) sum_c ln |r_c|^2``. Each channel weighs by its own residual at the fit, so a channel that the
    null model misses badly (and the frame weights therefore discount) still pins the parameter once fitted."""
    c = np.sum(r * r, axis=0)
    return 0.5 * r.shape[0] * float(np.sum(np.log(np.maximum(c, 1e-300))))


def robust_statistic(r0: np.ndarray, r1: np.ndarray, sv: np.ndarray | None = None, var_v: float = 0.0) -> float:
    """T = (d . r0)^2 / (N LRV(sum_c d_c r1_c) + (d . sv)^2 var_v), d = r0 - r1: ~ chi2(1) when the change
    explains nothing. ``sv``: the output signature of an airspeed-level error of variance ``var_v`` (what a
    candidate can appear to explain when the measured airspeed's level is off by its own noise)."""
    d = r0 - r1
    num = float(np.sum(d * r0))
    if num <= 0.0 or float(np.sum(r0 * r0) - np.sum(r1 * r1)) <= 0.0:
        return 0.0
    var = r0.shape[0] * long_run_variance(np.sum(d * r1, axis=1))
    if sv is not None and var_v > 0:
        var += float(np.sum(d * sv)) ** 2 * var_v
    return num * num / var if var > 0 else math.inf
