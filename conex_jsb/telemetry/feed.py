"""Feeding simulation output to telemetry sinks.

The simulation records arrays (``RunResult``: ``t_s``, ``outputs`` in
OUTPUT_NAMES order, internal units). ``columns_of`` turns them into the
MODEL.md columns (``phi_deg`` ...), ``samples`` walks them row by row, and
``Feeder`` hands rows to sinks, chunk by chunk as the simulation produces them,
optionally paced to a multiple of real time (for watching a run live; pacing
waits on the clock, never on the network)."""
from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any, Iterable, Iterator, Mapping

import numpy as np


def columns_of(t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None
               ) -> dict[str, np.ndarray]:
    """MODEL.md columns (units in the names) of a run's recorded outputs."""
    from ..runfile import columns_from_internal
    from ..sim.job import channels_by_quantity

    cols = columns_from_internal(channels_by_quantity(SimpleNamespace(t_s=np.asarray(t_s), outputs=outputs)))
    for k, v in (extra or {}).items():
        cols[k] = np.asarray(v, dtype=float)
    return cols


def preload() -> None:
    """Import what ``columns_of`` needs (before a writer process forks)."""
    from ..runfile import columns_from_internal  # noqa: F401
    from ..sim.job import channels_by_quantity  # noqa: F401


def samples(columns: Mapping[str, np.ndarray]) -> Iterator[dict[str, float]]:
    from .sink import rows_of

    return rows_of(columns)


class Feeder:
    """Sinks fed chunk by chunk: ``open(meta)``, ``chunk(t_s, outputs)`` as
    often as the simulation has new rows, ``close()``.

    ``mode`` (unpaced runs; ``[telemetry.writer] mode``, settings.WRITER_MODES
    without ``auto``, which telemetry_session resolves): ``"thread"``, the sinks
    run in a writer thread (threaded.py) and ``chunk`` only queues a copy of the
    raw rows; ``"process"`` (where fork exists), in a writer process
    (worker.py) and ``chunk`` copies the rows into its ring; ``"inline"``, in
    the caller's thread.
    ``writer`` (WriterSettings) tunes them."""

    def __init__(self, sinks: Iterable[Any], realtime_factor: float | None = None,
                 writer: Any = None, mode: str = "inline"):
        from . import worker
        from .sink import FanoutSink
        from .threaded import ThreadSink

        self.realtime_factor = realtime_factor
        if mode not in ("thread", "process", "inline"):
            raise ValueError(f"writer mode {mode!r}: expected thread, process or inline")
        if realtime_factor:
            mode = "inline"                     # paced: row by row against the clock, here
        if mode == "process" and worker.available():
            kw = {} if writer is None else {"max_batch_rows": writer.max_batch_rows,
                                            "batch_wait_s": writer.batch_wait_s,
                                            "close_timeout_s": writer.close_timeout_s}
            self.sink = worker.ProcessSink(sinks, **kw)
        elif mode == "thread":
            kw = {} if writer is None else {"max_chunks": writer.queue_chunks,
                                            "close_timeout_s": writer.close_timeout_s}
            self.sink = ThreadSink(sinks, **kw)
        else:
            self.sink = FanoutSink(sinks)
        self._t0_paced: float | None = None
        self.samples_written = 0
        self._mavlink = None
        if realtime_factor:
            from .mavlink.streamer import MavlinkSink
            self._mavlink = next((s for s in self.sink.sinks if isinstance(s, MavlinkSink)), None)

    @property
    def control_step(self):
        """``on_control_step`` for a paced run with MAVLink: a ground station's parameter sets act from the
        next control step on (logged through this feeder's sinks). None otherwise: unpaced, the sinks see
        one chunk at a time and a ground station could not follow."""
        if self._mavlink is None:
            return None
        mav = self._mavlink
        return lambda t_s, parameters: mav.control_step(t_s, parameters, self.event)

    def open(self, meta: Mapping[str, Any]) -> None:
        self.sink.open(meta)

    def chunk(self, t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        raw = getattr(self.sink, "chunk", None)
        if raw is not None:                   # a writer thread or process: it makes the columns
            raw(t_s, outputs, extra)
            self.samples_written += len(t_s)
            return
        self.rows(columns_of(t_s, outputs, extra))

    def rows(self, columns: Mapping[str, np.ndarray]) -> None:
        """Unpaced, the whole chunk goes to the sinks at once (``write_columns``:
        each sink picks with numpy the rows it needs); paced, row by row."""
        f = self.realtime_factor
        if not f:
            from .sink import n_rows

            cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
            n = n_rows(cols)
            if n:
                self.sink.write_columns(cols)
                self.samples_written += n
            return
        for s in samples(columns):
            if f:
                if self._t0_paced is None:      # the clock starts at the first row, not at open (a first
                    self._t0_paced = time.monotonic() - s["t_s"] / f   # chunk's set-up must not become a burst)
                ahead = s["t_s"] / f - (time.monotonic() - self._t0_paced)
                if ahead > 0:
                    time.sleep(ahead)
            self.sink.write(s)
            self.samples_written += 1

    def event(self, t_s: float, kind: str, text: str) -> None:
        self.sink.event(t_s, kind, text)

    def close(self) -> None:
        self.sink.close()

    @property
    def errors(self) -> list[str]:
        return self.sink.errors
