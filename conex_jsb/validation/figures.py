"""Figures of the HTML validation report (matplotlib, Agg), each returned as PNG bytes to embed.

Per channel: the measured signal against the declared (before) and the augmented (after) model over the whole
record and over the 10 s where the declared model is furthest off, the residual before and after, and the
residual's spectrum before and after (Welch, :func:`conex_jsb.validation.residuals.spectrum`). Per channel with
a hook input: the frequency response estimated from the data (H1 = G_uy / G_uu with coherence,
:mod:`conex_jsb.analysis.freqresp`, through :func:`conex_jsb.validation.residuals.frequency_errors`) beside the
same estimate from the before and after replays driven by the same input. Without an input: the spectra of
the measured and of the replayed channel. Values are plotted in the units the simulation writes
(``QUANTITIES``).
"""

from __future__ import annotations

import io
from typing import Mapping, Sequence

import numpy as np

from ..analysis.freqresp import COHERENCE_MIN, align_phase_deg
from ..runfile import QUANTITIES
from ..units import from_internal
from .residuals import display_name, spectrum

DPI = 72
ZOOM_S = 10.0   # choice: the zoom window of the time histories, a few cycles of the slowest load mode
MEASURED, BEFORE, AFTER = ("k", "measured"), ("tab:red", "before: declared model"), ("tab:blue", "after: augmented model")

