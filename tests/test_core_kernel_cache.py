"""numba's disk cache follows the kernel sources across files: a developer edits a constant in the load's
derivative (``load/model.py``) and the stepping loop compiled in another file (``sim/integrate.py``, loaded
from the cache) runs the new code. Real processes on a copy of the package, numba's real disk cache.

The copy takes the checkout's own cache with it (numba's in-tree ``__pycache__`` and the kernel-source stamps):
numba keys a cache entry on its source file's content, so the copy's first process loads the kernels the suite
has already compiled instead of compiling them again (when the checkout has none yet, it compiles them), and the
edit then meets exactly what a developer has: a stepping loop cached before the edit."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import conex_jsb

RUN = """
import numpy as np
import conex_jsb
from conex_jsb.config import load_config
from conex_jsb.load.model import LoadModel, N_OUTPUTS
from conex_jsb.sim.integrate import run_tunnel_chunk
assert conex_jsb.__file__.startswith({root!r}), conex_jsb.__file__
cfg = load_config("conex-2k")
m = LoadModel(cfg)
x0 = np.zeros(19)   # c.g. at the hooks: the cables slack, the load falls
n = 20
out = np.empty((n + 1, N_OUTPUTS)); states = np.empty((n + 1, 19))
x, *_ = run_tunnel_chunk(x0, 0, n, 0.01, 1, np.zeros(n + 1), np.zeros(n + 1), np.array([-1.0, 0.0, 0.0]),
                         m.hooks.r0_e_ft, m.hooks.lat_axis_e, m.length_ft, m.params, np.full(3, np.inf), states, out, 0)
print(repr(float(x[8])))
"""
GRAVITY = "force[k, i] = 0.0 + mg * rot[2, k, i]"


def _run(root: Path) -> float:
    # numba's in-tree cache (the copy's __pycache__), where the checkout's cache was copied to
    env = {**{k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}, "PYTHONPATH": str(root)}
    p = subprocess.run([sys.executable, "-c", RUN.format(root=str(root))], cwd=root, env=env, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return float(p.stdout.strip().splitlines()[-1])


def test_editing_the_derivative_reaches_the_cached_stepping_loop(tmp_path):
    shutil.copytree(Path(conex_jsb.__file__).parent, tmp_path / "conex_jsb", ignore=shutil.ignore_patterns("*.pyc"))
    model_py = tmp_path / "conex_jsb" / "load" / "model.py"
    w_before = _run(tmp_path)                      # the checkout's cache (else compiled and cached here)
    assert _run(tmp_path) == w_before              # loaded from the cache: the same code
    src = model_py.read_text()
    assert src.count(GRAVITY) == 1
    model_py.write_text(src.replace(GRAVITY, GRAVITY + " * 2.0"))   # twice the gravity in the derivative
    w_after = _run(tmp_path)
    # falling from rest for 0.2 s: w grows about twice as fast with twice the gravity
    print(f"\nw after 0.2 s: {w_before:.6g} ft/s with g, {w_after:.6g} ft/s with 2 g")
    assert abs(w_after / w_before - 2.0) < 0.2, (w_before, w_after)
