"""Shared test helpers: comparisons that print the worst deviation per channel."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import Mapping

import numpy as np
import pytest

DATA_DIR = Path(__file__).resolve().parent / "data"
ROOT = DATA_DIR.parent.parent

# MAVProxy, the ground station the interop tests talk to: the `interop` extra, which CI installs and `[test]` does
# not (its map and video stack is most of an install's size)
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
needs_mavproxy = pytest.mark.skipif(not Path(MAVPROXY).exists(),
                                    reason="MAVProxy is not installed: it is the 'interop' extra "
                                           "(pip install -e '.[test,interop]'; CI installs it)")


def worst_deviations(actual: Mapping[str, np.ndarray], expected: Mapping[str, np.ndarray]) -> dict[str, tuple]:
    """Per channel: (max |a - e|, index of it, a there, e there)."""
    out = {}
    for name, e in expected.items():
        a = np.asarray(actual[name], dtype=float)
        e = np.asarray(e, dtype=float)
        dev = np.abs(a - e)
        i = int(np.nanargmax(dev)) if dev.size else 0
        out[name] = (float(dev.flat[i]), i, float(a.flat[i]), float(e.flat[i]))
    return out


def assert_channels_close(actual: Mapping[str, np.ndarray], expected: Mapping[str, np.ndarray],
                          atol: float | Mapping[str, float], rtol: float = 0.0, what: str = "") -> None:
    """Assert every channel is within ``atol + rtol |expected|``; on failure list each channel's worst deviation."""
    worst = worst_deviations(actual, expected)
    bad = []
    lines = []
    for name, (dev, i, a, e) in worst.items():
        tol = (atol[name] if isinstance(atol, Mapping) else atol) + rtol * abs(e)
        flag = "FAIL" if not dev <= tol else "ok"
        lines.append(f"  {flag:4s} {name:>12s}: worst |dev| = {dev:.3e} at sample {i} (got {a:.9g}, "
                     f"expected {e:.9g}, tol {tol:.2e})")
        if flag == "FAIL":
            bad.append(name)
    assert not bad, f"{what} channels out of tolerance: {', '.join(bad)}\n" + "\n".join(lines)
