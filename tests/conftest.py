"""The suite's shared setup: ``tests/`` on the import path (helpers.py), and the order the test files are handed
out in.

With ``--dist loadfile`` (pyproject.toml) every file runs on one worker, handed out in collection order. xdist's
default order (most tests first) put the few-test files that cost the most (the windowed flight attribution,
the wheel in a fresh venv, the kernel-cache processes: 1-4 tests, 80-200 s each) at the end, where one worker
ran them alone while the other sat idle. Handed out longest first (``--no-loadscope-reorder`` keeps this order),
the workers end together. A file's cost is what it took in the last run on this checkout (pytest's cache,
``.pytest_cache``), else :data:`HEAVIEST_FIRST`; the order changes which worker runs a file, never what runs."""

import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

COST_KEY = "conex_jsb/test_file_seconds"

# the costliest files' seconds on one worker until a run has recorded its own: the serial measurements of
# 2026-12-25 on the 2-core machine under load (the flight attributions at load average 3-5: clean + IMU lag
# 770 s, rear hook 750 s, the windowed 40 s record 672 s; earlier, at load 5-7: the released flight 137, the
# wheel 105, the noise-free flight's resolution 100, the rear hook's tunnel attribution 83, the kernel cache 83,
# the report's calibration block 79), the aircraft INS file estimated from its attribution's share
HEAVIEST_FIRST = {
    "tests/validation/test_flight_attribution.py": 770.0,
    "tests/validation/test_flight_attribution_rear_hook.py": 750.0,
    "tests/validation/test_flight_attribution_windows.py": 672.0,
    "tests/validation/test_aircraft_ins.py": 400.0,
    "tests/validation/test_flight_release.py": 137.0,
    "tests/test_wheel.py": 105.0,
    "tests/validation/test_resolution.py": 100.0,
    "tests/validation/test_attribution.py": 95.0,
    "tests/test_core_kernel_cache.py": 83.0,
    "tests/analysis/test_report.py": 80.0,
}

_seconds: dict[str, float] = defaultdict(float)


def _file(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def pytest_collection_modifyitems(config, items):
    """Longest file first (a stable sort: a file's tests keep their order, files of no known cost keep theirs)."""
    cache = getattr(config, "cache", None)
    cost = {**HEAVIEST_FIRST, **(cache.get(COST_KEY, {}) if cache is not None else {})}
    items.sort(key=lambda item: -cost.get(_file(item.nodeid), 0.0))


def pytest_runtest_logreport(report):
    _seconds[_file(report.nodeid)] += report.duration


def pytest_sessionfinish(session):
    """The files' seconds of this run kept for the next (the controller's, or the only process's); a partial run
    updates the files it ran."""
    cache = getattr(session.config, "cache", None)
    if cache is None or hasattr(session.config, "workerinput") or not _seconds:
        return
    cache.set(COST_KEY, {**cache.get(COST_KEY, {}), **{f: round(s, 2) for f, s in _seconds.items()}})
