"""The envelope from the runs: per (axis value, control mode, airspeed) the probability of exceeding each
criterion with its interval, the decision, the cleared airspeed, the binding criterion and parameter.

- A run exceeds a criterion when its metric is beyond the limit, or when it did not finish (status other than
  ``ok``: diverged, tumbled, no equilibrium, error): such a run exceeds every criterion and is listed.
- The interval of a probability ``k / n`` is Clopper-Pearson (exact) or Wilson at ``confidence``
  (scipy.stats.binomtest); with no uncertain input the runs are deterministic and the interval is the point.
  The quasi-random samples (scrambled Sobol) estimate the probability with less spread than independent draws,
  so the binomial interval is conservative for them.
- A point is *cleared* when the upper end of its interval is below ``exceedance_probability_max``, *refused*
  when the lower end is above it, else *undecided* (sampled further, up to ``samples_max``; undecided at the end
  counts as not cleared).
- The cleared airspeed of (axis value, mode) is the highest tested airspeed that is cleared with every slower
  one (:func:`conex_jsb.study.envelope.cleared_to`, the deterministic sweep's rule); its band reaches to the
  highest airspeed not refused with every slower one.
- The binding criterion is the most probable exceedance at the first airspeed not cleared; the sensitivity
  ranks the uncertain inputs by the Spearman correlation of each sample's own cleared airspeed (the samples are
  the same at every airspeed) with the input, and says by how much the mean cleared airspeed of the samples in
  the input's upper third differs from that of its lower third.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..study.envelope import cleared_to
from .spec import RUN_FAILED, Clearance

CLEARED, REFUSED, UNDECIDED = "cleared", "refused", "undecided"


def proportion_interval(k: int, n: int, confidence: float, method: str, deterministic: bool = False
                        ) -> tuple[float, float]:
    """Two-sided interval of a probability from ``k`` exceedances in ``n`` runs; the point when deterministic."""
    if n == 0:
        return (0.0, 1.0)
    if deterministic:
        return (k / n, k / n)
    from scipy.stats import binomtest
    ci = binomtest(int(k), int(n)).proportion_ci(confidence, method="exact" if method == "clopper-pearson" else "wilson")
    return (float(ci.low), float(ci.high))


def decide(low: float, high: float, p_max: float) -> str:
    return CLEARED if high < p_max else REFUSED if low > p_max else UNDECIDED


def exceedances(cl: Clearance, rows: pd.DataFrame) -> pd.DataFrame:
    """One column per criterion (and ``run_failed``, ``any``): whether each run exceeds it."""
    failed = rows["status"] != "ok"
    out = pd.DataFrame({RUN_FAILED: failed}, index=rows.index)
    for c in cl.criteria:
        out[c.name] = failed | ~rows[c.name].astype(float).map(lambda v: not c.exceeded(v))
    out["any"] = out.any(axis=1)
    return out


def _keys(cl: Clearance) -> list[str]:
    return ([cl.axis_key] if cl.axis_key else []) + ["run.control", "run.airspeed_kt"]


@dataclass
class Envelope:
    points: pd.DataFrame                 # one row per (axis value, mode, airspeed)
    boundary: list[dict]                 # one per (axis value, mode)
    failures: list[dict]                 # every run that did not finish
    sensitivity: list[dict] = field(default_factory=list)
    n_runs: int = 0


def envelope(cl: Clearance, rows: pd.DataFrame) -> Envelope:
    """The envelope of the stored runs ``rows`` (the study's results table)."""
    rows = rows.sort_values("case_id").reset_index(drop=True)
    ex = exceedances(cl, rows)
    names = [c.name for c in cl.criteria] + [RUN_FAILED]
    keys = _keys(cl)
    pts = []
    for combo, g in rows.groupby(keys, sort=False):
        combo = combo if isinstance(combo, tuple) else (combo,)
        e = ex.loc[g.index]
        n = len(g)
        p = {"n": n, **dict(zip(keys, combo))}
        for name in ["any"] + names:
            k = int(e[name].sum())
            lo, hi = proportion_interval(k, n, cl.confidence, cl.interval, cl.deterministic)
            tag = "" if name == "any" else f"{name}:"
            p.update({f"{tag}k": k, f"{tag}p": k / n, f"{tag}low": lo, f"{tag}high": hi})
        p["decision"] = decide(p["low"], p["high"], cl.p_max)
        pts.append(p)
    points = pd.DataFrame(pts)
    order = {v: i for i, v in enumerate(cl.control)}
    points = points.sort_values(keys, key=lambda s: s.map(order) if s.name == "run.control" else s,
                                ignore_index=True)
    boundary = []
    for combo, g in points.groupby(keys[:-1], sort=False):
        combo = combo if isinstance(combo, tuple) else (combo,)
        g = g.sort_values("run.airspeed_kt")
        speeds = g["run.airspeed_kt"].to_numpy(float)
        cleared = cleared_to(speeds, (g["decision"] == CLEARED).to_numpy())
        band = cleared_to(speeds, (g["decision"] != REFUSED).to_numpy())
        beyond = g[g["decision"] != CLEARED]
        at = beyond.iloc[0] if len(beyond) else g.iloc[-1]
        # the most probable; on a tie the failures bind when there are any, a criterion when there are none
        binding = max(names, key=lambda m: (at[f"{m}:p"], at[f"{m}:high"], (m == RUN_FAILED) == (at[f"{m}:p"] > 0)))
        b = {**dict(zip(keys[:-1], combo)), "cleared_kt": cleared, "band_kt": [cleared, band],
             "tested_kt": [float(speeds[0]), float(speeds[-1])], "runs": int(g["n"].sum()),
             "binding": {"criterion": binding, "at_kt": float(at["run.airspeed_kt"]),
                         "p": float(at[f"{binding}:p"]), "low": float(at[f"{binding}:low"]),
                         "high": float(at[f"{binding}:high"]), "beyond_tested": not len(beyond)}}
        b["sensitivity"] = _sensitivity(cl, rows, ex, combo, keys)
        # the binding input: the one that moves this mode's cleared airspeed most (None when none moves it)
        moving = [x for x in b["sensitivity"] if x["spearman"] != 0.0]
        b["binding"]["input"] = moving[0]["input"] if moving else None
        boundary.append(b)
    failures = [{"case_id": int(r["case_id"]), "status": r["status"], "error": r["error"],
                 **{k: r[k] for k in keys}, "sample": int(r["case_id"]) % cl.study.samples}
                for _, r in rows[rows["status"] != "ok"].iterrows()]
    return Envelope(points, boundary, failures, n_runs=len(rows))


def sample_cleared_kt(speeds: np.ndarray, exceeded: np.ndarray) -> np.ndarray:
    """Each sample's own cleared airspeed (rows: samples, columns: ``speeds`` ascending), by the envelope's rule;
    0 when it exceeds at the slowest."""
    return np.nan_to_num(np.array([cleared_to(speeds, ~row) for row in exceeded]), nan=0.0)


def _sensitivity(cl: Clearance, rows: pd.DataFrame, ex: pd.DataFrame, combo: tuple, keys: list[str]) -> list[dict]:
    """The uncertain inputs ranked by how much they move the cleared airspeed of this (axis value, mode)."""
    if cl.deterministic:
        return []
    from scipy.stats import spearmanr
    mask = np.ones(len(rows), dtype=bool)
    for k, v in zip(keys[:-1], combo):
        mask &= (rows[k] == v).to_numpy()
    sub = rows[mask].assign(sample=lambda d: d["case_id"] % cl.study.samples, exceeded=ex.loc[mask, "any"])
    table = sub.pivot(index="sample", columns="run.airspeed_kt", values="exceeded").dropna()
    if len(table) < 3:
        return []
    v = sample_cleared_kt(table.columns.to_numpy(float), table.to_numpy(bool))
    out = []
    for i, q in enumerate(cl.uncertain):
        x = cl.samples[table.index.to_numpy(), i]
        if isinstance(x[0], str) or np.ptp(x.astype(float)) == 0 or np.ptp(v) == 0:
            rho, moved = 0.0, 0.0
        else:
            x = x.astype(float)
            rho = float(spearmanr(x, v).statistic)
            lo, hi = np.quantile(x, [1 / 3, 2 / 3])
            moved = float(np.mean(v[x >= hi]) - np.mean(v[x <= lo]))
        out.append({"input": q.key, "spearman": 0.0 if math.isnan(rho) else rho, "moves_cleared_kt": moved,
                    "samples": int(len(table))})
    return sorted(out, key=lambda d: -abs(d["spearman"]))
