"""Many JSON messages at once, straight into MCAP Message records.

A *layout* is the text of the messages one row makes, with slots for numbers
and a few other values (the slack flags, a stamp's seconds and nanoseconds).
For a whole chunk of rows it is filled with no Python object per number or
per message: orjson formats every number of a value matrix in one call (the
shortest text that reads back as the same double, like ``json``/``repr``; NaN
and infinities become ``null``, as ``encode_json`` makes them), and one
compiled pass (numba, ``emit``) walks the rows, finds each row's numbers in
that text and writes the record headers, the layouts' constant text and the
numbers straight into the open chunk's buffer (chunkfile.py), noting each
record's channel, time and offset for the message index.
"""
from __future__ import annotations

import math
from typing import Sequence

import numba
import numpy as np
import orjson

_OPT = orjson.OPT_SERIALIZE_NUMPY

#: The MCAP Message record's fixed part: opcode, record length, channel id, sequence, log time, publish time.
HEADER_SIZE = 1 + 8 + 2 + 4 + 8 + 8
_I64 = np.int64


@numba.njit(cache=True, nogil=True)
def due_rows(t, last, thr, restart, keep):  # pragma: no cover - compiled
    """The rows a rate picks, the test of each row in turn: due when ``thr``
    after the last one picked (or, ``restart``, when time went back). Writes
    the picked rows to ``keep``; returns their count and the new last time."""
    k = 0
    for i in range(t.shape[0]):
        ti = t[i]
        if ti - last >= thr or (restart and ti < last):
            last = ti
            keep[k] = i
            k += 1
    return k, last


@numba.njit(cache=True, nogil=True)
def quat_from_euler_321(phi, theta, psi):  # pragma: no cover - compiled
    """The unit quaternion (x, y, z, w) of 3-2-1 Euler angles (rad): L -> E for the load's attitude.
    Pure Python through ``quat_from_euler_321.py_func`` (the MAVLink sender: no numba dispatch there)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@numba.njit(cache=True, nogil=True)
def rotate(qx, qy, qz, qw, vx, vy, vz):  # pragma: no cover - compiled
    """(vx, vy, vz) rotated by the unit quaternion (pure Python as ``rotate.py_func``)."""
    tx, ty, tz = 2 * (qy * vz - qz * vy), 2 * (qz * vx - qx * vz), 2 * (qx * vy - qy * vx)
    return vx + qw * tx + (qy * tz - qz * ty), vy + qw * ty + (qz * tx - qx * tz), vz + qw * tz + (qx * ty - qy * tx)


@numba.njit(cache=True, nogil=True)
def scene_leaves(inp, masks, lift, c_off, weight_lb, own_aircraft, out, ok):  # pragma: no cover - compiled
    """The scene's changing numbers for each row of ``inp`` (writer.py's _SCENE_INPUTS: attitude in rad,
    c.g., hooks, aircraft pose, tensions) into ``out``, in the order McapSink._scene_msgs places them
    (c.g., load quaternion, aircraft place and quaternion, per cable hook, lift point, colour, thickness,
    the two hooks); ``ok``: the pose is finite."""
    for i in range(inp.shape[0]):
        r = inp[i]
        x0, y0, z0 = r[3], r[4], r[5]
        ok[i] = (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(z0) and math.isfinite(r[0])
                 and math.isfinite(r[1]) and math.isfinite(r[2]))
        qx, qy, qz, qw = quat_from_euler_321(r[0], r[1], r[2])
        fx, fy, fz, bx, by, bz = r[6], r[7], r[8], r[9], r[10], r[11]
        if own_aircraft:
            ax, ay, az = r[12], r[13], r[14]
            aqx, aqy, aqz, aqw = quat_from_euler_321(r[15], r[16], r[17])
        else:
            ax, ay, az = (fx + bx) / 2, 0.0, (fz + bz) / 2
            aqx, aqy, aqz, aqw = quat_from_euler_321(0.0, math.atan2(bz - fz, fx - bx) * -1.0, 0.0)
        o = out[i]
        o[0], o[1], o[2], o[3], o[4], o[5], o[6] = x0, y0, z0, qx, qy, qz, qw
        o[7], o[8], o[9], o[10], o[11], o[12], o[13] = ax, ay, az, aqx, aqy, aqz, aqw
        j = 14
        wmax = max(weight_lb, 1.0)
        for c in range(lift.shape[0]):
            if c < 2:
                hx, hy, hz = bx, by, bz
            else:
                hx, hy, hz = fx, fy, fz
            rx, ry, rz = rotate(qx, qy, qz, qw, lift[c, 0] + c_off[0], lift[c, 1] + c_off[1], lift[c, 2] + c_off[2])
            tension = r[18 + c] if c < 4 else 0.0
            o[j], o[j + 1], o[j + 2], o[j + 3], o[j + 4], o[j + 5] = hx, hy, hz, x0 + rx, y0 + ry, z0 + rz
            if (masks[i] >> c) & 1 or not math.isfinite(tension):
                o[j + 6], o[j + 7], o[j + 8], o[j + 9], o[j + 10] = 0.6, 0.6, 0.6, 0.5, 0.05
            else:
                f = tension / wmax
                if not f < 1.0:
                    f = 1.0
                if not f > 0.0:
                    f = 0.0
                o[j + 6], o[j + 7], o[j + 8], o[j + 9], o[j + 10] = f, 1.0 - f, 0.1, 1.0, 0.12
            j += 11
        o[j], o[j + 1], o[j + 2], o[j + 3], o[j + 4], o[j + 5] = fx, fy, fz, bx, by, bz


#: Special slots of an ``Layout`` message (besides numbers, >= 0).
SLACK, SEC, NSEC = -1, -2, -3
#: Piece kinds of a layout (``emit``).
_START, _CONST, _NUM, _CHOICE, _SEC, _NSEC, _END = range(7)


class Slot(int):
    """A slot in a message tree (``pieces``): the row's number of that index, or SLACK / SEC / NSEC."""


