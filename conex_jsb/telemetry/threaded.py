"""The telemetry in a writer thread, beside a simulation that releases the GIL.

``ThreadSink`` runs sinks (MCAP, MAVLink) in one thread of the simulation's
process. It is for simulations whose work runs in compiled code without the
GIL: the tunnel run's numba kernel (``sim.integrate.run_tunnel_chunk``,
``nogil=True``) computes a 5 s chunk while the thread formats (numba,
``nogil``), compresses (zstd releases the GIL) and writes the chunk before.
No fork, no pipe, no shared memory: opening and closing cost what the sinks
cost (about 1-3 ms against 6-8 ms for a writer process; docs/telemetry.md,
Cost). Where the simulation holds the GIL (a JSBSim host flight, stepped from
Python), a thread competes with it for the interpreter and the writer process
(``worker.ProcessSink``) is the better choice.

* Errors surface where they did: the sinks are opened by ``open`` in the
  caller's thread (a bad path or target fails at once); errors met by the
  writer thread are collected and reported in ``errors``; a failing sink is
  dropped, the run goes on.
* Order: chunks and events go through one queue, so the log holds them in the
  order the simulation produced them.
* Crash safety: the MCAP sink flushes every ``flush_interval_s`` as always.
  The queue is bounded (``max_chunks``); a simulation that outruns its writer
  waits for room, so what a SIGKILL loses is the unflushed second plus at most
  ``max_chunks`` chunks that the thread had not taken yet, a few ms of work.
* The simulation never waits on the network: the MAVLink sink's own sender
  thread does the sending; it may wait on the writer when the queue is full,
  which is the time the log takes to write.
"""
from __future__ import annotations

import queue
import threading
import time
from typing import Any, Iterable, Mapping

import numpy as np

from .sink import BesideSink, FanoutSink

_STOP = object()


class ThreadSink(BesideSink):
    """``sinks`` behind one sink, written from a thread (see the module)."""

    def __init__(self, sinks: Iterable[Any], max_chunks: int = 4, close_timeout_s: float = 30.0):
        if max_chunks < 1:
            raise ValueError(f"max_chunks = {max_chunks!r}: must be >= 1")
        self.fan = FanoutSink(sinks)
        self.close_timeout_s = close_timeout_s
        self.cpu_s: float | None = None            # the writer thread's CPU time, after close
        self._queue: queue.Queue = queue.Queue(maxsize=max_chunks)
        self._thread: threading.Thread | None = None
        self._errors: list[str] = []

    def open(self, meta: Mapping[str, Any]) -> None:
        self.fan.open(meta)
        self._thread = threading.Thread(target=self._run, name="telemetry-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from .feed import columns_of

        cpu0 = time.thread_time()
        try:
            while True:
                item = self._queue.get()
                if item is _STOP:
                    return
                kind, args = item
                if kind == "chunk":
                    self.fan.write_columns(columns_of(*args))
                elif kind == "columns":
                    self.fan.write_columns(args)
                elif kind == "row":
                    self.fan.write(args)
                else:
                    self.fan.event(*args)
        except Exception as exc:                   # never reached by a sink's error (FanoutSink keeps those)
            self._errors.append(f"telemetry writer thread: {type(exc).__name__}: {exc}")
        finally:
            self.cpu_s = time.thread_time() - cpu0

    def _put(self, item) -> None:
        """Queue ``item``, waiting while the queue is full; dropped (and said once) if the thread has ended."""
        while self._thread is not None and self._thread.is_alive():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:
                continue
        if self._thread is not None and not self._errors:
            self._errors.append("telemetry writer thread ended early; later output was dropped")

    def chunk(self, t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        """A chunk of recorded rows as the simulation recorded them (copied: the caller may reuse its arrays)."""
        extra = None if extra is None else {k: np.array(v, dtype=float) for k, v in extra.items()}
        self._put(("chunk", (np.array(t_s, dtype=float), np.array(outputs, dtype=float), extra)))

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        self._put(("columns", {k: np.array(v, dtype=float) for k, v in columns.items()}))

    def write(self, sample: Mapping[str, float]) -> None:
        self._put(("row", dict(sample)))

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._put(("event", (t_s, kind, text)))

    def close(self) -> None:
        """End of input: the thread writes what is queued; then the sinks close (files finished, MAVLink
        stopped). Waits at most ``close_timeout_s`` for the thread."""
        if self._thread is None:
            return
        if self._thread.is_alive():
            try:
                self._queue.put(_STOP, timeout=self.close_timeout_s)
            except queue.Full:
                pass
            self._thread.join(self.close_timeout_s)
        if self._thread.is_alive():
            self._errors.append(f"telemetry writer thread still busy after {self.close_timeout_s:g} s; "
                                "the log holds what it flushed")
        self._thread = None
        self.fan.close()
