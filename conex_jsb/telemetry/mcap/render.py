"""Many JSON messages at once, straight into MCAP Message records.

A *layout* is the text of the messages one row makes, built once from the message trees themselves, with
``slot`` leaves naming a column (or the slack flags, a stamp's seconds and nanoseconds). For a chunk of rows
orjson formats every number of the value matrix in one call (the shortest text that reads back as the same
double; NaN and infinities ``null``, as ``encode_json`` makes them), and one compiled pass (``emit``) writes
the record headers, the constant text and the numbers straight into the open chunk's buffer (chunkfile.py),
noting each record's channel, time and offset for the message index: a message costs a fraction of what the
mcap library's ``Writer.add_message`` or foxglove-sdk's writer cost (docs/telemetry.md, Cost, has the
numbers).
"""
from __future__ import annotations

import math
import re
from typing import Sequence

import numba
import numpy as np
import orjson

#: The MCAP Message record's fixed part: opcode, record length, channel id, sequence, log time, publish time.
HEADER_SIZE = 1 + 8 + 2 + 4 + 8 + 8
_START, _CONST, _NUM, _CHOICE, _SEC, _NSEC, _END = range(7)


@numba.njit(cache=True, nogil=True)
def quat_from_euler_321(phi, theta, psi):  # pragma: no cover - compiled
    """The unit quaternion (x, y, z, w) of 3-2-1 Euler angles (rad): L -> E for the load's attitude."""
    cr, sr, cp, sp = math.cos(phi / 2), math.sin(phi / 2), math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


@numba.njit(cache=True, nogil=True)
def rotate(qx, qy, qz, qw, vx, vy, vz):  # pragma: no cover - compiled
    """(vx, vy, vz) rotated by the unit quaternion."""
    tx, ty, tz = 2 * (qy * vz - qz * vy), 2 * (qz * vx - qx * vz), 2 * (qx * vy - qy * vx)
    return vx + qw * tx + (qy * tz - qz * ty), vy + qw * ty + (qz * tx - qx * tz), vz + qw * tz + (qx * ty - qy * tx)


@numba.njit(cache=True, nogil=True)
def scene_rows(inp, masks, lift, weight_lb, own_aircraft, m, out):  # pragma: no cover - compiled
    """The scene's numbers, lengths in m (``m`` per ft), for each row of ``inp`` (writer.py's SCENE_INPUTS:
    load attitude (rad), c.g., forward and rear hook, aircraft place, attitude (rad), tensions; ft, lb) into
    ``out`` in the order of writer.py's ``_scene_values`` names: c.g., load quaternion, aircraft place and
    quaternion, the two hooks, each cable's lift point (``lift``: in L about the c.g.), each cable's colour
    (green -> red with tension, grey when slack) and width."""
    nc = lift.shape[0]
    for i in range(inp.shape[0]):
        r, o = inp[i], out[i]
        qx, qy, qz, qw = quat_from_euler_321(r[0], r[1], r[2])
        fx, fy, fz, bx, by, bz = r[6], r[7], r[8], r[9], r[10], r[11]
        if own_aircraft:
            ax, ay, az = r[12], r[13], r[14]
            aqx, aqy, aqz, aqw = quat_from_euler_321(r[15], r[16], r[17])
        else:                                          # on the rig's hooks, pitched along them
            ax, ay, az = (fx + bx) / 2, 0.0, (fz + bz) / 2
            aqx, aqy, aqz, aqw = quat_from_euler_321(0.0, math.atan2(bz - fz, fx - bx) * -1.0, 0.0)
        o[0], o[1], o[2], o[3], o[4], o[5], o[6] = r[3] * m, r[4] * m, r[5] * m, qx, qy, qz, qw
        o[7], o[8], o[9], o[10], o[11], o[12], o[13] = ax * m, ay * m, az * m, aqx, aqy, aqz, aqw
        o[14], o[15], o[16], o[17], o[18], o[19] = fx * m, fy * m, fz * m, bx * m, by * m, bz * m
        for c in range(nc):
            rx, ry, rz = rotate(qx, qy, qz, qw, lift[c, 0], lift[c, 1], lift[c, 2])
            j = 20 + 3 * c
            o[j], o[j + 1], o[j + 2] = (r[3] + rx) * m, (r[4] + ry) * m, (r[5] + rz) * m
            tension = r[18 + c] if c < 4 else 0.0
            j = 20 + 3 * nc + 5 * c
            if (masks[i] >> c) & 1 or not math.isfinite(tension):
                o[j], o[j + 1], o[j + 2], o[j + 3], o[j + 4] = 0.6, 0.6, 0.6, 0.5, 0.05 * m
            else:
                f = min(max(tension / max(weight_lb, 1.0), 0.0), 1.0)
                o[j], o[j + 1], o[j + 2], o[j + 3], o[j + 4] = f, 1.0 - f, 0.1, 1.0, 0.12 * m


