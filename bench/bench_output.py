"""Benchmark: a whole ``conex-jsb tunnel --duration 600 --out run.csv`` against real time, and what writing the
run costs. Measured side by side in one run:

1. The whole command, as a user runs it (a process each, start-up included): the 600 s figure is the
   difference of a 610 s and a 10 s run, so start-up cancels; real-time factor = 600 s / that difference
   (goal: >= 300x). For each --formats (CSV, Parquet), interleaved, medians of --repeat. The kernel alone
   (``simulate_tunnel`` of 600 s in this process, no file) is timed in the same rounds for comparison.
2. The ways to format the 600 s run's 60,001 x 26 values as CSV text, in this process (best of 3):
   Python's f-strings per value (the writer before), one ``%`` format per row, ``numpy.savetxt``,
   ``pyarrow.csv`` (plus its import, timed in a fresh process), and the numba formatter the writer uses
   (``conex_jsb.numfmt``); the Parquet writer; and ``read_run`` of the run as CSV and as Parquet.

The load average before and after each table says how busy the machine was.

    .venv/bin/python bench/bench_output.py [--repeat 3] [--formats csv parquet] [--no-writers]
"""
from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from conex_jsb.config import load_config
from conex_jsb.sim.job import TunnelJob, csv_columns
from conex_jsb.sim.run import simulate_tunnel

from bench_startup import conex_jsb_exe      # beside this script

LONG_S, SHORT_S = 610.0, 10.0


