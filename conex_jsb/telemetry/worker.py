"""The telemetry in a writer process, beside the simulation.

``ProcessSink`` runs sinks (MCAP, MAVLink) in a forked child. The simulation's
process only copies each chunk of recorded rows, as it was recorded (the raw
output array), into a ring of shared memory (``_Ring``: made before the fork,
so both processes map it); the child turns the rows into columns, formats,
compresses, writes and sends. On two cores the two run in parallel (the numba
kernel holds the GIL, so a thread would not). Chunks travel in batches: the
simulation's side lets them gather in the ring for ``batch_wait_s`` (or
``max_batch_rows``) and hands them over with one small message through a pipe
(the batch's times and where its rows lie); a child that has fallen behind
also takes all that waits at once. So the writer wakes, and pays its costs per
call, once per batch, not per chunk; at the end the last batch is left to
write. The child frees ring space once a batch is written and says so on a
third pipe; the simulation's side waits for room only when the ring is full.

* Errors surface where they did: the sinks are opened here, before the fork (a
  bad path or target fails ``open``), and every error the child meets comes
  back at ``close`` in ``errors``; a child that dies is an error, never a
  stalled run.
* Crash safety: the child flushes the MCAP chunk every ``flush_interval_s`` as
  the sink always does (a chunk may wait ``batch_wait_s`` on the simulation's
  side before it is sent). When the simulation's process dies (even SIGKILL) the
  child reads end-of-file, writes what it has (the ring outlives the
  simulation's process) and finishes the file (the batch not yet handed over,
  at most ``batch_wait_s``, is lost); when the child is killed, the log loses
  at most the last ``flush_interval_s``.
* The simulation never waits on the network: only the child touches sockets.
  It may wait on the child when the child cannot keep up with it (the ring is
  full): that is the time the log takes to write, and a run with MCAP on ends
  only when its log is written anyway.
* Sinks must not keep the column arrays ``write_columns`` gets past the call:
  they may be views of the ring, reused for later batches.
"""
from __future__ import annotations

import atexit
import gc
import mmap
import os
import pickle
import select
import signal
import sys
import time
import traceback
from multiprocessing.connection import Connection
from typing import Any, Iterable, Mapping

import numpy as np

from .sink import BesideSink, FanoutSink, n_rows

#: Write ends of the pipes of writer processes this process runs: a child
#: closes them all, so each child sees end-of-file when its own parent goes.
_OPEN_PIPES: set[int] = set()
_F_SETPIPE_SZ = 1031                      # Linux fcntl: pipe capacity
#: What a sink's state after the run is made of (copied back from the child).
_STATE_ATTRS = ("stats", "messages_written")


#: Writer processes that reported and are exiting: reaped at the next open or
#: close, and at exit (a zombie holds no memory meanwhile).
_EXITING: list[int] = []


def _reap(block: bool = False) -> None:
    for pid in list(_EXITING):
        try:
            done, _ = os.waitpid(pid, 0 if block else os.WNOHANG)
        except ChildProcessError:
            done = pid
        if done:
            _EXITING.remove(pid)


atexit.register(_reap, True)


def available() -> bool:
    return hasattr(os, "fork")


