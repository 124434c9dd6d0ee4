"""The suite has no __init__.py files (pytest's default rootdir import mode): two test files with the same name
in different folders stop collection with "import file mismatch". Every test file name is unique."""
from collections import Counter
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def test_test_file_names_are_unique():
    names = Counter(p.name for p in TESTS.rglob("test_*.py"))
    twice = {n: sorted(str(p.relative_to(TESTS)) for p in TESTS.rglob(n)) for n, c in names.items() if c > 1}
    assert not twice, f"test files sharing a name (rename one): {twice}"