def pieces(tree) -> list:
    """A message tree (dicts, lists, scalars, ``Slot``) as ``Layout`` pieces: its JSON text (orjson's, as
    ``encode_json`` writes it) with the slots left open."""
    out: list = []

    def walk(x) -> None:
        if isinstance(x, Slot):
            out.append(int(x))
        elif isinstance(x, dict):
            for i, (k, v) in enumerate(x.items()):
                out.append((b"," if i else b"{") + orjson.dumps(k) + b":")
                walk(v)
            out.append(b"}" if x else b"{}")
        elif isinstance(x, (list, tuple)):
            for i, v in enumerate(x):
                out.append(b"," if i else b"[")
                walk(v)
            out.append(b"]" if x else b"[]")
        else:
            out.append(orjson.dumps(x))

    walk(tree)
    return out


class Layout:
    """The messages of one row for ``emit``: per message its channel id and
    its text as pieces, ``bytes`` (constant), an ``int`` >= 0 (the row's
    number of that index, as orjson writes it) or SLACK / SEC / NSEC (the
    slack flags' JSON by the row's slack mask; the seconds and nanoseconds of
    the row's log time). Several layouts share one constant buffer (``Layouts``)."""

    def __init__(self, messages: Sequence[tuple[int, Sequence[bytes | int]]]):
        self.messages = [(int(c), list(p)) for c, p in messages]
        self.numbers = sum(1 for _, p in self.messages for x in p if isinstance(x, int) and x >= 0)
        self.const_len = sum(len(x) for _, p in self.messages for x in p if isinstance(x, bytes))
        self.slots = sum(1 for _, p in self.messages for x in p if isinstance(x, int))


