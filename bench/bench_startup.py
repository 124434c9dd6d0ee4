"""Benchmark: how long a command takes to start. Wall time of whole processes, measured side by side in one
run (the cases interleaved, each --repeat times; medians), ratios to the reference printed beside them:

* reference: ``python -c "import numpy, numba, jsbsim"`` (what the simulation cannot do without);
* numba's first call: the same plus the first call of one small kernel loaded from numba's disk cache
  (numba sets up its typing and target registries at that call, and its BLAS check imports scipy.linalg):
  the least any command that runs a numba kernel can take;
* ``conex-jsb config show`` (no simulation: numpy and the presets only);
* ``conex-jsb tunnel --duration 1 --out run.csv`` (the goal: at most 1.5x the reference).

Every case runs once before timing (numba's cache filled). The load average before and after says how busy
the machine was; on a busy machine the CPU time of each process (user + system, its children included) is the
steadier measure, printed beside the wall time. Measured (load average ~5, medians of 5): numba's first call
alone is 2.1x the reference (CPU 1.36 s against 0.64 s), so the tunnel's 1.5x goal is below numba's own floor;
the tunnel took 1.08x numba's first call (CPU 1.47 s), as did the code before the stepper's last merges
(c060382) and less than at the start-up work itself (f826170: 1.24x, 1.68 s): ratios that moved between
measurements moved with the machine's load, not with the code (two runs of the same two trees, minutes apart:
1.68 / 1.79 s, then 1.90 / 1.71 s CPU: medians move by 0.1-0.2 s on a shared machine).

    .venv/bin/python bench/bench_startup.py [--repeat 7]
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

KERNEL = """from numba import njit


@njit(cache=True)
def kernel(x):
    return x * 2.0 + 1.0
"""


def conex_jsb_exe() -> str:
    exe = Path(sys.executable).with_name("conex-jsb")
    return str(exe) if exe.exists() else "conex-jsb"


def cases(tmp: Path) -> dict[str, list[str]]:
    (tmp / "tiny_kernel.py").write_text(KERNEL)
    py = sys.executable
    return {
        "reference: import numpy, numba, jsbsim": [py, "-c", "import numpy, numba, jsbsim"],
        "numba's first call (one cached kernel)":
            [py, "-c", f"import sys; sys.path.insert(0, {str(tmp)!r}); import numpy, numba, jsbsim, tiny_kernel; "
                       "tiny_kernel.kernel(1.0)"],
        "conex-jsb config show": [conex_jsb_exe(), "config", "show"],
        "conex-jsb tunnel --duration 1": [conex_jsb_exe(), "tunnel", "--duration", "1", "--out",
                                          str(tmp / "run.csv"), "--no-progress"],
    }


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def wall_s(cmd: list[str]) -> tuple[float, float]:
    """(wall time, CPU time) of one run of ``cmd``."""
    c0, t0 = _children_cpu_s(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0, _children_cpu_s() - c0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="timed runs of each case (default 7)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        cs = cases(tmp)
        for cmd in cs.values():      # warm-up: numba's cache, the OS's file cache
            wall_s(cmd)
        load0 = os.getloadavg()[0]
        times: dict[str, list[float]] = {name: [] for name in cs}
        cpu: dict[str, list[float]] = {name: [] for name in cs}
        for _ in range(args.repeat):
            for name, cmd in cs.items():
                w, c = wall_s(cmd)
                times[name].append(w)
                cpu[name].append(c)
        load1 = os.getloadavg()[0]
    med = {name: statistics.median(t) for name, t in times.items()}
    med_cpu = {name: statistics.median(t) for name, t in cpu.items()}
    ref_name, floor_name, tunnel = ("reference: import numpy, numba, jsbsim", "numba's first call (one cached kernel)",
                                    "conex-jsb tunnel --duration 1")
    ref, floor = med[ref_name], med[floor_name]
    print(f"start-up of the whole process, median of {args.repeat} (interleaved) "
          f"(load average {load0:.2f} -> {load1:.2f})")
    print(f"{'case':42s} {'wall s':>7s} {'min s':>7s} {'x ref':>7s} {'x numba':>8s} {'CPU s':>7s} {'x ref':>7s} "
          f"{'x numba':>8s}")
    for name, t in times.items():
        print(f"{name:42s} {med[name]:7.3f} {min(t):7.3f} {med[name] / ref:6.2f}x {med[name] / floor:7.2f}x "
              f"{med_cpu[name]:7.3f} {med_cpu[name] / med_cpu[ref_name]:6.2f}x "
              f"{med_cpu[name] / med_cpu[floor_name]:7.2f}x")
    ratio = med[tunnel] / ref
    print(f"tunnel --duration 1: {ratio:.2f}x the reference (goal <= 1.5x: {'met' if ratio <= 1.5 else 'missed'}); "
          f"{med[tunnel] / floor:.2f}x numba's first call; CPU time {med_cpu[tunnel] / med_cpu[ref_name]:.2f}x / "
          f"{med_cpu[tunnel] / med_cpu[floor_name]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
