"""The telemetry in a writer process, beside the simulation.

``ProcessSink`` runs sinks (MCAP, MAVLink) in a forked child. The simulation's
process only copies each chunk of recorded rows, as it was recorded (times and
the raw output array), into a pipe; the child turns it into columns, formats,
compresses, writes and sends. On two cores the two run in parallel (the numba
kernel holds the GIL, so a thread would not). Chunks travel in batches: the
simulation's side keeps them ``batch_wait_s`` (or ``max_batch_rows``) and
sends them as one message; a child that has fallen behind also takes all that
waits in the pipe at once. So the writer wakes, and pays its costs per call,
once per batch, not per chunk; at the end the last batch is left to write.

* Errors surface where they did: the sinks are opened here, before the fork (a
  bad path or target fails ``open``), and every error the child meets comes
  back at ``close`` in ``errors``; a child that dies is an error, never a
  stalled run.
* Crash safety: the child flushes the MCAP chunk every ``flush_interval_s`` as
  the sink always does (a chunk may wait ``batch_wait_s`` on the simulation's
  side before it is sent). When the simulation's process dies (even SIGKILL) the
  child reads end-of-file, writes what it has and finishes the file (the
  batch not yet sent, at most ``batch_wait_s``, is lost); when the
  child is killed, the log loses at most the last ``flush_interval_s``.
* The simulation never waits on the network: only the child touches sockets.
  It may wait on the child when the child cannot keep up with it (the pipe is
  full): that is the time the log takes to write, and a run with MCAP on ends
  only when its log is written anyway.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any, Iterable, Mapping

import numpy as np

from .sink import FanoutSink, n_rows

#: Write ends of the pipes of writer processes this process runs: a child
#: closes them all, so each child sees end-of-file when its own parent goes.
_OPEN_PIPES: set[int] = set()
_F_SETPIPE_SZ = 1031                      # Linux fcntl: pipe capacity
#: What a sink's state after the run is made of (copied back from the child).
_STATE_ATTRS = ("stats", "messages_written")


def available() -> bool:
    return hasattr(os, "fork")


class ProcessSink:
    """``sinks`` behind one sink, run in a writer process (see the module)."""

    def __init__(self, sinks: Iterable[Any], max_batch_rows: int = 5000, batch_wait_s: float = 0.01,
                 close_timeout_s: float = 30.0, pipe_bytes: int = 1 << 20):
        self.fan = FanoutSink(sinks)
        self.max_batch_rows = max_batch_rows
        self.batch_wait_s = batch_wait_s
        self.cpu_s: float | None = None           # the writer's CPU time, after close
        self.close_timeout_s = close_timeout_s
        self.pipe_bytes = pipe_bytes
        self._errors: list[str] = []
        self._conn: Connection | None = None
        self._result: Connection | None = None
        self._pid: int | None = None
        self._buf: np.ndarray | None = None       # rows not sent yet: t_s | outputs | extra (see chunk)
        self._rows = 0
        self._shape: tuple = ()
        self._pending_since = 0.0

    @property
    def sinks(self) -> list:
        return self.fan.sinks

    @property
    def errors(self) -> list[str]:
        return self.fan.errors + self._errors

    # -- the simulation's process -----------------------------------------
    def open(self, meta: Mapping[str, Any]) -> None:
        self.fan.open(meta, threads=False)            # files created here: errors show now
        if not self.fan.sinks:
            return
        from . import feed

        feed.preload()                                # imports once per process, not once per child
        for s in self.fan.sinks:
            pre = getattr(s, "preload", None)
            if pre is not None:
                pre()
        r, w = os.pipe()
        rr, rw = os.pipe()
        try:
            import fcntl

            fcntl.fcntl(w, _F_SETPIPE_SZ, self.pipe_bytes)
        except (ImportError, OSError):
            pass                                      # the default capacity: the child just batches less
        pid = os.fork()
        if pid == 0:                                  # the writer
            code = 1
            try:
                os.close(w)
                os.close(rr)
                for fd in _OPEN_PIPES:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
                code = _child(self.fan, Connection(r, writable=False), Connection(rw, readable=False),
                              self.max_batch_rows)
            finally:
                os._exit(code)
        os.close(r)
        os.close(rw)
        for s in self.fan.sinks:
            detach = getattr(s, "detach", None)
            if detach is not None:
                detach()                              # the child owns the files now
        self._pid = pid
        _OPEN_PIPES.add(w)
        self._conn = Connection(w, readable=False)
        self._result = Connection(rr, writable=False)

    def _send(self, item: tuple, rows: np.ndarray | None = None) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send_bytes(pickle.dumps(item, protocol=pickle.HIGHEST_PROTOCOL))
            if rows is not None:
                self._conn.send_bytes(memoryview(rows).cast("B"))
        except OSError as exc:                        # the writer died: the run goes on without it
            self._errors.append(f"telemetry writer process: {exc.strerror or exc}; its outputs stopped")
            self._drop_pipe()

    def chunk(self, t_s: np.ndarray, outputs: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> None:
        """A chunk of the simulation's recorded rows, raw (``feed.columns_of``
        runs in the child). Copied into the batch buffer, which goes into the
        pipe when ``batch_wait_s`` has passed since its first row (or it holds
        ``max_batch_rows``): one message, so the writer wakes once per batch."""
        k = len(t_s)
        if not k or self._conn is None:
            return
        outputs = np.asarray(outputs, dtype=float).reshape(k, -1)
        keys = tuple(extra or ())
        shape = (outputs.shape[1], keys)
        if self._rows and (shape != self._shape or self._rows + k > len(self._buf)):
            self._send_pending()
        if not self._rows:
            width = 1 + outputs.shape[1] + len(keys)
            if self._buf is None or self._buf.shape != (max(self.max_batch_rows, k), width):
                self._buf = np.empty((max(self.max_batch_rows, k), width))
            self._shape = shape
            self._pending_since = time.monotonic()
        b, r, m = self._buf, self._rows, outputs.shape[1]
        b[r:r + k, 0] = t_s
        b[r:r + k, 1:1 + m] = outputs
        for j, key in enumerate(keys):
            b[r:r + k, 1 + m + j] = extra[key]
        self._rows = r + k
        if self._rows >= self.max_batch_rows or time.monotonic() - self._pending_since >= self.batch_wait_s:
            self._send_pending()

    def _send_pending(self) -> None:
        """The batch: a small header, then its rows' bytes straight from the buffer."""
        if self._rows and self._conn is not None:
            n, self._rows = self._rows, 0
            self._send(("chunk", n, self._shape[0], self._shape[1]), self._buf[:n])

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        if n_rows(columns):
            self._send_pending()
            self._send(("columns", {k: np.asarray(v, dtype=float) for k, v in columns.items()}))

    def write(self, sample: Mapping[str, float]) -> None:
        self._send_pending()
        self._send(("write", dict(sample)))

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._send_pending()
        self._send(("event", float(t_s), kind, text))

    def _drop_pipe(self) -> None:
        if self._conn is not None:
            _OPEN_PIPES.discard(self._conn.fileno())
            try:
                self._conn.close()
            except OSError:
                pass
            self._conn = None

    def close(self) -> None:
        """End of input: the child writes what is left, finishes the files and
        reports; waits at most ``close_timeout_s`` for it."""
        if self._pid is None:
            return
        self._send_pending()
        self._drop_pipe()
        report = None
        try:
            if self._result.poll(self.close_timeout_s):
                report = pickle.loads(self._result.recv_bytes())
        except (EOFError, OSError):
            pass
        self._result.close()
        if report is None:
            try:
                os.kill(self._pid, signal.SIGKILL)    # no report in time: a hung writer ends here
            except ProcessLookupError:
                pass
        if report is not None:                        # it is exiting: reap it without waiting here
            import threading

            threading.Thread(target=os.waitpid, args=(self._pid, 0), name="writer-reaper", daemon=True).start()
            self._pid = None
        else:
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
        if report is None:
            why = (f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
                   else f"exit status {os.WEXITSTATUS(status)}")
            self._errors.append(f"telemetry writer process ended without a report ({why}); "
                                f"its files hold what it flushed")
            return
        self.fan.errors[:] = report["errors"]
        self.cpu_s = report["cpu_s"]
        for sink, state in zip(self.fan.sinks, report["states"]):
            for k, v in state.items():
                setattr(sink, k, v)


