"""The result store: one Parquet file per finished task under ``OUT/parts/``, written atomically, so an
interrupted study loses no finished run and resumes where it stopped; ``OUT/results.parquet`` is the
consolidated table, rewritten at the end of each invocation.

Layout of ``OUT/``::

    study.toml          the study file as given (for the record)
    study.json          name, fingerprint (what decides the results), columns
    parts/part-*.parquet  finished rows, one file per task
    results.parquet     every row, sorted by case_id (pandas.read_parquet("OUT/results.parquet"))
    plots/*.png         envelopes (``--plot``)
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..runfile import atomic_write
from .spec import EFFECTIVE, Study, StudyError

FIXED = (("case_id", pa.int64()), ("status", pa.string()), ("error", pa.string()), ("t_fail_s", pa.float64()),
         ("elapsed_s", pa.float64()))


def schema(study: Study) -> pa.Schema:
    fields = [pa.field(n, t) for n, t in FIXED]
    types = {"float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}
    for p in study.params:
        fields.append(pa.field(p.key, types[p.vtype]))
    for n in EFFECTIVE:
        fields.append(pa.field(n, pa.float64()))
    for m in study.metric_names():
        fields.append(pa.field(m, pa.string() if m == "min_damping_mode" else pa.float64()))
    meta = {"study": study.name, "fingerprint": study.fingerprint(), "kind": study.kind,
            "params": json.dumps([p.key for p in study.params]), "metrics": json.dumps(study.metric_names())}
    return pa.schema(fields, metadata=meta)


class ResultStore:
    def __init__(self, out_dir: str | Path, study: Study):
        self.dir = Path(out_dir)
        self.parts = self.dir / "parts"
        self.study = study
        self.schema = schema(study)

    def open(self) -> set[int]:
        """Create or reopen ``OUT``; returns the case ids already finished. Refuses a directory that holds
        another study's results."""
        self.parts.mkdir(parents=True, exist_ok=True)
        meta_path = self.dir / "study.json"
        fp = self.study.fingerprint()
        if meta_path.exists():
            old = json.loads(meta_path.read_text(encoding="utf-8"))
            if old.get("fingerprint") != fp:
                raise StudyError(f"--out {self.dir} holds the results of another study ('{old.get('name')}', "
                                 f"fingerprint {old.get('fingerprint')}; this one is {fp}): use a new --out "
                                 f"directory, or delete {self.dir} to start over")
        else:
            atomic_write(meta_path, json.dumps({"name": self.study.name, "fingerprint": fp, "kind": self.study.kind,
                                                "n_cases": self.study.n_cases(), "columns": self.schema.names},
                                               indent=2))
            if self.study.source:
                atomic_write(self.dir / "study.toml", self.study.source)
        return {int(r["case_id"]): r["status"] for r in self.read_rows()}

    def write(self, rows: list[dict]) -> Path:
        """One finished task's rows, atomically (a crash leaves either the whole file or none)."""
        table = pa.Table.from_pylist([{n: r.get(n) for n in self.schema.names} for r in rows], schema=self.schema)
        ids = [r["case_id"] for r in rows]
        path = self.parts / f"part-{min(ids):07d}-{max(ids):07d}-{uuid.uuid4().hex[:8]}.parquet"
        atomic_write(path, lambda tmp: pq.write_table(table, tmp))
        return path

    def read_table(self) -> pa.Table:
        """Every stored row; a case stored twice (a retried failure) keeps its newest row."""
        files = sorted(self.parts.glob("part-*.parquet"), key=lambda p: p.stat().st_mtime_ns)
        if not files:
            return self.schema.empty_table()
        table = pa.concat_tables([pq.read_table(f, schema=self.schema) for f in files])
        last = {cid: i for i, cid in enumerate(table.column("case_id").to_pylist())}   # later files win
        return table.take(pa.array([last[cid] for cid in sorted(last)], type=pa.int64()))

    def read_rows(self) -> list[dict]:
        return self.read_table().to_pylist()

    def consolidate(self) -> Path:
        path = self.dir / "results.parquet"
        table = self.read_table()
        atomic_write(path, lambda tmp: pq.write_table(table, tmp))
        return path