# readable names of the load's channels (docs/model.md's quantities)
LABELS = {"phi": "load roll angle", "theta": "load pitch angle", "psi": "load yaw angle",
          "p": "load roll rate", "q": "load pitch rate", "r": "load yaw rate",
          "tau_fwd": "forward hook force", "tau_rear": "rear hook force",
          "theta_fwd": "forward hook force angle theta", "phi_fwd": "forward hook force angle phi",
          "theta_rear": "rear hook force angle theta", "phi_rear": "rear hook force angle phi",
          "T1": "cable 1 tension", "T2": "cable 2 tension", "T3": "cable 3 tension", "T4": "cable 4 tension",
          "x": "load position x", "y": "load position y", "z": "load position z",
          "u": "load velocity u", "v": "load velocity v", "w": "load velocity w",
          "y_hook_fwd": "forward hook position", "y_cmd": "hook command"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def unit_of(q: str) -> str:
    return QUANTITIES[q][1]


def title_of(q: str) -> str:
    return f"{LABELS.get(q, q)} ({display_name(q)})"


DECADES_SHOWN = 7   # choice: a spectrum's axis spans at most this many decades below its peak


def _plain_log(axis, lo: float, hi: float) -> None:
    """Plain tick labels on a log axis over [lo, hi] ('0.5', '2', '1e-05'): quicker to lay out than mathtext,
    and easier to read; 1-2-5 ticks over up to 2 decades, decades (every other one beyond 6) otherwise."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator
    a, b = np.floor(np.log10(lo)), np.ceil(np.log10(hi))
    subs = (1.0, 2.0, 5.0) if b - a <= 2 else (1.0,)
    step = 1 if b - a <= 6 else 2
    ticks = [m * 10.0 ** e for e in np.arange(a, b + 1, step) for m in subs]
    axis.set_major_locator(FixedLocator([v for v in ticks if lo <= v <= hi]))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(NullLocator())   # minor ticks cost a third of a figure's drawing; the grid is major
    axis.set_minor_formatter(NullFormatter())


def _log_limits(ax, which: str, values: list[np.ndarray]) -> None:
    """Limits of a log axis from the positive finite ``values``: the largest, down to DECADES_SHOWN below it."""
    v = np.concatenate([np.asarray(x, float).ravel() for x in values]) if values else np.array([])
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return
    hi = float(v.max()) * 1.5
    lo = max(float(v.min()) / 1.5, hi * 10.0 ** -DECADES_SHOWN)
    (ax.set_ylim if which == "y" else ax.set_xlim)(lo, hi)
    _plain_log(ax.yaxis if which == "y" else ax.xaxis, lo, hi)


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    _plt().close(fig)
    return buf.getvalue()


def _zoom_window(t: np.ndarray, e_before: np.ndarray, width_s: float) -> tuple[float, float]:
    """The ``width_s`` window where the declared model's residual has the largest energy."""
    dur = float(t[-1] - t[0])
    if dur <= 1.5 * width_s:
        return float(t[0]), float(t[-1])
    dt = float(t[1] - t[0])
    n = max(int(round(width_s / dt)), 1)
    c = np.concatenate([[0.0], np.cumsum(np.nan_to_num(e_before) ** 2)])
    energy = c[n:] - c[:-n]
    i = int(np.argmax(energy))
    return float(t[i]), float(t[min(i + n, t.size - 1)])


def _histories(ax, rx, t, y, before, after) -> None:
    """Measured ``y`` against two models on ``ax`` (the first dashed) and their residuals on ``rx``; ``before``,
    ``after``: (model, (colour, label), residual's label)."""
    ax.plot(t, y, color=MEASURED[0], lw=1.8, alpha=0.55, label=MEASURED[1])
    for (model, (colour, label), res_label), ls in ((before, "--"), (after, "-")):
        ax.plot(t, model, color=colour, lw=0.8, ls=ls, label=label)
        rx.plot(t, y - model, color=colour, lw=0.7, label=res_label)
    rx.axhline(0.0, color="0.5", lw=0.5)
    for a in (ax, rx):
        a.grid(True, alpha=0.3)


def channel_figure(t: np.ndarray, q: str, measured: np.ndarray, before: np.ndarray, after: np.ndarray,
                   band_max_rad_s: float, errors: Mapping[str, Mapping[str, float]] | None = None,
                   line_omega_rad_s: float | None = None) -> bytes:
    """Measured vs before / after (whole record and zoom), the residual before / after, its spectrum."""
    plt = _plt()
    unit = unit_of(q)
    y, yb, ya = (from_internal(np.asarray(a, float), unit) for a in (measured, before, after))
    eb, ea = y - yb, y - ya
    fig = plt.figure(figsize=(12.5, 4.4))
    gs = fig.add_gridspec(2, 3, width_ratios=(3.0, 1.5, 1.6), hspace=0.08, wspace=0.28,
                          left=0.075, right=0.99, top=0.86, bottom=0.12)
    a_full = fig.add_subplot(gs[0, 0])
    a_zoom = fig.add_subplot(gs[0, 1])
    r_full = fig.add_subplot(gs[1, 0], sharex=a_full)
    r_zoom = fig.add_subplot(gs[1, 1], sharex=a_zoom)
    a_psd = fig.add_subplot(gs[:, 2])
    t0, t1 = _zoom_window(t, eb, min(ZOOM_S, 0.25 * float(t[-1] - t[0])))
    sel = (t >= t0) & (t <= t1)
    for ax, rx, m in ((a_full, r_full, slice(None)), (a_zoom, r_zoom, sel)):
        _histories(ax, rx, t[m], y[m], (yb[m], BEFORE, "residual before"), (ya[m], AFTER, "residual after"))
        ax.tick_params(labelbottom=False)
        rx.set_xlabel("time t [s]")
    a_zoom.set_xlim(t0, t1)
    a_full.set_ylabel(f"{q} [{unit}]")
    r_full.set_ylabel(f"residual\n[{unit}]")
    a_full.set_title("whole record", fontsize=9)
    a_zoom.set_title(f"zoom: {t0:.3g}-{t1:.3g} s (largest residual before)", fontsize=9)
    a_full.legend(loc="upper right", fontsize=7, ncol=3, framealpha=0.8)
    r_full.legend(loc="upper right", fontsize=7, ncol=2, framealpha=0.8)
    shown = []
    for e, (colour, label) in ((eb, ("tab:red", "residual before")), (ea, ("tab:blue", "residual after"))):
        if np.all(np.isfinite(e)) and np.ptp(e) > 0:
            om, psd = spectrum(t, e, band_max_rad_s)
            if om.size and np.any(psd > 0):
                a_psd.semilogy(om, np.where(psd > 0, psd, np.nan), color=colour, lw=0.9, label=label)
                shown.append(psd)
    if line_omega_rad_s is not None and np.isfinite(line_omega_rad_s):
        a_psd.axvline(line_omega_rad_s, color="tab:purple", ls=":", lw=1.0,
                      label=f"periodic line after, {line_omega_rad_s:.2f} rad/s")
    _log_limits(a_psd, "y", shown)
    a_psd.set_xlabel("frequency omega [rad/s]")
    a_psd.set_ylabel(f"residual PSD [{unit}^2 / (rad/s)]")
    a_psd.set_title("residual spectrum (Welch, 8 s windows)", fontsize=9)
    a_psd.grid(True, alpha=0.3)
    if shown:
        a_psd.legend(fontsize=7, loc="upper right")
    head = title_of(q)
    if errors:
        b, a = errors.get("before", {}), errors.get("after", {})
        nb, na = b.get("nrms"), a.get("nrms")
        if nb is not None and na is not None and np.isfinite(nb) and np.isfinite(na):
            head += f": NRMS {nb:.3f} before, {na:.3f} after"
    fig.suptitle(head, fontsize=11, x=0.06, ha="left")
    return png_bytes(fig)


def _arr(v: Sequence) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in v], dtype=float)