def _child(fan: FanoutSink, conn: Connection, result: Connection, max_batch_rows: int) -> int:
    """The writer's loop: until end-of-file, take what waits in the pipe, write it."""
    from .feed import columns_of

    signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C goes to the simulation; it closes us
    states: list[dict] = []
    try:
        fan.start_threads()
        for s in fan.sinks:
            warm = getattr(s, "warm", None)
            if warm is not None:
                warm()                                # while the simulation runs, not at the first chunk
        eof = False
        while not eof:
            items = []
            rows = 0
            try:
                items.append(_receive(conn))
                while rows < max_batch_rows and conn.poll(0):
                    items.append(_receive(conn))
                    if items[-1][0] == "chunk":
                        rows += len(items[-1][1])
            except EOFError:
                eof = True
            for kind, group in _runs(items):
                if kind == "chunk":
                    a = np.concatenate([g[1] for g in group]) if len(group) > 1 else group[0][1]
                    m, keys = group[0][2], group[0][3]
                    fan.write_columns(columns_of(a[:, 0], a[:, 1:1 + m],
                                                 {key: a[:, 1 + m + j] for j, key in enumerate(keys)}))
                else:
                    for g in group:
                        if kind == "columns":
                            fan.write_columns(g[1])
                        elif kind == "write":
                            fan.write(g[1])
                        elif kind == "event":
                            fan.event(*g[1:])
        fan.close()
        for s in fan.sinks:
            states.append({k: getattr(s, k) for k in _STATE_ATTRS if hasattr(s, k)})
        result.send_bytes(pickle.dumps({"errors": fan.errors, "states": states,
                                        "cpu_s": time.process_time()}))   # this process's, since the fork
        return 0
    except BaseException:
        try:
            fan.close()
        finally:
            traceback.print_exc(file=sys.stderr)
        return 1


def _receive(conn: Connection) -> tuple:
    """One message; a chunk batch as ("chunk", rows (n x width), outputs' width, extra keys)."""
    item = pickle.loads(conn.recv_bytes())
    if item[0] == "chunk":
        _, n, m, keys = item
        item = ("chunk", np.frombuffer(conn.recv_bytes(), dtype=float).reshape(n, 1 + m + len(keys)), m, keys)
    return item


def _runs(items: list[tuple]):
    """Consecutive items of one kind (chunks of the same columns merge)."""
    group: list[tuple] = []
    for it in items:
        if group and (it[0] != group[0][0] or (it[0] == "chunk" and it[2:] != group[0][2:])):
            yield group[0][0], group
            group = []
        group.append(it)
    if group:
        yield group[0][0], group
