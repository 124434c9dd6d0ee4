"""Plots of the analysis (matplotlib, Agg): paper Figs. 6, 8, 13, 14 and 15 redone."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..units import deg_to_rad, rad_to_deg


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only, no display), imported on use."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_trim(records: list[dict], path: str | Path, slack_kt: float | None = None) -> Path:
    """Fig. 6: hook force magnitudes, direction angles and load attitude against airspeed."""
    plt = pyplot()
    v = [r["airspeed_kt"] for r in records]
    fig, ax = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
    for a, (q, unit, ylabel) in zip(ax, (("tau", "g", "hook force, g"), ("theta", "deg", "deg"), ("phi", "deg", "deg"))):
        for end, tag in (("fwd", "F"), ("rear", "R")):
            a.plot(v, [r[f"{q}_{end}_{unit}"] for r in records], label=f"{q}_{tag}")
        a.set_ylabel(ylabel)
    for q in ("psi", "phi", "theta"):
        ax[3].plot(v, [r[f"{q}_deg"] for r in records], label=f"{q}_L")
    ax[3].set_ylabel("deg")
    ax[3].set_xlabel("airspeed, kt")
    for a in ax:
        if slack_kt is not None:
            a.axvline(slack_kt, color="k", ls=":", lw=1)
        a.legend(loc="best", fontsize=8)
        a.grid(True, alpha=0.3)
    ax[0].set_title("Trim of the isolated load (cf. paper Fig. 6)")
    return save_figure(fig, path)


def plot_lco(rows: list[dict], path: str | Path, reference_rows: list[dict] | None = None,
             aim_fraction: float | None = None, band_rad_s: tuple[float, float] = (2.5, 4.5),
             rows_4k: list[dict] | None = None) -> Path:
    """Fig. 8: LCO amplitudes of the Euler angles and the LCO frequency against airspeed, with the paper's
    80 and 100 kt tunnel points (with the aim as error bars when given) and its frequency band; optionally the
    reference model's runs (dashed) and the 4K's points."""
    plt = pyplot()
    v = [r["airspeed_kt"] for r in rows]
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    colours = {"psi": "C0", "phi": "C1", "theta": "C2"}
    for q in ("psi", "phi", "theta"):
        ax[0].plot(v, [r["amplitude_deg"][q] for r in rows], "o-", color=colours[q], label=f"{q}_L")
        if reference_rows:
            ax[0].plot([r["airspeed_kt"] for r in reference_rows], [r["amplitude_deg"][q] for r in reference_rows],
                       "x--", color=colours[q], alpha=0.6, label=f"{q}_L, reference preset")
    if rows_4k:
        for q in ("psi", "phi"):
            ax[0].plot([r["airspeed_kt"] for r in rows_4k], [r["amplitude_deg"][q] for r in rows_4k], "s",
                       mfc="none", color=colours[q], label=f"{q}_L, 4K")
    for vals, marker, name in (([20, 27], "k^", "paper psi (tunnel)"), ([15, 20], "kv", "paper phi (tunnel)")):
        err = None if aim_fraction is None else [aim_fraction * x for x in vals]
        ax[0].errorbar([80, 100], vals, yerr=err, fmt=marker, capsize=4, label=name)
    ax[0].set_ylabel("amplitude, deg")
    ax[1].plot(v, [r["lco_frequency_rad_s"] for r in rows], "o-", label="ours")
    if reference_rows:
        ax[1].plot([r["airspeed_kt"] for r in reference_rows], [r["lco_frequency_rad_s"] for r in reference_rows],
                   "x--", alpha=0.6, label="reference preset")
    ax[1].axhspan(*band_rad_s, color="0.85", label="paper range")
    ax[1].set_ylabel("LCO frequency, rad/s")
    ax[1].set_xlabel("airspeed, kt")
    for a in ax:
        a.legend(fontsize=7)
        a.grid(True, alpha=0.3)
    ax[0].set_title("LCO amplitude and frequency (cf. paper Fig. 8)")
    return save_figure(fig, path)


def plot_frf(frf, model_h: np.ndarray | None, path: str | Path, title: str, unit: str) -> Path:
    """Fig. 13: magnitude, phase and coherence of an estimated response, with the linear model's overlaid."""
    plt = pyplot()
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    w = frf.omega_rad_s
    ax[0].semilogx(w, frf.magnitude_db, label="from time data")
    ax[1].semilogx(w, frf.phase_deg, label="from time data")
    if model_h is not None:
        from .freqresp import COHERENCE_MIN, align_phase_deg
        ax[0].semilogx(w, 20 * np.log10(np.abs(model_h)), "--", label="linear model")
        ph = align_phase_deg(frf.phase_deg, rad_to_deg(np.unwrap(np.angle(model_h))), frf.coherence >= COHERENCE_MIN)
        ax[1].semilogx(w, ph, "--", label="linear model")     # on the data's branch, not 360 deg away
    ax[2].semilogx(w, frf.coherence)
    ax[2].axhline(0.6, color="k", ls=":")
    ax[0].set_ylabel(f"|H|, dB ({unit})")
    ax[1].set_ylabel("phase, deg")
    ax[2].set_ylabel("coherence")
    ax[2].set_xlabel("frequency, rad/s")
    ax[0].set_title(title)
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    return save_figure(fig, path)


