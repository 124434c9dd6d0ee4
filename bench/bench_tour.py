"""Benchmark: one measured time per command of the README's tour (and, with ``--sweep``, the default
``conex-jsb sweep`` of the README's first command), with the machine and its load, written to
``docs/results/timings.json``, from which ``python -m conex_jsb.docblocks`` renders the README's timing lines.

Each command runs once, as the README gives it, in a temporary folder, in the order given (later commands read
earlier ones' files); its wall time and its CPU time (user + system of the process and its children) are
recorded with the 1-minute load average before and after. On a shared machine the CPU time is the steadier
number. Without ``--sweep`` the sweep's earlier entry in the file is kept.

    .venv/bin/python bench/bench_tour.py [--sweep] [--note-sweep "first run: numba compiled its kernels"]
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from conex_jsb.docblocks import TIMINGS_FILE, parse_tour  # noqa: E402

CLI = str(Path(sys.executable).parent / "conex-jsb")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def timed(argv: list[str], cwd: Path) -> dict:
    """Run ``argv`` (``conex-jsb ...``) in ``cwd``; its wall and CPU seconds and the load before and after."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = subprocess.run([CLI, *argv[1:]], cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {res.returncode}: {res.stderr.strip()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"command": " ".join(argv), "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "load_average": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweep", action="store_true", help="also time the default sweep (2-6 min)")
    ap.add_argument("--note-sweep", default="", help="a note for the sweep's line (e.g. a first run)")
    args = ap.parse_args()
    path = ROOT / TIMINGS_FILE
    old = json.loads(path.read_text()) if path.exists() else {"commands": []}
    steps = parse_tour((ROOT / "README.md").read_text())
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for step in steps:
            out.append(timed(list(step.argv), Path(tmp)))
            print(f"{out[-1]['wall_s']:8.2f} s wall {out[-1]['cpu_s']:8.2f} s CPU  {out[-1]['command']}")
        if args.sweep:
            sweep = timed(["conex-jsb", "sweep", "--no-progress"], Path(tmp))
            sweep["command"] = "conex-jsb sweep"
            if args.note_sweep:
                sweep["note"] = args.note_sweep
            out.append(sweep)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    for c in out:
        c.update(date=datetime.date.today().isoformat(), commit=commit)
    if not args.sweep:
        out += [c for c in old["commands"] if c["command"] == "conex-jsb sweep"]
    doc = {"machine": {"cpu": _cpu_model(), "cores": os.cpu_count(), "python": f"Python {platform.python_version()}"},
           "commands": out}
    path.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