def command_s(duration_s: float, out: Path) -> float:
    cmd = [conex_jsb_exe(), "tunnel", "--duration", f"{duration_s:g}", "--out", str(out), "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def kernel_s(cfg, duration_s: float) -> float:
    job = TunnelJob(cfg, 78.0, duration_s)
    t0 = time.perf_counter()
    simulate_tunnel(cfg, job.schedule(), duration_s)
    return time.perf_counter() - t0


def whole_command(formats: list[str], repeat: int) -> None:
    cfg = load_config("conex-2k")
    kernel_s(cfg, 1.0)                                   # numba's cache loaded
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for fmt in formats:                              # warm-up (numba's cache for the formatter too)
            command_s(SHORT_S, tmp / f"w.{fmt}")
        load0 = os.getloadavg()[0]
        t: dict[str, list[float]] = {f"{fmt} {dur:g} s": [] for fmt in formats for dur in (LONG_S, SHORT_S)}
        t["kernel alone 600 s"] = []
        for _ in range(repeat):
            for fmt in formats:
                for dur in (LONG_S, SHORT_S):
                    t[f"{fmt} {dur:g} s"].append(command_s(dur, tmp / f"run{dur:g}.{fmt}"))
            t["kernel alone 600 s"].append(kernel_s(cfg, 600.0))
        load1 = os.getloadavg()[0]
        sizes = {fmt: (tmp / f"run{LONG_S:g}.{fmt}").stat().st_size / 1e6 for fmt in formats}
    med = {k: statistics.median(v) for k, v in t.items()}
    low = {k: min(v) for k, v in t.items()}     # the least disturbed round of each (a shared machine)
    print(f"whole command 'conex-jsb tunnel --duration D --out run.FMT', medians of {repeat} interleaved "
          f"(load average {load0:.2f} -> {load1:.2f})")
    print(f"{'case':24s} {'610 s run':>10s} {'10 s run':>9s} {'600 s of it':>12s} {'x real time':>12s} "
          f"{'(of minima)':>12s} {'MB (610 s)':>10s}")
    k = med["kernel alone 600 s"]
    for fmt in formats:
        long, short = med[f"{fmt} {LONG_S:g} s"], med[f"{fmt} {SHORT_S:g} s"]
        diff = long - short
        diff_low = low[f"{fmt} {LONG_S:g} s"] - low[f"{fmt} {SHORT_S:g} s"]
        print(f"{'tunnel --out run.' + fmt:24s} {long:10.3f} {short:9.3f} {diff:12.3f} {600.0 / diff:11.0f}x "
              f"{600.0 / diff_low:11.0f}x {sizes[fmt]:10.1f}")
    print(f"{'kernel alone (no file)':24s} {'':10s} {'':9s} {k:12.3f} {600.0 / k:11.0f}x "
          f"{600.0 / low['kernel alone 600 s']:11.0f}x")
    for fmt in formats:
        diff = med[f"{fmt} {LONG_S:g} s"] - med[f"{fmt} {SHORT_S:g} s"]
        print(f"{fmt}: {600.0 / diff:.0f}x real time (goal >= 300x: {'met' if 600.0 / diff >= 300 else 'missed'}); "
              f"{diff / k:.2f}x the kernel alone")


def best_s(f, n: int = 3) -> float:
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def writers() -> None:
    from conex_jsb.numfmt import format_rows
    from conex_jsb.runfile import _write_parquet, read_run, write_run
    cfg = load_config("conex-2k")
    job = TunnelJob(cfg, 78.0, 600.0)
    cols = csv_columns(simulate_tunnel(cfg, job.schedule(), 600.0))
    names = list(cols)
    data = np.column_stack([cols[n] for n in names])
    row_fmt = ",".join(["%.10g"] * len(names))

    def savetxt():
        np.savetxt(io.StringIO(), data, fmt="%.10g", delimiter=",")

    def pyarrow_csv():
        import pyarrow as pa
        import pyarrow.csv as pc
        pc.write_csv(pa.table({n: data[:, i] for i, n in enumerate(names)}), io.BytesIO(),
                     pc.WriteOptions(include_header=False))

    def parquet():
        with tempfile.TemporaryDirectory() as d:
            _write_parquet(names, data)(str(Path(d) / "r.parquet"))

    format_rows(data[:2])
    pyarrow_csv()
    load0 = os.getloadavg()[0]
    cases = {
        "f-string per value (before)": (lambda: "\n".join(",".join(f"{v:.10g}" for v in r) for r in data), 1),
        "one % format per row": (lambda: "\n".join(row_fmt % tuple(r) for r in data.tolist()), 3),
        "numpy.savetxt": (savetxt, 1),
        "pyarrow.csv (17 digits)": (pyarrow_csv, 3),
        "numba %.10g (the writer)": (lambda: format_rows(data, 10), 3),
        "Parquet (pyarrow, float64)": (parquet, 3),
    }
    times = {name: best_s(f, n) for name, (f, n) in cases.items()}
    with tempfile.TemporaryDirectory() as d:         # and reading the run back (runfile.read_run)
        for fmt in ("csv", "parquet"):
            path = Path(d) / f"r.{fmt}"
            write_run(path, cols, {"run": {"scale": 1}})
            times[f"read_run of the .{fmt}"] = best_s(lambda: read_run(path), 3)
    imp = []
    for _ in range(5):
        out = subprocess.run([sys.executable, "-c", "import time, numpy; t = time.perf_counter(); "
                              "import pyarrow, pyarrow.csv; print(time.perf_counter() - t)"],
                             capture_output=True, text=True, check=True).stdout
        imp.append(float(out))
    load1 = os.getloadavg()[0]
    ref = times["numba %.10g (the writer)"]
    print(f"\nformatting the 600 s run ({data.shape[0]} x {data.shape[1]} values), best of 1-3 "
          f"(load average {load0:.2f} -> {load1:.2f})")
    print(f"{'writer':30s} {'s':>7s} {'x numba':>8s} {'us/value':>9s}")
    for name, s in times.items():
        print(f"{name:30s} {s:7.3f} {s / ref:7.1f}x {1e6 * s / data.size:9.3f}")
    print(f"import pyarrow + pyarrow.csv in a fresh process: median {statistics.median(imp):.3f} s "
          f"(min {min(imp):.3f})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="rounds of the whole-command cases (default 3)")
    ap.add_argument("--formats", nargs="+", default=["csv", "parquet"], choices=("csv", "parquet"))
    ap.add_argument("--no-writers", action="store_true", help="skip the table of CSV formatters")
    args = ap.parse_args()
    whole_command(args.formats, args.repeat)
    if not args.no_writers:
        writers()
    return 0


if __name__ == "__main__":
    sys.exit(main())
