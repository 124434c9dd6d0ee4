"""Feeding simulation output to the telemetry sinks through one writer thread, the one writer mode.

``columns_of`` turns a run's recorded arrays (``t_s``, ``outputs`` in OUTPUT_NAMES order, internal units) into
docs/model.md columns. ``Feeder`` hands them, chunk by chunk as the simulation produces them, optionally paced to a
multiple of real time (waiting on the clock, never on the network), to a ``WriterThread`` that feeds the sinks:
beside the tunnel's numba kernel (``nogil``) it renders (numba, ``nogil``), compresses (zstd releases the GIL)
and writes one chunk while the next is computed. Sinks open in the caller's thread (a bad path fails at once);
a failing sink is dropped and reported in ``errors``, as is a writer thread that ended, and the run goes on.
Chunks and events share one bounded queue (``queue_chunks``): the log keeps the simulation's order, and a
simulation that outruns its writer waits for room, so a SIGKILL loses the unflushed second plus the chunks queued.
"""
from __future__ import annotations

import queue
import threading
import time
from types import SimpleNamespace
from typing import Any, Iterable, Mapping

import numpy as np

from .settings import load_settings
from .sink import ColumnsSink, n_rows, one_row

_STOP = object()
#: Paced, the rows due within this much wall time go to the sinks together (half the period of the fastest
#: MAVLink message, ATTITUDE at 50 Hz, so its wall-clock throttle never skips a due message).
FRAME_S = 0.01
#: Paced, a simulation this far behind the wall clock restarts the clock rather than catch up in a burst.
LATE_S = 0.1


def columns_of(t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None
               ) -> dict[str, np.ndarray]:
    """docs/model.md columns (units in the names) of a run's recorded outputs."""
    from ..runfile import columns_from_internal
    from ..sim.job import channels_by_quantity

    cols = columns_from_internal(channels_by_quantity(SimpleNamespace(t_s=np.asarray(t_s), outputs=outputs)))
    for k, v in (extra or {}).items():
        cols[k] = np.asarray(v, dtype=float)
    return cols