def plot_locus(table: dict, path: str | Path, slack_kt: float | None) -> Path:
    """Fig. 15: eigenvalues against airspeed, before and after rear-cable slack."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 5), sharey=True, layout="constrained")
    for name, rows in sorted(table.items()):
        a = np.array(rows)
        for k, sel in enumerate([a[:, 0] <= (slack_kt or 1e9), a[:, 0] > (slack_kt or 1e9)]):
            if sel.any():
                sc = ax[k].scatter(a[sel, 1], a[sel, 2], c=a[sel, 0], s=12, cmap="viridis", vmin=0, vmax=200)
                ax[k].annotate(name, (a[sel, 1][-1], a[sel, 2][-1]), fontsize=6)
    for k, label in enumerate(["before rear-cable slack", "after rear-cable slack"]):
        ax[k].axvline(0, color="k", lw=0.8)
        ax[k].set_title(label)
        ax[k].set_xlabel("real, rad/s")
        ax[k].grid(True, alpha=0.3)
    ax[0].set_ylabel("imag, rad/s")
    fig.colorbar(sc, ax=ax, label="airspeed, kt")
    return save_figure(fig, path)


def plot_eigenvectors(modes: list, path: str | Path, min_share: float = 0.05) -> Path:
    """Fig. 14: each mode's normalised eigenvector as arrows in the complex plane, longest = 1."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(modes), figsize=(5 * len(modes), 5), subplot_kw={"projection": "polar"},
                             layout="constrained")
    axes = np.atleast_1d(axes)
    for ax, m in zip(axes, modes):
        wmax = max(m.weights.values())
        for name, w in m.weights.items():
            if w >= min_share * sum(m.weights.values()):
                th = deg_to_rad(m.phases_deg[name])
                ax.annotate("", xy=(th, w / wmax), xytext=(0, 0), arrowprops=dict(arrowstyle="->"))
                ax.text(th, w / wmax * 1.08, name, fontsize=7)
        ax.set_rmax(1.2)
        ax.set_title(f"{m.name}\n{m.real_rad_s:.3f} {m.imag_rad_s:+.2f}j rad/s", fontsize=9)
    return save_figure(fig, path)


def save_figure(fig, path, bbox_inches: str | None = None) -> Path:
    """Write ``fig`` to ``path`` (folders made), 110 dpi, and close it; tight layout unless it has a layout
    engine or is cropped to ``bbox_inches`` (matplotlib's savefig option)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fig.get_layout_engine() is None and bbox_inches is None:
        fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches=bbox_inches)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path