def frequency_figure(q: str, input_q: str, before: Mapping, after: Mapping) -> bytes:
    """Bode plot of ``q`` per foot of ``input_q``: measured H1 (solid where the coherence is >= 0.6), the
    before and after replays' responses, and the measured coherence."""
    plt = _plt()
    unit, in_unit = unit_of(q), unit_of(input_q)
    # dB of the displayed units: the curves are in internal units per internal unit
    gain_db = 20.0 * np.log10(abs(float(from_internal(1.0, unit))) / abs(float(from_internal(1.0, in_unit))))
    om = np.asarray(after["omega_rad_s"], float)
    coh = _arr(after["measured"]["coherence"])
    ok = np.nan_to_num(coh) >= COHERENCE_MIN
    mag_m = _arr(after["measured"]["magnitude_db"]) + gain_db
    ph_m = _arr(after["measured"]["phase_deg"])
    fig, ax = plt.subplots(3, 1, figsize=(4.6, 5.6), sharex=True, gridspec_kw={"height_ratios": (2, 2, 1)})
    ax[0].semilogx(om, mag_m, color="0.7", lw=0.8)
    ax[0].semilogx(om, np.where(ok, mag_m, np.nan), color=MEASURED[0], lw=1.3, label="measured (H1)")
    ax[1].semilogx(om, ph_m, color="0.7", lw=0.8)
    ax[1].semilogx(om, np.where(ok, ph_m, np.nan), color=MEASURED[0], lw=1.3)
    for curve, (colour, label), ls in ((before, BEFORE, "--"), (after, AFTER, "-")):
        mag = _arr(curve["replay"]["magnitude_db"]) + gain_db
        ph = align_phase_deg(ph_m, _arr(curve["replay"]["phase_deg"]), ok)
        j = curve.get("cifer_j")
        lab = label.split(":")[0] + (f" (J = {j:.0f})" if j is not None and np.isfinite(j) else "")
        ax[0].semilogx(om, mag, color=colour, ls=ls, lw=1.0, label=lab)
        ax[1].semilogx(om, ph, color=colour, ls=ls, lw=1.0)
    ax[2].semilogx(om, coh, color=MEASURED[0], lw=1.0)
    ax[2].axhline(COHERENCE_MIN, color="tab:green", lw=0.8, ls=":", label=f"g^2 = {COHERENCE_MIN}")
    ax[2].set_ylim(0, 1.02)
    ax[0].set_ylabel(f"|{q} / {input_q}|\n[dB re 1 {unit}/{in_unit}]")
    ax[1].set_ylabel("phase [deg]")
    ax[2].set_ylabel("coherence g^2")
    ax[2].set_xlabel("frequency omega [rad/s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    _plain_log(ax[2].xaxis, float(om.min()), float(om.max()))
    ax[0].legend(fontsize=7, loc="best")
    ax[2].legend(fontsize=7, loc="lower left")
    ax[0].set_title(f"{display_name(q)} / {display_name(input_q)}", fontsize=10)
    fig.subplots_adjust(left=0.2, right=0.97, top=0.94, bottom=0.09, hspace=0.1)
    return png_bytes(fig)


def spectra_figure(t: np.ndarray, q: str, measured: np.ndarray, before: np.ndarray, after: np.ndarray,
                   band_max_rad_s: float) -> bytes:
    """Without an input: the spectra (Welch, 8 s windows) of the measured channel and of both replays."""
    plt = _plt()
    unit = unit_of(q)
    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    shown = []
    for series, (colour, label), ls in ((measured, MEASURED, "-"), (before, BEFORE, "--"), (after, AFTER, "-")):
        s = from_internal(np.asarray(series, float), unit)
        if np.all(np.isfinite(s)) and np.ptp(s) > 0:
            om, psd = spectrum(t, s, band_max_rad_s)
            ax.semilogy(om, np.where(psd > 0, psd, np.nan), color=colour, ls=ls, lw=1.0, label=label.split(":")[0])
            shown.append(psd)
    _log_limits(ax, "y", shown)
    ax.set_xlabel("frequency omega [rad/s]")
    ax.set_ylabel(f"PSD [{unit}^2 / (rad/s)]")
    ax.set_title(f"spectrum of {display_name(q)}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.2, right=0.97, top=0.9, bottom=0.14)
    return png_bytes(fig)


def interval_figure(rows: Sequence[tuple[str, float, float, float, str]]) -> bytes:
    """Each fitted effect's value with its 95 % interval, one row per parameter, each axis scaled to its own
    interval, zero marked when it is near (``rows``: label, value, ci95 low, ci95 high, parameter name)."""
    plt = _plt()
    fig, axes = plt.subplots(len(rows), 1, figsize=(7.0, 0.9 + 0.75 * len(rows)), squeeze=False)
    for ax, (label, v, lo, hi, unit) in zip(axes[:, 0], rows):
        ax.errorbar([v], [0], xerr=[[v - lo], [hi - v]], fmt="o", color="tab:blue", capsize=6, lw=1.5)
        w = max(hi - lo, 1e-12 * max(abs(v), 1.0))
        if lo - 0.6 * w <= 0.0 <= hi + 0.6 * w:
            ax.axvline(0.0, color="0.5", lw=0.6)
        ax.set_xlim(lo - 0.6 * w, hi + 0.6 * w)
        ax.set_yticks([])
        ax.set_ylabel(label, rotation=0, ha="right", va="center", fontsize=8)
        ax.set_xlabel(f"{unit}: {v:.4g}, 95 % interval [{lo:.4g}, {hi:.4g}]", fontsize=8)
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 0].set_title("fitted effects: value and 95 % interval", fontsize=10)
    fig.tight_layout(pad=0.4)
    return png_bytes(fig)


WITHOUT_TERM, WITH_TERM = ("tab:red", "model without the term"), ("tab:green", "model with the proposed term")


def proposal_figure(t: np.ndarray, rows: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                    title: str) -> bytes:
    """A proposed term's effect, one row per channel (``rows``: quantity, measured, model without the term, model
    with it; internal units): the time histories over the whole record and the residuals without and with."""
    plt = _plt()
    height_in = 0.9 + 1.9 * len(rows)
    fig, axes = plt.subplots(len(rows), 2, figsize=(12.5, height_in), squeeze=False, sharex=True,
                             gridspec_kw={"width_ratios": (2.0, 1.0)})
    for (q, measured, without, with_), (ax, rx) in zip(rows, axes):
        unit = unit_of(q)
        y, y0, y1 = (from_internal(np.asarray(a, float), unit) for a in (measured, without, with_))
        _histories(ax, rx, t, y, (y0, WITHOUT_TERM, "residual without"), (y1, WITH_TERM, "residual with"))
        ax.set_ylabel(f"{display_name(q)}\n[{unit}]", fontsize=8)
    axes[0, 0].legend(loc="upper right", fontsize=7, ncol=3, framealpha=0.8)
    axes[0, 1].legend(loc="upper right", fontsize=7, ncol=2, framealpha=0.8)
    axes[0, 0].set_title("measured and the model, whole record", fontsize=9)
    axes[0, 1].set_title("residual", fontsize=9)
    for a in axes[-1]:
        a.set_xlabel("time t [s]")
    fig.suptitle(title, fontsize=10, x=0.06, ha="left")
    fig.subplots_adjust(left=0.075, right=0.99, top=1 - 0.8 / height_in, bottom=0.5 / height_in, hspace=0.12,
                        wspace=0.12)   # fixed margins: tight_layout took 2.1 s CPU, this 1.2
    return png_bytes(fig)
