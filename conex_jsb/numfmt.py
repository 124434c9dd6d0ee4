"""Decimal text of float matrices, fast: the rows of a CSV body as ``%.{digits}g`` would print them (numba).

Why a kernel: the measured-run writer formats 60,001 rows x 26 columns for a 600 s run, and Python's own
formatting (f-strings, ``%``, ``numpy.savetxt``) takes longer than simulating the run; ``pyarrow.csv`` is as fast
but prints the shortest round-trip text (``77.99999999999999`` for 78 kt, a larger file) and costs an import
on every run. This kernel prints what ``'%.10g' % v`` prints (bench/bench_output.py times the alternatives
side by side).

Rounding: the value is scaled by a power of ten in floating point and rounded to an integer of ``digits``
digits, so a value within ~1e-16 (relative) of a rounding boundary may print one unit different in its last
digit from the correctly rounded ``%g`` (never more); the text always reads back within one unit in the
``digits``-th significant digit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_DIGITS = 17
_CHARS_PER_VALUE = MAX_DIGITS + 8       # sign, point, 'e-308', separator


# "00" .. "99": two digits per division
_DIGIT_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode("ascii"), dtype=np.uint8)
_POW10_INT = np.array([10 ** k for k in range(19)], dtype=np.int64)


@njit(cache=True, inline="always")
def _put_int(out, pos, value, width):
    """Write the non-negative ``value`` as exactly ``width`` decimal digits (zero-padded) at ``pos``."""
    i = pos + width
    while i - pos >= 2:
        d = value % 100
        value //= 100
        out[i - 2] = _DIGIT_PAIRS[2 * d]
        out[i - 1] = _DIGIT_PAIRS[2 * d + 1]
        i -= 2
    if i > pos:
        out[pos] = 48 + value % 10
    return pos + width


@njit(cache=True, inline="always")
def _put_word(out, pos, word):
    for c in word:
        out[pos] = c
        pos += 1
    return pos


# 10.0**k for k = -340 .. 340, each the correctly rounded double (exact up to 1e22)
_POW10 = np.array([float(f"1e{k}") for k in range(-340, 341)])


@njit(cache=True, inline="always")
def _scaled(a, k):
    """``a * 10**k`` for |k| up to ~650 (in two factors beyond 10**±300, where one would overflow)."""
    if k > 300:
        return a * 1e300 * _POW10[k - 300 + 340]
    if k < -300:
        return a * 1e-300 * _POW10[k + 300 + 340]
    return a * _POW10[k + 340]


@njit(cache=True, inline="always")
def _put_g(out, pos, v, digits, nan_word, inf_word):
    """Write ``v`` as ``'%.{digits}g' % v`` writes it; returns the new position."""
    if v != v:
        return _put_word(out, pos, nan_word)
    if v < 0.0 or (v == 0.0 and math.copysign(1.0, v) < 0.0):
        out[pos] = 45  # '-'
        pos += 1
        v = -v
    if v == math.inf:
        return _put_word(out, pos, inf_word)
    if v == 0.0:
        out[pos] = 48
        return pos + 1
    top = _POW10_INT[digits]
    e = int(math.floor((math.frexp(v)[1] - 1) * 0.30102999566398120))   # floor(log10(v)) or one less
    if v >= _POW10[e + 1 + 340]:
        e += 1
    m = np.int64(math.floor(_scaled(v, digits - 1 - e) + 0.5))
    if m >= top:                         # the scaled value rounded across a power of ten
        e += 1
        m = np.int64(math.floor(_scaled(v, digits - 1 - e) + 0.5))
    elif m < top // 10:
        e -= 1
        m = np.int64(math.floor(_scaled(v, digits - 1 - e) + 0.5))
    if m >= top:                         # 9.9999999996 -> 10.00000000
        m //= 10
        e += 1
    n = digits                           # significant digits left after the trailing zeros are dropped
    while n > 1 and m % 10 == 0:
        m //= 10
        n -= 1
    if -4 <= e < digits:                 # fixed notation
        if e < 0:
            out[pos] = 48
            out[pos + 1] = 46
            pos += 2
            for _ in range(-e - 1):
                out[pos] = 48
                pos += 1
            return _put_int(out, pos, m, n)
        if n <= e + 1:                   # an integer: the digits, then zeros
            pos = _put_int(out, pos, m, n)
            for _ in range(e + 1 - n):
                out[pos] = 48
                pos += 1
            return pos
        frac = n - (e + 1)
        div = _POW10_INT[frac]
        pos = _put_int(out, pos, m // div, e + 1)
        out[pos] = 46
        return _put_int(out, pos + 1, m % div, frac)
    div = _POW10_INT[n - 1]              # exponent notation: d.ddd e+XX
    pos = _put_int(out, pos, m // div, 1)
    if n > 1:
        out[pos] = 46
        pos = _put_int(out, pos + 1, m % div, n - 1)
    out[pos] = 101  # 'e'
    out[pos + 1] = 43 if e >= 0 else 45
    ae = e if e >= 0 else -e
    return _put_int(out, pos + 2, ae, 3 if ae >= 100 else 2)


@njit(cache=True)
def _format_rows(data, digits, sep, nan_word, inf_word, out):
    pos = 0
    rows, cols = data.shape
    for i in range(rows):
        for j in range(cols):
            pos = _put_g(out, pos, data[i, j], digits, nan_word, inf_word)
            out[pos] = sep if j < cols - 1 else 10
            pos += 1
    return pos


_NAN = np.frombuffer(b"nan", dtype=np.uint8)
_INF = np.frombuffer(b"inf", dtype=np.uint8)


def format_rows(data: np.ndarray, digits: int = 10, sep: str = ",") -> bytes:
    """The rows of the 2-d float array ``data`` as ASCII lines, values as ``'%.{digits}g'`` prints them,
    separated by ``sep``, each line ending in a newline."""
    if not (isinstance(digits, int) and 1 <= digits <= MAX_DIGITS):
        raise ValueError(f"digits = {digits!r} is out of range; allowed: integer 1 .. {MAX_DIGITS}")
    data = np.ascontiguousarray(data, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError(f"data has {data.ndim} dimensions; a 2-d array (rows, columns) is needed")
    if data.size == 0:
        return b""
    out = np.empty(data.size * _CHARS_PER_VALUE, dtype=np.uint8)
    n = _format_rows(data, digits, ord(sep), _NAN, _INF, out)
    return out[:n].tobytes()