class ProcessSink(BesideSink):
    """``sinks`` behind one sink, run in a writer process (see the module)."""

    def __init__(self, sinks: Iterable[Any], max_batch_rows: int = 5000, batch_wait_s: float = 0.01,
                 close_timeout_s: float = 30.0, pipe_bytes: int = 1 << 20, ring_bytes: int = 2 << 20):
        self.fan = FanoutSink(sinks)
        self.max_batch_rows = max_batch_rows
        self.batch_wait_s = batch_wait_s
        self.cpu_s: float | None = None           # the writer's CPU time, after close
        self.close_timeout_s = close_timeout_s
        self.pipe_bytes = pipe_bytes
        self.ring_bytes = ring_bytes
        self._ring: _Ring | None = None
        self._ack: int | None = None              # the child's "ring space freed" wake-ups
        self._errors: list[str] = []
        self._conn: Connection | None = None
        self._result: Connection | None = None
        self._pid: int | None = None
        self._rows = 0                            # rows of the batch not sent yet (see chunk)
        self._buf_at = 0                          # where its outputs start in the ring (a position that only grows)
        self._times: list[bytes] = []
        self._extra: list[dict] = []
        self._shape: tuple = ()
        self._pending_since = 0.0

    # -- the simulation's process -----------------------------------------
    def open(self, meta: Mapping[str, Any]) -> None:
        _reap()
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
        ar, aw = os.pipe()
        os.set_blocking(aw, False)                    # a wake-up never blocks the child
        ring = _Ring.take(self.ring_bytes)
        try:
            import fcntl

            fcntl.fcntl(w, _F_SETPIPE_SZ, self.pipe_bytes)
        except (ImportError, OSError):
            pass                                      # the default capacity: the child just batches less
        gc.freeze()                                   # the child's collector leaves the inherited objects
        try:                                          # alone: their pages stay shared, not copied
            pid = os.fork()
        except OSError:
            gc.unfreeze()
            raise
        if pid == 0:                                  # the writer
            code = 1
            try:
                os.close(w)
                os.close(rr)
                os.close(ar)
                for fd in _OPEN_PIPES:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
                _own_heap()
                code = _child(self.fan, Connection(r, writable=False), Connection(rw, readable=False),
                              self.max_batch_rows, ring, aw)
            finally:
                os._exit(code)
        gc.unfreeze()
        os.close(r)
        os.close(rw)
        os.close(aw)
        os.set_blocking(ar, False)
        self._ring, self._ack = ring, ar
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
        runs in the child). The output rows are copied straight into the ring
        shared with the child (one contiguous copy; consecutive chunks of a
        batch lie back to back there); the times (and extra columns) wait
        here. When ``batch_wait_s`` has passed since the batch's first row (or
        it holds ``max_batch_rows``) a small message through the pipe hands
        the batch over, so the writer wakes once per batch. The rows never go
        through the pipe (no copy into and out of the kernel); a chunk larger
        than the ring does, the old way."""
        k = len(t_s)
        if not k or self._conn is None:
            return
        outputs = np.asarray(outputs, dtype=float).reshape(k, -1)
        keys = tuple(extra or ())
        m = outputs.shape[1]
        ring = self._ring
        need = k * m * 8
        if need > ring.size:
            self._send_pending()
            self._send(("chunk", np.array(t_s, dtype=float), m, {key: np.array(extra[key], dtype=float)
                                                                 for key in keys}), np.ascontiguousarray(outputs))
            return
        shape = (m, keys)
        if self._rows and (shape != self._shape or self._rows + k > self.max_batch_rows
                           or not ring.fits(ring.head, need)):
            self._send_pending()
        if not self._rows:
            self._new_batch(shape, need)
        if ring.head + need - ring.tail > ring.size:
            if self._rows:                            # the child can free only what it was handed
                self._send_pending()
                self._new_batch(shape, need)
            if not self._wait_for_room(ring.head + need):
                return
        ring.rows(ring.head, k, m)[:] = outputs
        ring.head += need
        self._times.append(np.asarray(t_s, dtype=float).tobytes())
        if keys:
            self._extra.append({key: np.array(extra[key], dtype=float) for key in keys})
        self._rows += k
        if self._rows >= self.max_batch_rows or time.monotonic() - self._pending_since >= self.batch_wait_s:
            self._send_pending()

    def _new_batch(self, shape: tuple, nbytes: int) -> None:
        self._buf_at = self._ring.head = self._ring.start(self._ring.head, nbytes)
        self._shape = shape
        self._times, self._extra = [], []
        self._pending_since = time.monotonic()

    def _wait_for_room(self, end: int) -> bool:
        """Until the child has read the ring up to ``end`` - ring size (it
        writes a byte to the ack pipe each time it frees some); False when
        the child is gone."""
        ring = self._ring
        while end - ring.tail > ring.size:
            try:
                select.select([self._ack], [], [], 1.0)
                if not os.read(self._ack, 4096):      # end-of-file: the writer died
                    raise OSError("the writer process ended")
            except BlockingIOError:
                pass
            except OSError as exc:
                self._errors.append(f"telemetry writer process: {exc}; its outputs stopped")
                self._drop_pipe()
                return False
        return True

    def _send_pending(self) -> None:
        """The batch: its times and extra columns, and where its rows are in the ring."""
        if self._rows and self._conn is not None:
            self._rows = 0
            t = b"".join(self._times)                 # raw bytes pickle as a copy, no numpy reduce
            extra = {key: np.concatenate([e[key] for e in self._extra]) for key in self._shape[1]}
            self._send(("ring", t, self._shape[0], extra, self._buf_at, self._ring.head))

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
        if self._ack is not None:
            os.close(self._ack)
            self._ack = None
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
        if report is not None:                        # it is exiting: reaped later, without waiting here
            self._ring.give_back()                    # it reads the ring no more
            _EXITING.append(self._pid)                # (a reaper thread took 0.2-3 ms just to start)
            self._pid = None
        else:
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            self._ring.give_back()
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


def _child(fan: FanoutSink, conn: Connection, result: Connection, max_batch_rows: int, ring: "_Ring",
           ack: int) -> int:
    """The writer's loop: until end-of-file, take what waits in the pipe, write it;
    then free the ring space it used and say so on ``ack``."""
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
                items.append(_receive(conn, ring))
                while rows < max_batch_rows and conn.poll(0):
                    items.append(_receive(conn, ring))
                    if items[-1][0] == "chunk":
                        rows += len(items[-1][1])
            except EOFError:
                eof = True
            for kind, group in _runs(items):
                if kind == "chunk":
                    if len(group) == 1:
                        _, t, out, extra, _ = group[0]
                    else:
                        t, out = (np.concatenate([g[j] for g in group]) for j in (1, 2))
                        extra = {key: np.concatenate([g[3][key] for g in group]) for key in group[0][3]}
                    fan.write_columns(columns_of(t, out, extra))
                else:
                    for g in group:
                        if kind == "columns":
                            fan.write_columns(g[1])
                        elif kind == "write":
                            fan.write(g[1])
                        elif kind == "event":
                            fan.event(*g[1:])
            freed = max((it[4] for it in items if it[0] == "chunk" and it[4] is not None), default=None)
            if freed is not None:
                ring.tail = freed
                try:
                    os.write(ack, b"x")
                except (BlockingIOError, OSError):
                    pass                              # the pipe is full (a wake-up is waiting) or the run is gone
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


def _own_heap() -> None:
    """In the child, at once: give the free heap it inherited back (glibc
    ``malloc_trim``), so those pages are no longer shared and the simulation
    reuses that memory without copy-on-write copies; then keep the child's
    own large temporaries (a batch's text, columns, indexes: 0.1-5 MB each)
    on its heap (``mallopt``: no mmap per allocation, no trimming), so each
    batch reuses the last one's pages instead of faulting in fresh ones."""
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.malloc_trim(0)
        libc.mallopt(-3, 32 << 20)                    # M_MMAP_THRESHOLD: its maximum, 32 MB
        libc.mallopt(-1, 256 << 20)                   # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def _receive(conn: Connection, ring: "_Ring") -> tuple:
    """One message; a batch of rows as ("chunk", times, outputs (n x m), extra
    columns, the ring position its rows end at or None)."""
    item = pickle.loads(conn.recv_bytes())
    if item[0] == "chunk":
        _, t, m, extra = item
        item = ("chunk", t, np.frombuffer(conn.recv_bytes(), dtype=float).reshape(len(t), m), extra, None)
    elif item[0] == "ring":
        _, t, m, extra, at, end = item
        t = np.frombuffer(t, dtype=float)
        item = ("chunk", t, ring.rows(at, len(t), m), extra, end)
    return item


class _Ring:
    """Shared memory (an anonymous shared mapping made before the fork) for
    the batches' rows: the simulation's side writes at ``head``, the child
    frees up to ``tail`` (kept in the mapping's first 8 bytes). Positions only
    grow; a batch never wraps (it starts at the next lap when it would)."""

    _HEAD = 64
    _free: list["_Ring"] = []             # rings whose writer has finished: reused (their pages are mapped already)

    @classmethod
    def take(cls, size: int) -> "_Ring":
        for i, r in enumerate(cls._free):
            if r.size == size:
                r = cls._free.pop(i)
                r.head = r.tail = 0
                return r
        return cls(size)

    def give_back(self) -> None:
        if self not in _Ring._free:
            _Ring._free.append(self)

    def __init__(self, size: int):
        self.size = size
        self._mm = mmap.mmap(-1, self._HEAD + size)
        self._tail = np.frombuffer(self._mm, dtype=np.int64, count=1)
        self.head = 0

    @property
    def tail(self) -> int:
        return int(self._tail[0])

    @tail.setter
    def tail(self, v: int) -> None:
        self._tail[0] = v

    def fits(self, at: int, nbytes: int) -> bool:
        """Whether ``nbytes`` from ``at`` stay within one lap."""
        return at % self.size + nbytes <= self.size

    def start(self, at: int, nbytes: int) -> int:
        """Where a batch of at least ``nbytes`` starting at ``at`` goes."""
        return at if self.fits(at, nbytes) else at + self.size - at % self.size

    def rows(self, at: int, n: int, width: int) -> np.ndarray:
        return np.frombuffer(self._mm, dtype=float, count=n * width,
                             offset=self._HEAD + at % self.size).reshape(n, width)


def _shape(item: tuple) -> tuple:
    return item[2].shape[1], tuple(item[3])


def _runs(items: list[tuple]):
    """Consecutive items of one kind (chunks of the same columns merge)."""
    group: list[tuple] = []
    for it in items:
        if group and (it[0] != group[0][0] or (it[0] == "chunk" and _shape(it) != _shape(group[0]))):
            yield group[0][0], group
            group = []
        group.append(it)
    if group:
        yield group[0][0], group
