"""Clearance plots from a study's results (matplotlib, Agg backend; no display needed).

- ``stable_envelope.png``: the highest airspeed up to which every tested speed is stable (LCO amplitude
  below ``metrics.stable_amplitude_deg`` and the run finished), against load weight, one line per sling length;
- ``lco_map.png``: LCO amplitude over airspeed and load weight, one panel per sling length (a colour map);
- ``slack_onset.png``: the slack-onset airspeed (static equilibrium and/or ramp run) against load weight,
  one line per sling length.

Each plot is drawn only when the results hold what it needs; :func:`plot_study` returns what it wrote.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..analysis.plots import pyplot, save_figure

MAX_PANELS = 6


def cleared_to(speeds_kt, ok) -> float:
    """The highest of ``speeds_kt`` (ascending) that is ``ok`` together with every slower one; NaN if the slowest
    is not (the one rule of a speed envelope: a speed is cleared only if every slower tested speed is)."""
    upto = np.cumprod(np.asarray(ok, dtype=bool)).astype(bool)
    return float(np.asarray(speeds_kt, dtype=float)[upto].max()) if upto.any() else math.nan


def stable_speed_table(df: pd.DataFrame, threshold_deg: float) -> pd.DataFrame:
    """Per (weight_lb, cable_length_ft): ``stable_to_kt``, the highest tested airspeed below which every tested
    speed is stable (NaN if the lowest is not), and ``tested_to_kt``, the highest tested speed."""
    rows = []
    for (w, L), g in df.groupby(["weight_lb", "cable_length_ft"]):
        g = g.sort_values("airspeed_kt")
        stable = (g["status"] == "ok") & (g["lco_amplitude_deg"] < threshold_deg)
        # a speed is cleared if it and every slower tested speed are stable
        by_speed = stable.groupby(g["airspeed_kt"]).all()
        rows.append({"weight_lb": w, "cable_length_ft": L, "stable_to_kt": cleared_to(by_speed.index, by_speed.values),
                     "tested_to_kt": float(g["airspeed_kt"].max())})
    return pd.DataFrame(rows)


def _lengths(df: pd.DataFrame) -> list[float]:
    ls = sorted(df["cable_length_ft"].dropna().unique())
    if len(ls) > MAX_PANELS:  # Monte Carlo on the length: bin it
        edges = np.quantile(df["cable_length_ft"], np.linspace(0, 1, MAX_PANELS + 1))
        df["cable_length_ft"] = pd.cut(df["cable_length_ft"], np.unique(edges), include_lowest=True).apply(
            lambda iv: round(iv.mid, 2)).astype(float)
        ls = sorted(df["cable_length_ft"].unique())
    return ls


def plot_study(results: str | Path | pd.DataFrame, out_dir: str | Path, threshold_deg: float = 1.0,
               title: str = "") -> list[Path]:
    plt = pyplot()

    df = pd.read_parquet(results) if not isinstance(results, pd.DataFrame) else results.copy()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    lengths = _lengths(df)

    if "lco_amplitude_deg" in df and df["airspeed_kt"].nunique() > 1:
        tab = stable_speed_table(df, threshold_deg)
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for L in lengths:
            t = tab[tab["cable_length_ft"] == L].sort_values("weight_lb")
            ax.plot(t["weight_lb"], t["stable_to_kt"], "o-", label=f"sling {L:g} ft")
        ax.set_xlabel("load weight [lb]")
        ax.set_ylabel("stable to [kt]")
        ax.set_title(title or f"stable-speed envelope (LCO amplitude < {threshold_deg:g} deg)")
        ax.grid(True, alpha=0.3)
        ax.legend()
        written.append(save_figure(fig, out / "stable_envelope.png", bbox_inches="tight"))
        tab.to_csv(out / "stable_envelope.csv", index=False)

    if "lco_amplitude_deg" in df:
        n = len(lengths) or 1
        fig, axes = plt.subplots(1, n, figsize=(4.2 * n + 1.0, 4.0), squeeze=False, sharey=True)
        ok = df[df["status"] == "ok"]
        vmax = float(np.nanmax(ok["lco_amplitude_deg"])) if len(ok) else 1.0
        sc = None
        for ax, L in zip(axes[0], lengths or [None]):
            g = ok if L is None else ok[ok["cable_length_ft"] == L]
            here = df[(df["cable_length_ft"] == L) if L is not None else np.full(len(df), True)]
            sc = ax.scatter(g["airspeed_kt"], g["weight_lb"], c=g["lco_amplitude_deg"], cmap="viridis", vmin=0,
                            vmax=max(vmax, 1e-6), s=60, marker="s")
            # a tumble is a result with no amplitude; other failures have no result
            tumbled, bad = here[here["status"] == "tumbled"], here[~here["status"].isin(("ok", "tumbled"))]
            if len(tumbled):
                ax.scatter(tumbled["airspeed_kt"], tumbled["weight_lb"], marker="v", color="black", s=60,
                           label="tumbled")
            if len(bad):
                ax.scatter(bad["airspeed_kt"], bad["weight_lb"], marker="x", color="red", s=50, label="failed")
            if len(tumbled) or len(bad):
                ax.legend(loc="upper left")
            ax.set_xlabel("airspeed [kt]")
            ax.set_title(f"sling {L:g} ft" if L is not None else "")
            ax.grid(True, alpha=0.3)
        axes[0][0].set_ylabel("load weight [lb]")
        if sc is not None:
            fig.colorbar(sc, ax=axes[0].tolist(), label="LCO amplitude [deg]")
        fig.suptitle(title or "LCO amplitude")
        written.append(save_figure(fig, out / "lco_map.png", bbox_inches="tight"))

    slack_cols = [c for c in ("static_slack_onset_kt", "slack_onset_kt") if c in df]
    if slack_cols:
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for c, style in zip(slack_cols, ("o-", "s--")):
            g = df.groupby(["cable_length_ft", "weight_lb"])[c].median().reset_index()
            for L in lengths:
                t = g[g["cable_length_ft"] == L]
                label = ("static" if c.startswith("static") else "ramp run") + f", sling {L:g} ft"
                ax.plot(t["weight_lb"], t[c], style, label=label)
        ax.set_xlabel("load weight [lb]")
        ax.set_ylabel("slack onset [kt]")
        ax.set_title(title or "rear-cable slack-onset airspeed")
        ax.grid(True, alpha=0.3)
        ax.legend()
        written.append(save_figure(fig, out / "slack_onset.png", bbox_inches="tight"))
    return written