class Layouts:
    """Layouts (at most three: the flat channels, the scene, the scene with
    the helicopter) compiled into ``emit``'s piece arrays."""

    def __init__(self, layouts: Sequence[Layout | None], choices: Sequence[bytes] = ()):
        consts: list[bytes] = []
        off = 0
        kind: list[int] = []
        a: list[int] = []
        b: list[int] = []
        bounds = []

        def const(x: bytes) -> None:
            nonlocal off
            kind.append(_CONST)
            a.append(off)
            b.append(len(x))
            consts.append(x)
            off += len(x)

        for lay in layouts:
            start = len(kind)
            for cid, pieces in (lay.messages if lay is not None else []):
                kind.append(_START), a.append(cid), b.append(0)
                pending = b""
                for x in pieces:
                    if isinstance(x, bytes):
                        pending += x
                        continue
                    if pending:
                        const(pending)
                        pending = b""
                    k = _NUM if x >= 0 else {SLACK: _CHOICE, SEC: _SEC, NSEC: _NSEC}[x]
                    kind.append(k), a.append(max(x, 0)), b.append(0)
                if pending:
                    const(pending)
                kind.append(_END), a.append(0), b.append(0)
            bounds += [start, len(kind)]
        bounds += [0, 0] * (3 - len(layouts))
        ch_off = []
        for x in choices:
            ch_off.append(off)
            consts.append(x)
            off += len(x)
        self.kind = np.array(kind, dtype=_I64)
        self.a = np.array(a, dtype=_I64)
        self.b = np.array(b, dtype=_I64)
        self.bounds = np.array(bounds, dtype=_I64)
        self.consts = np.frombuffer(b"".join(consts) or b"\0", dtype=np.uint8)
        self.ch_off = np.array(ch_off or [0], dtype=_I64)
        self.ch_len = np.array([len(x) for x in choices] or [0], dtype=_I64)
        self.layouts = list(layouts)
        self.max_choice = max([len(x) for x in choices] or [0])

    def bound(self, rows_per_layout: Sequence[int]) -> int:
        """Bytes the records of that many rows of each layout take at most."""
        total = 0
        for lay, k in zip(self.layouts, rows_per_layout):
            if lay is not None and k:
                per = lay.const_len + HEADER_SIZE * len(lay.messages) + 24 * lay.slots + self.max_choice
                total += k * per
        return total


def numbers_text(vals: np.ndarray) -> np.ndarray:
    """orjson's text of a (k, m) float matrix, ``[[a,b],[c,d]]`` (the
    shortest round-trip form; NaN, infinities: null), as uint8."""
    vals = np.ascontiguousarray(vals, dtype=float)
    if vals.size == 0:
        return np.frombuffer(b"[]", dtype=np.uint8)
    return np.frombuffer(orjson.dumps(vals, option=_OPT), dtype=np.uint8)


@numba.njit(cache=True, nogil=True, inline="always")
def _put_u(out, o, v, nbytes):  # pragma: no cover - compiled
    """``v`` little endian in ``nbytes`` bytes at ``out[o:]``."""
    for j in range(nbytes):
        out[o + j] = (v >> (8 * j)) & 0xFF


@numba.njit(cache=True, nogil=True, inline="always")
def _copy(out, o, src, s, n):  # pragma: no cover - compiled
    """``src[s:s+n]`` to ``out[o:]``; returns the end. Unsigned indices: no
    negative-index wraparound per byte (6x faster); pieces are short, so a
    byte loop beats slicing."""
    d = numba.uint64(o)
    s = numba.uint64(s)
    for j in range(numba.uint64(n)):
        out[d + j] = src[s + j]
    return o + n


@numba.njit(cache=True, nogil=True, inline="always")
def _put_int(out, o, v):  # pragma: no cover - compiled
    """The decimal text of an int64 at ``out[o:]``; returns the end."""
    if v < 0:
        out[o] = 45
        o += 1
        v = -v
    n = 1
    w = v // 10
    while w > 0:
        w //= 10
        n += 1
    for j in range(n - 1, -1, -1):
        out[o + j] = 48 + v % 10
        v //= 10
    return o + n


@numba.njit(cache=True, nogil=True, inline="always")
def _parse_row(txt, cur, m, tok_s, tok_l):  # pragma: no cover - compiled
    """The next row's ``m`` numbers of an orjson matrix text, from ``cur``
    (where each starts, how long it is); returns where the row ends."""
    c = numba.uint64(cur)
    for j in range(m):
        x = txt[c]
        while x == 44 or x == 91 or x == 93:          # , [ ]
            c += numba.uint64(1)
            x = txt[c]
        s = c
        while x != 44 and x != 93:
            c += numba.uint64(1)
            x = txt[c]
        tok_s[j] = s
        tok_l[j] = c - s
    return numba.int64(c)


