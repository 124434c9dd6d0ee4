"""The wheel carries everything: built from the project's files, installed into a fresh venv (pip's cache makes
the dependencies quick), `conex-jsb fly` and a two-speed `sweep` run from a folder outside the checkout, and a
sweep that cannot trim (a 90,000 lb load) fails with a non-zero exit and no traceback.

The installed package starts with the checkout's numba cache beside it (numba's ``__pycache__`` entries and the
kernel-source stamps, :mod:`conex_jsb.kernel_cache`; never part of the wheel): numba stamps an entry with its
source file's content, and the wheel's sources are the checkout's, so the venv's first ``conex-jsb`` loads the
kernels the suite has compiled instead of compiling them again for a minute and a half. Where the checkout has
none (or another numba), the venv compiles its own, as any fresh install does."""

import csv
import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "conex_jsb"
NUMBA_CACHE_FILES = ("*.nbi", "*.nbc", "*.kernel-sources")    # numba's index and code; the kernel-source stamps
# what the wheel is built from (a copy, so the build leaves no build/ folder in the checkout)
SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "conex_jsb", "aircraft", "scripts")


def _run(argv, cwd, timeout=900):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(a) for a in argv], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.nb[ic]"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(p, src / name)
    t0 = time.perf_counter()
    r = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src), "-w", tmp / "dist"], tmp)
    assert r.returncode == 0, r.stderr[-3000:]
    t_build = time.perf_counter() - t0
    (wheel,) = (tmp / "dist").glob("conex_jsb-*.whl")
    venv = tmp / "venv"
    r = _run([sys.executable, "-m", "venv", venv], tmp)
    assert r.returncode == 0, r.stderr
    t0 = time.perf_counter()
    # --no-compile: the byte code is compiled at first import instead (halves the install on this machine)
    r = _run([venv / "bin" / "python", "-m", "pip", "install", "-q", "--no-compile", wheel], tmp)
    assert r.returncode == 0, r.stderr[-3000:]
    print(f"wheel built in {t_build:.1f} s, installed with its dependencies in {time.perf_counter() - t0:.1f} s")
    (installed,) = venv.glob("lib/python*/site-packages/conex_jsb")
    for pattern in NUMBA_CACHE_FILES:
        for cached in PACKAGE.rglob(f"__pycache__/{pattern}"):
            target = installed / cached.relative_to(PACKAGE)
            target.parent.mkdir(exist_ok=True)
            shutil.copy2(cached, target)
    work = tmp / "work"              # outside the checkout: nothing but the installed wheel to read
    work.mkdir()
    return wheel, venv / "bin" / "conex-jsb", work


def test_wheel_carries_the_aircraft(wheel_venv):
    wheel, *_ = wheel_venv
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in ("aircraft/ch47/ch47.xml", "aircraft/ch47/systems/ch47_autopilot.xml",
                "aircraft/ch47/systems/ch47_controls.xml", "aircraft/ch47/ch47_60kt_init.xml", "scripts/ch47_60kt.xml"):
        assert f"conex_jsb/{rel}" in names
        assert zipfile.ZipFile(wheel).read(f"conex_jsb/{rel}") == (ROOT / rel).read_bytes()


def test_wheel_fly(wheel_venv):
    _, cli, work = wheel_venv
    r = _run([cli, "fly", "--airspeed", "60", "--duration", "2", "--out", "fly.csv"], work)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = list(csv.DictReader((work / "fly.csv").open()))
    assert len(rows) >= 40 and abs(float(rows[-1]["airspeed_kt"]) - 60.0) < 1.0


def test_wheel_sweep_two_speeds(wheel_venv):
    _, cli, work = wheel_venv
    r = _run([cli, "sweep", "--speeds", "40", "60", "--duration", "3", "--no-progress", "--out", "sweep.json"], work)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = list(csv.DictReader((work / "sweep.csv").open()))
    assert sorted({float(row["airspeed_kt"]) for row in rows}) == [40.0, 60.0]   # each mode flown at both
    assert all(row["status"] == "ok" for row in rows), [row["status"] for row in rows]
    assert json.loads((work / "sweep.json").read_text())
    assert (work / "sweep.png").stat().st_size > 0


def test_wheel_sweep_that_cannot_trim_fails_without_traceback(wheel_venv):
    _, cli, work = wheel_venv
    (work / "heavy.toml").write_text("[load]\nweight_lb = 90000.0\n")
    r = _run([cli, "sweep", "--speeds", "40", "60", "--duration", "3", "--no-progress", "--config", "heavy.toml",
              "--out", "heavy.json"], work)
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    assert r.returncode != 0, f"exit {r.returncode}: a sweep where no speed trims must fail\n{r.stdout[-2000:]}"