class WriterThread(ColumnsSink):
    """``sinks`` behind one sink, written from a thread (see the module). An error in one sink is reported
    once, that sink is closed and dropped, and the others (and the run) go on. ``writer`` (WriterSettings;
    None: the presets' ``[telemetry.writer]``) sets the queue's length and the wait at close."""

    def __init__(self, sinks: Iterable[Any], writer: Any = None):
        writer = writer or load_settings().writer
        self.sinks = list(sinks)
        self.close_timeout_s = writer.close_timeout_s
        self.cpu_s: float | None = None            # the writer thread's CPU time, after close
        self._queue: queue.Queue = queue.Queue(maxsize=writer.queue_chunks)
        self._thread: threading.Thread | None = None
        self.errors: list[str] = []

    def _each(self, method: str, *args: Any) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, method)(*args)
            except Exception as exc:  # a broken output must not end the run
                self.errors.append(f"{type(sink).__name__}.{method}: {exc}")
                if method != "close":
                    self.sinks.remove(sink)
                    try:
                        sink.close()
                    except Exception:
                        pass

    def open(self, meta: Mapping[str, Any]) -> None:
        self._each("open", meta)
        self._thread = threading.Thread(target=self._run, name="telemetry-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        cpu0 = time.thread_time()
        try:
            while (item := self._queue.get()) is not _STOP:
                method, *args = item
                self._each(*(("write_columns", columns_of(*args)) if method == "chunk" else item))
        except BaseException as exc:               # not a sink's error (_each keeps those): the thread's own
            self.errors.append(f"telemetry writer thread: {type(exc).__name__}: {exc}")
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
        if self._thread is not None and not any("ended early" in e for e in self.errors):
            self.errors.append("telemetry writer thread ended early; later output was dropped")

    def chunk(self, t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        """A chunk of recorded rows as the simulation recorded them (copied: the caller may reuse its arrays)."""
        extra = None if extra is None else {k: np.array(v, dtype=float) for k, v in extra.items()}
        self._put(("chunk", np.array(t_s, dtype=float), np.array(outputs, dtype=float), extra))

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        self._put(("write_columns", {k: np.array(v, dtype=float) for k, v in columns.items()}))

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._put(("event", t_s, kind, text))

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
            self.errors.append(f"telemetry writer thread still busy after {self.close_timeout_s:g} s; "
                               "the log holds what it flushed")
        self._thread = None
        self._each("close")


class Feeder:
    """Sinks fed chunk by chunk: ``open(meta)``, ``chunk(t_s, outputs)`` as often as the simulation has new
    rows (or ``write(sample)`` per row), ``close()``. ``realtime_factor``: rows are handed over when the
    wall clock reaches their time / factor. ``writer`` (WriterSettings) tunes the writer thread."""

    def __init__(self, sinks: Iterable[Any], realtime_factor: float | None = None, writer: Any = None):
        sinks = list(sinks)
        self.sink = WriterThread(sinks, writer)
        self.realtime_factor = realtime_factor
        self._t0_paced: float | None = None
        self._mavlink = next((s for s in sinks if hasattr(s, "control_step")), None) if realtime_factor else None
        for s in sinks:               # a sink's own events (MAVLink: a refused command) reach every sink
            if hasattr(s, "events_to"):
                s.events_to = self.event

    @property
    def control_step(self):
        """``on_control_step`` for a paced run with MAVLink: a ground station's parameter sets act from the
        next control step on (logged through this feeder's sinks). None otherwise: unpaced, the sinks see
        one chunk at a time and a ground station could not follow."""
        mav = self._mavlink
        return None if mav is None else lambda t_s, parameters: mav.control_step(t_s, parameters, self.event)

    def open(self, meta: Mapping[str, Any]) -> None:
        self.sink.open(meta)

    def chunk(self, t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        if not self.realtime_factor:                   # the writer thread makes the columns
            self.sink.chunk(t_s, outputs, extra)
        else:
            self.rows(columns_of(t_s, outputs, extra))

    def rows(self, columns: Mapping[str, np.ndarray]) -> None:
        """Unpaced, the whole chunk at once; paced, the rows that fall within each ``FRAME_S`` of wall
        time together, when the wall clock reaches the first of them."""
        f, n = self.realtime_factor, n_rows(columns)
        if not f:
            return self.sink.write_columns(columns) if n else None
        cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        t = cols["t_s"]
        i = 0
        while i < n:
            self.pace(float(t[i]))
            j = max(i + 1, int(np.searchsorted(t, t[i] + FRAME_S * f, "left")))    # one frame, late or not
            self.sink.write_columns({k: v[i:j] for k, v in cols.items()})
            i = j

    def pace(self, t_s: float) -> None:
        """Paced, wait until the wall clock reaches simulation time ``t_s`` / factor. The clock starts at the
        first time paced, not at open, and starts again when the simulation falls more than ``LATE_S``
        behind it (a slow first step, a busy machine): what was late is never caught up in a burst. A flight
        paces each step with it, so the outputs that leave the simulation itself (JSBSim's FlightGear
        packets) keep the same pace as the sinks."""
        f = self.realtime_factor
        if not f:
            return
        now = time.monotonic()
        if self._t0_paced is None or now - self._t0_paced - t_s / f > LATE_S:
            self._t0_paced = now - t_s / f
        ahead = t_s / f - (now - self._t0_paced)
        if ahead > 0:
            time.sleep(ahead)

    def write(self, sample: Mapping[str, float]) -> None:
        """One recorded row (a host flight's), paced like a chunk's."""
        self.rows(one_row(sample))

    def event(self, t_s: float, kind: str, text: str) -> None:
        self.sink.event(t_s, kind, text)

    def close(self) -> None:
        self.sink.close()

    @property
    def errors(self) -> list[str]:
        return self.sink.errors