def slot(name: str) -> str:
    """A leaf of a message tree filled per row: the row's value of column ``name``, or SLACK / SEC / NSEC."""
    return f"\0{name}\0"


SLACK, SEC, NSEC = slot("!slack"), slot("!sec"), slot("!nsec")
_KIND = {SLACK: _CHOICE, SEC: _SEC, NSEC: _NSEC}
_SLOT = re.compile(rb'"\\u0000(.*?)\\u0000"')        # a slot in orjson's text


class Layouts:
    """Up to three layouts (the flat channels, the scene, the scene with the helicopter), each a list of
    ``(channel id, message tree)``, compiled into ``emit``'s piece arrays. ``names[i]``: the columns layout i
    reads, in the order of its value matrix; ``choices``: the slack flags' texts by slack mask."""

    def __init__(self, layouts: Sequence[Sequence[tuple[int, object]]], choices: Sequence[bytes]):
        kind, a, b, consts, self.bounds, self.names, self.n_msgs, self.per_row = [], [], [], [], [], [], [], []
        off = 0
        for lay in layouts:
            start, names, size = len(kind), [], 0
            for cid, tree in lay:
                kind.append(_START), a.append(cid), b.append(0)
                size += HEADER_SIZE + max(len(x) for x in choices)
                for j, x in enumerate(_SLOT.split(orjson.dumps(tree))):    # constant text and slots in turn
                    if j % 2 == 0 and x:
                        kind.append(_CONST), a.append(off), b.append(len(x))
                        consts.append(x)
                        off, size = off + len(x), size + len(x)
                    elif j % 2:
                        name, special = x.decode(), _KIND.get(slot(x.decode()))
                        if special is None and name not in names:
                            names.append(name)
                        kind.append(special or _NUM), a.append(0 if special else names.index(name)), b.append(0)
                        size += 24
                kind.append(_END), a.append(0), b.append(0)
            self.bounds += [start, len(kind)]
            self.names.append(names)
            self.n_msgs.append(len(lay))
            self.per_row.append(size)
        self.ch_off = np.array([off + sum(map(len, choices[:i])) for i in range(len(choices))], dtype=np.int64)
        self.ch_len = np.array([len(x) for x in choices], dtype=np.int64)
        self.consts = np.frombuffer(b"".join(consts) + b"".join(choices), dtype=np.uint8)
        self.kind, self.a, self.b = (np.array(x, dtype=np.int64) for x in (kind, a, b))
        self.bounds = np.array(self.bounds, dtype=np.int64)

    def bound(self, rows: Sequence[int]) -> int:
        """Bytes the records of that many rows of each layout take at most."""
        return sum(k * per for k, per in zip(rows, self.per_row))


def numbers_text(vals: np.ndarray) -> np.ndarray:
    """orjson's text of a (k, m) float matrix, ``[[a,b],[c,d]]`` (NaN, infinities: null), as uint8."""
    if vals.size == 0:
        return np.frombuffer(b"[]", dtype=np.uint8)
    return np.frombuffer(orjson.dumps(np.ascontiguousarray(vals, dtype=float), option=orjson.OPT_SERIALIZE_NUMPY),
                         dtype=np.uint8)


@numba.njit(cache=True, nogil=True, inline="always")
def _put_u(out, o, v, nbytes):  # pragma: no cover - compiled
    for j in range(nbytes):                            # little endian
        out[o + j] = (v >> (8 * j)) & 0xFF


