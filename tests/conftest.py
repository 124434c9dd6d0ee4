"""The suite's shared setup: ``tests/`` on the import path (helpers.py), and the order the test files are handed
out in.

With ``--dist loadfile`` (pyproject.toml) every file runs on one worker, handed out in collection order. xdist's
default order (most tests first) put the few-test files that cost the most (the windowed flight attribution,
the wheel in a fresh venv, the kernel-cache processes: 1-4 tests, 40-200 s each) at the end, where one worker
ran them alone while the other sat idle. Handed out longest first (``--no-loadscope-reorder`` keeps this order),
the workers end together. A file's cost is what it took in the last run on this checkout (pytest's cache,
``.pytest_cache``), else :data:`HEAVIEST_FIRST`; the order changes which worker runs a file, never what runs."""

import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

COST_KEY = "conex_jsb/test_file_seconds"

# the costliest files' seconds on one worker until a run has recorded its own: the slowest test phases of the
# README's test command on main of 2026-12-25 (`--durations=20`, first run in a fresh checkout, load 2-3), summed
# per file; the wheel's, the kernel cache's, the report's and the resolution's scaled by the CPU their files'
# speed-ups saved (`-n 0`: 140 -> 62 s, 106 -> 55 s, 51 -> 44 s, 118 -> 78 s)
HEAVIEST_FIRST = {
    "tests/validation/test_flight_attribution.py": 204.0,
    "tests/validation/test_flight_attribution_rear_hook.py": 198.0,
    "tests/validation/test_flight_attribution_windows.py": 86.0,
    "tests/test_wheel.py": 75.0,
    "tests/validation/test_resolution.py": 65.0,
    "tests/validation/test_aircraft_ins.py": 64.0,
    "tests/validation/test_proposal_flight.py": 58.0,
    "tests/validation/test_attribution.py": 55.0,
    "tests/test_core_kernel_cache.py": 43.0,
    "tests/validation/test_instruments.py": 42.0,
    "tests/analysis/test_report.py": 36.0,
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
