"""docs/validation.md's example of a run with a hidden effect, as a user runs it: each command exits 0 and prints
what the page says it prints (numbers within one unit of their last printed digit), and the sidecar declares the
default sling while the run flew the unequal one."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conex_jsb.docblocks import parse_tour
from helpers import ROOT

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
PAGE = ROOT / "docs" / "validation.md"
STEPS = parse_tour(PAGE.read_text())


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """Each step's (exit code, stdout + stderr), run in order in a folder holding the configs/ it names."""
    here = tmp_path_factory.mktemp("hidden")
    shutil.copytree(ROOT / "configs", here / "configs")
    out = []
    for step in STEPS:
        res = subprocess.run([CLI, *step.argv[1:]], cwd=here, capture_output=True, text=True,
                             env={**os.environ, "COLUMNS": "200"})
        out.append((res.returncode, res.stdout + res.stderr))
    return out, here


def test_the_example_hides_the_rigging_from_the_sidecar_and_validate_names_it(example):
    from conex_jsb.config import load_config, sidecar_config
    from conex_jsb.schema import read_toml
    outputs, here = example
    assert [s.argv[1] for s in STEPS] == ["tunnel", "validate"]
    for step, (code, output) in zip(STEPS, outputs):
        assert code == 0, f"{' '.join(step.argv)} exited {code}:\n{output[-2000:]}"
        missing = step.matches(output)
        assert missing is None, f"{' '.join(step.argv)} does not print {missing!r}; it printed:\n{output[-3000:]}"
    declared = sidecar_config(read_toml(here / "rigged.toml", "sidecar"), here / "rigged.toml")
    assert list(declared.rig.cable_length_offset_ft) == list(load_config("conex-2k").rig.cable_length_offset_ft)
    hidden = load_config("conex-2k", here / "configs" / "rear-cables-0.6ft-longer.toml").rig.cable_length_offset_ft
    assert hidden[0] - hidden[2] == pytest.approx(0.6)        # what the page says the file rigs


def test_a_bad_hidden_file_is_one_line_naming_it_and_writes_nothing(tmp_path):
    (tmp_path / "bad.toml").write_text("[rig]\ncable_length_offset_ft = [0.3, 0.3]\n")
    res = subprocess.run([CLI, "tunnel", "--hidden", "bad.toml", "--duration", "1", "--out", "run.csv"], cwd=tmp_path,
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "'bad.toml'" in res.stderr and "rig.cable_length_offset_ft" in res.stderr and "4 elements" in res.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"bad.toml"}