@numba.njit(cache=True, nogil=True, inline="always")
def _copy(out, o, src, s, n):  # pragma: no cover - compiled
    """``src[s:s+n]`` to ``out[o:]``; returns the end. Unsigned indices: no negative-index wraparound check per
    byte; pieces are short, so a byte loop beats slicing."""
    d, s = numba.uint64(o), numba.uint64(s)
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
    n, w = 1, v // 10
    while w > 0:
        w //= 10
        n += 1
    for j in range(n - 1, -1, -1):
        out[o + j] = 48 + v % 10
        v //= 10
    return o + n


@numba.njit(cache=True, nogil=True)
def emit(kind, a, b, bounds, consts, ch_off, ch_len, ns, which, mask, txt, cur, m, seqc, out, o, ix
         ):  # pragma: no cover - compiled
    """The MCAP Message records of a chunk of rows into ``out`` from byte ``o``: for row i the layouts
    ``which[i, 0]`` (the flat channels, 0) and ``which[i, 1]`` (the scene, 1 or 2), -1 none; each takes the
    next ``m[layout]`` numbers of ``txt`` from its cursor (``cur[0]`` flat, ``cur[1]`` scene). Sequence numbers
    go on per channel in ``seqc``; each record's channel, log time and offset go to ``ix``. Returns the end
    of the records and the number of them."""
    tok_s = np.empty(max(m.max(), 1), dtype=np.int64)
    tok_l = np.empty_like(tok_s)
    nix = 0
    start = o
    for i in range(ns.shape[0]):
        t = ns[i]
        for s in range(2):
            lay = which[i, s]
            if lay < 0:
                continue
            c = numba.uint64(cur[s])
            for j in range(m[lay]):                    # the row's numbers: where each starts, how long
                x = txt[c]
                while x == 44 or x == 91 or x == 93:   # , [ ]
                    c += numba.uint64(1)
                    x = txt[c]
                s0 = c
                while x != 44 and x != 93:
                    c += numba.uint64(1)
                    x = txt[c]
                tok_s[j], tok_l[j] = s0, c - s0
            cur[s] = c
            for p in range(bounds[2 * lay], bounds[2 * lay + 1]):
                kd = kind[p]
                if kd == 1:                            # a constant
                    o = _copy(out, o, consts, a[p], b[p])
                elif kd == 2:                          # a number
                    o = _copy(out, o, txt, tok_s[a[p]], tok_l[a[p]])
                elif kd == 0:                          # a message: its record header
                    cid = a[p]
                    start = o
                    out[o] = 5
                    _put_u(out, o + 9, cid, 2)
                    _put_u(out, o + 11, seqc[cid], 4)
                    seqc[cid] += 1
                    _put_u(out, o + 15, t, 8)
                    _put_u(out, o + 23, t, 8)
                    ix[0, nix], ix[1, nix], ix[2, nix] = cid, t, o
                    nix += 1
                    o += 31
                elif kd == 6:                          # its end: the record length
                    _put_u(out, start + 1, o - start - 9, 8)
                elif kd == 3:                          # the slack flags
                    o = _copy(out, o, consts, ch_off[mask[i]], ch_len[mask[i]])
                else:                                  # the stamp
                    o = _put_int(out, o, t // 1000000000 if kd == 4 else t % 1000000000)
    return o, nix


def warm_up() -> None:
    """Load (or compile, once per machine) the loops above now, at open: not at the first chunk of a paced run,
    where the seconds it takes would hold up the live stream."""
    lay = Layouts([[(1, {"a": slot("x"), "b": SLACK, "c": SEC, "d": NSEC})]], [b"x"])
    i1 = np.zeros(1, dtype=np.int64)
    emit(lay.kind, lay.a, lay.b, lay.bounds, lay.consts, lay.ch_off, lay.ch_len, i1, np.array([[0, -1]]), i1,
         numbers_text(np.zeros((1, 1))), np.zeros(2, dtype=np.int64), np.array([1, 0, 0]), np.zeros(2, dtype=np.int64),
         np.empty(lay.bound((1,)) + 64, dtype=np.uint8), 0, np.empty((3, 1), dtype=np.int64))
    scene_rows(np.zeros((1, 22)), i1, np.zeros((4, 3)), 1.0, False, 1.0, np.empty((1, 60)))
