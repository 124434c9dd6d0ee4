"""Run a clearance: sequential rounds of the clearance's study on the study runner (local pool, this process
or a Dask cluster), each point sampled until its interval decides it.

Round ``r`` flies the first ``samples_min * 2^r`` samples (at most ``samples_max``) at every point still
undecided and not above a refused airspeed of its (axis value, mode). Every run is stored as it finishes
(conex_jsb.study.store): a killed clearance started again replays the same rounds, finds their runs in the
store and runs only the missing ones. A decision uses exactly the samples of its round, so a resumed clearance
decides what an uninterrupted one does.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import pandas as pd

from ..study.runner import run_study
from .envelope import REFUSED, UNDECIDED, Envelope, envelope
from .spec import Clearance


@dataclass
class ClearanceSummary:
    out_dir: Path
    envelope: Envelope
    rounds: list[dict]
    n_run: int                # runs flown by this invocation
    n_resumed: int            # runs found in the store
    elapsed_s: float
    where: str
    files: list[Path] = field(default_factory=list)

    @property
    def n_runs(self) -> int:
        return self.envelope.n_runs

    def rate_runs_s(self) -> float:
        return self.n_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")

    def text(self) -> str:
        rounds = f"{len(self.rounds)} round{'s' if len(self.rounds) != 1 else ''}"
        return (f"{self.n_runs} runs in {rounds} ({self.n_run} run now, {self.rate_runs_s():.2f} "
                f"runs/s on {self.where}; {self.n_resumed} already done); {len(self.envelope.failures)} did not "
                f"finish; results in {self.out_dir}")


def _used(rows: pd.DataFrame, samples: int, count: dict[int, int]) -> pd.DataFrame:
    """The stored runs a decision uses: sample ``j < count[point]`` of each point (point = case_id // samples)."""
    point, sample = rows["case_id"] // samples, rows["case_id"] % samples
    return rows[sample < point.map(count).fillna(0)]


def run_clearance(cl: Clearance, out_dir: str | Path, scheduler: Any = None, workers: int | None = None,
                  progress: bool = True, on_rows: Callable[[list[dict]], None] | None = None) -> ClearanceSummary:
    """Fly the clearance's runs round by round into ``out_dir`` and decide each point (conex_jsb.clearance.envelope).
    ``scheduler`` / ``workers``: as :func:`conex_jsb.study.runner.run_study`."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    study = cl.study
    S = study.samples
    cases = study.cases()
    n_points = len(cases) // S
    count = {c: 0 for c in range(n_points)}
    active = set(range(n_points))
    n = cl.samples_min
    rounds, n_run, where = [], 0, "this process"
    keys = ([cl.axis_key] if cl.axis_key else []) + ["run.control", "run.airspeed_kt"]
    while active:
        for c in active:
            count[c] = n
        want = [cases[c * S + j] for c in sorted(active) for j in range(n)]
        s = run_study(study, out, scheduler=scheduler, workers=workers, progress=progress, on_rows=on_rows,
                      cases=want, label=f"clearance {cl.name}: {len(active)} points x {n} samples")
        n_run, where = n_run + s.n_run, s.where
        rows = _used(pd.read_parquet(s.results), S, count)
        env = envelope(cl, rows)
        rounds.append({"samples": n, "points": len(active), "runs": len(want), "run_now": s.n_run})
        if n >= S:
            break
        point_of = {tuple(cases[c * S].params[k] for k in keys): c for c in range(n_points)}
        still = set()
        for _, g in env.points.groupby(keys[:-1], sort=False):
            g = g.sort_values("run.airspeed_kt")
            refused = False
            for _, p in g.iterrows():
                c = point_of[tuple(p[k] for k in keys)]
                if not refused and p["decision"] == UNDECIDED and c in active:
                    still.add(c)
                refused = refused or p["decision"] == REFUSED
        active = still
        n = min(2 * n, S)
    rows = _used(pd.read_parquet(out / "results.parquet"), S, count)
    env = envelope(cl, rows)
    return ClearanceSummary(out, env, rounds, n_run, env.n_runs - n_run, time.perf_counter() - t0, where)
