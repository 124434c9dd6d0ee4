"""Run a study: on a local process pool (default), in this process (``workers=0``), or on a Dask
distributed cluster (``scheduler="tcp://HOST:PORT"``, or a ``distributed.Client``).

The same tasks (chunks of ``batch_size`` cases, in case order) run either way, through the same function
(:func:`conex_jsb.study.kinds.run_task`), so the results are identical. Each finished task is written to the
store at once; cases already in the store are skipped (resume), failed ones too unless ``retry_failed``.
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .kinds import _describe, _row, run_task
from .spec import Case, Study
from .store import ResultStore


@dataclass
class StudySummary:
    out_dir: Path
    results: Path
    n_cases: int
    n_run: int          # run by this invocation
    n_resumed: int      # found finished in the store
    n_failed: int       # failed rows in the store after this invocation
    elapsed_s: float
    where: str

    def text(self) -> str:
        rate = self.n_run / self.elapsed_s if self.elapsed_s > 0 else float("nan")
        return (f"{self.n_cases} cases: {self.n_run} run now ({rate:.1f} runs/s on {self.where}), "
                f"{self.n_resumed} already done; {self.n_failed} failed; results in {self.results}")


def chunks(cases: list[Case], size: int) -> list[list[Case]]:
    return [cases[i:i + size] for i in range(0, len(cases), size)]


def _worker_init() -> None:
    # one numba thread per worker process: the parallelism is across workers
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")


def _local_task(study: Study, cases: list[Case]) -> list[dict]:
    return run_task(study, cases, threads=1)


class _Progress:
    """A rich progress bar with the running failure count (drawn only when enabled and on a terminal)."""

    def __init__(self, total: int, done: int, failed: int, enabled: bool, label: str):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        self.failed = failed
        self.bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(),
                            TextColumn("[red]{task.fields[failed]} failed"), TimeElapsedColumn(), TimeRemainingColumn(),
                            console=Console(stderr=True), disable=not (enabled and sys.stderr.isatty()))
        self.task = self.bar.add_task("study", total=total, completed=done, failed=failed)

    def __enter__(self):
        self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        self.bar.__exit__(*exc)

    def advance(self, rows: list[dict]) -> None:
        self.failed += sum(r["status"] != "ok" for r in rows)
        self.bar.update(self.task, advance=len(rows), failed=self.failed)


def run_study(study: Study, out_dir: str | Path, scheduler: Any = None, workers: int | None = None,
              progress: bool = True, retry_failed: bool = False,
              on_rows: Callable[[list[dict]], None] | None = None, cases: list[Case] | None = None,
              label: str = "") -> StudySummary:
    """Run every unfinished case of ``study`` (or of ``cases``, a part of them: a sequential clearance's next
    round) and store the rows under ``out_dir``; ``label`` names the progress bar (default: the study's name).

    ``scheduler``: None (local), a ``tcp://HOST:PORT`` address or a ``distributed.Client``.
    ``workers``: local processes (default: the CPU count); 0 runs in this process. Ignored with Dask.
    """
    t0 = time.perf_counter()
    store = ResultStore(out_dir, study)
    done = store.open()
    cases = study.cases() if cases is None else cases
    pending = [c for c in cases if c.case_id not in done or (retry_failed and done[c.case_id] != "ok")]
    n_resumed = len(cases) - len(pending)
    pending_ids = {c.case_id for c in pending}
    failed_before = sum(1 for cid, st in done.items() if st != "ok" and cid not in pending_ids)
    tasks = chunks(pending, study.batch_size)
    n_run = 0
    with _Progress(len(cases), n_resumed, failed_before, progress, label or f"study {study.name}") as bar:
        def finish(rows: list[dict]) -> None:
            nonlocal n_run
            store.write(rows)
            n_run += len(rows)
            bar.advance(rows)
            if on_rows:
                on_rows(rows)

        if scheduler is not None:
            where = _run_dask(study, tasks, scheduler, finish)
        elif workers == 0:
            where = "this process"
            for t in tasks:
                finish(_guarded(study, t))
        else:
            n = workers or os.cpu_count() or 1
            where = f"{n} local worker process{'es' if n > 1 else ''}"
            _run_pool(study, tasks, n, finish)
    results = store.consolidate()
    ids = {c.case_id for c in cases}
    n_failed = sum(r["status"] != "ok" for r in store.read_rows() if r["case_id"] in ids)
    return StudySummary(Path(out_dir), results, len(cases), n_run, n_resumed, n_failed,
                        time.perf_counter() - t0, where)


def _failed(study: Study, cases: list[Case], err: BaseException) -> list[dict]:
    """The rows of a task that died (recorded, not fatal)."""
    return [_row(study, c, "error", f"task failed: {_describe(err)}") for c in cases]


def _guarded(study: Study, cases: list[Case]) -> list[dict]:
    try:
        return _local_task(study, cases)
    except Exception as err:  # noqa: BLE001 - a task that died is recorded, not fatal
        return _failed(study, cases, err)


def _run_pool(study: Study, tasks: list[list[Case]], n: int, finish) -> None:
    import multiprocessing as mp
    ctx = mp.get_context("spawn")  # no inherited threads or numba state
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init) as pool:
        futures = {pool.submit(_local_task, study, t): t for t in tasks}
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for f in finished:
                t = futures.pop(f)
                try:
                    rows = f.result()
                except Exception as err:  # noqa: BLE001 - e.g. a worker process died
                    rows = _failed(study, t, err)
                finish(rows)


def _run_dask(study: Study, tasks: list[list[Case]], scheduler: Any, finish) -> str:
    from distributed import Client, as_completed
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        futures = client.map(_local_task, [study] * len(tasks), tasks, pure=False)
        origin = {f.key: t for f, t in zip(futures, tasks)}
        for f in as_completed(futures):
            try:
                rows = f.result()
            except Exception as err:  # noqa: BLE001 - a worker lost or a task errored
                rows = _failed(study, origin[f.key], err)
            finish(rows)
            f.release()
        return f"Dask cluster {client.scheduler.address} ({n_workers} workers)"
    finally:
        if own:
            client.close()