@numba.njit(cache=True, nogil=True)
def _emit_row(kind, a, b, lo, hi, consts, ch_off, ch_len, txt, tok_s, tok_l, mask, ns, seqc, out, o,
              ix_ch, ix_log, ix_off, nix):  # pragma: no cover - compiled
    """Pieces ``lo:hi`` of a layout for one row (see ``emit``)."""
    start = o
    sec = ns // 1000000000
    nsec = ns - sec * 1000000000
    for p in range(lo, hi):
        kd = kind[p]
        if kd == 1:                                   # a constant
            o = _copy(out, o, consts, a[p], b[p])
        elif kd == 2:                                 # a number
            o = _copy(out, o, txt, tok_s[a[p]], tok_l[a[p]])
        elif kd == 0:                                 # a message: its record header
            cid = a[p]
            start = o
            out[o] = 5
            _put_u(out, o + 9, cid, 2)
            _put_u(out, o + 11, seqc[cid], 4)
            seqc[cid] += 1
            _put_u(out, o + 15, ns, 8)
            _put_u(out, o + 23, ns, 8)
            ix_ch[nix] = cid
            ix_log[nix] = ns
            ix_off[nix] = o
            nix += 1
            o += 31
        elif kd == 6:                                 # its end: the record length
            _put_u(out, start + 1, o - start - 9, 8)
        elif kd == 3:                                 # the slack flags
            o = _copy(out, o, consts, ch_off[mask], ch_len[mask])
        elif kd == 4:
            o = _put_int(out, o, sec)
        else:
            o = _put_int(out, o, nsec)
    return o, nix


@numba.njit(cache=True, nogil=True)
def emit(kind, a, b, bounds, consts, ch_off, ch_len, ns, flat_row, scene_kind, mask, ftxt, m_flat, stxt,
         m_scene, seqc, out, o, ix_ch, ix_log, ix_off):  # pragma: no cover - compiled
    """The MCAP Message records of a chunk of rows into ``out`` from byte
    ``o``, row by row: the flat channels
    (``flat_row``: layout 0, numbers from ``ftxt``), then the scene (``scene_kind`` 0 / 1: layout 1 / 2, numbers from ``stxt``).
    Sequence numbers go on per channel in ``seqc``; each record's channel,
    log time and offset go to ``ix_*``. Returns the end of the records and
    the number of index entries."""
    m = max(m_flat, m_scene, 1)
    tok_s = np.empty(m, dtype=np.int64)
    tok_l = np.empty(m, dtype=np.int64)
    fcur = 0
    scur = 0
    nix = 0
    for i in range(ns.shape[0]):
        t = ns[i]
        if flat_row[i]:
            fcur = _parse_row(ftxt, fcur, m_flat, tok_s, tok_l)
            o, nix = _emit_row(kind, a, b, bounds[0], bounds[1], consts, ch_off, ch_len, ftxt, tok_s, tok_l,
                               mask[i], t, seqc, out, o, ix_ch, ix_log, ix_off, nix)
        sk = scene_kind[i]
        if sk >= 0:
            scur = _parse_row(stxt, scur, m_scene, tok_s, tok_l)
            o, nix = _emit_row(kind, a, b, bounds[2 + 2 * sk], bounds[3 + 2 * sk], consts, ch_off, ch_len, stxt,
                               tok_s, tok_l, mask[i], t, seqc, out, o, ix_ch, ix_log, ix_off, nix)
    return o, nix


def warm_up() -> None:
    """Load (or compile, once per machine) the loops above now, at open: not at the first chunk of a paced
    run, where the seconds it takes would hold up the live stream."""
    lay = Layouts([Layout([(1, [b"{", 0, b",", SLACK, b",", SEC, b",", NSEC, b"}"])])], [b"x"])
    i1 = np.zeros(1, dtype=_I64)
    emit(lay.kind, lay.a, lay.b, lay.bounds, lay.consts, lay.ch_off, lay.ch_len, i1, np.ones(1, dtype=np.bool_),
         np.full(1, -1, dtype=np.int8), i1, numbers_text(np.zeros((1, 1))), 1, numbers_text(np.zeros((1, 1))), 1,
         np.zeros(2, dtype=_I64), np.empty(lay.bound((1, 0, 0)) + 64, dtype=np.uint8), 0, np.empty(1, dtype=_I64),
         np.empty(1, dtype=_I64), np.empty(1, dtype=_I64))
    due_rows(np.zeros(1), 0.0, 1.0, True, np.empty(1, dtype=_I64))
    scene_leaves(np.zeros((1, 22)), i1, np.zeros((4, 3)), np.zeros(3), 1.0, False, np.empty((1, 64)),
                 np.empty(1, dtype=np.bool_))
