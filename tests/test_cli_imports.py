"""A command imports only what it uses: which heavy libraries a real ``conex-jsb`` run has in ``sys.modules``
(in a fresh interpreter). Structural, not timed: the times are in bench/bench_startup.py."""

import json
import subprocess
import sys

import pytest

HEAVY = ("control", "matplotlib", "scipy.signal", "scipy.optimize", "scipy.stats", "dask", "distributed",
         "pyarrow", "pandas", "pymavlink", "mcap", "rich", "jsbsim")

PROBE = """
import json, sys
from conex_jsb.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "modules": sorted(sys.modules)}))
"""


def loaded_after(*argv: str, names=HEAVY) -> set[str]:
    """Which of ``names`` are in sys.modules after ``conex-jsb ARGV`` ran in a fresh process."""
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["rc"] == 0
    return {m for m in names if m in report["modules"]}


def test_open_loop_tunnel_run_imports_no_heavy_library(tmp_path):
    assert loaded_after("tunnel", "--duration", "1", "--out", str(tmp_path / "run.csv")) == set()


def test_config_show_imports_no_heavy_library_and_no_numba():
    assert loaded_after("config", "show", names=HEAVY + ("numba",)) == set()


@pytest.mark.parametrize("extra, expect", [
    (("--ach", "lagged-roll"), {"control"}),                 # the controllers are python-control blocks
    (("--mcap", "{tmp}/run.mcap"), {"mcap"}),
])
def test_what_a_run_asks_for_is_imported(tmp_path, extra, expect):
    """The probe sees the libraries a run does use (so the checks above can fail)."""
    extra = [e.format(tmp=tmp_path) for e in extra]
    assert expect <= loaded_after("tunnel", "--duration", "1", "--out", str(tmp_path / "run.csv"), *extra)
