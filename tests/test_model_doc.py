"""docs/model.md documents every column and sidecar key the simulation writes, and every quantity, unit and state
the code's own registries name, so the user's model document cannot drift from what the commands emit.

The runs are real (`conex-jsb tunnel` open loop and closed loop, `conex-jsb fly` with both controllers), short."""

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from conex_jsb.control.cable_length import FORCE_UNITS
from conex_jsb.load.model import OUTPUT_NAMES, STATE_NAMES
from conex_jsb.runfile import QUANTITIES
from conex_jsb.units import ALLOWED_UNITS
from conex_jsb.config import SIDECAR_TABLES
from conex_jsb.validation.measured import STATION_KEYS
from helpers import ROOT

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
DOC = (ROOT / "docs" / "model.md").read_text()
DOCUMENTED = set(re.findall(r"`([^`\s]+)`", DOC))      # every backticked name

RUNS = {   # what each kind of run writes: the command's arguments after the subcommand
    "tunnel open loop": ("tunnel", "--duration", "1", "--no-progress", "--out", "{out}"),
    "tunnel, lagged-roll ACH + cable length + yaw-rate damper": ("tunnel", "--duration", "1", "--no-progress", "--ach",
                                                                 "lagged-roll", "--cable-length-control",
                                                                 "--yaw-damper", "--out", "{out}"),
    "fly, flight ACH + cable length, a pilot doublet": ("fly", "--duration", "0.5", "--ach", "--cable-length-control",
                                                        "--pilot", "lateral:doublet", "--out", "{out}"),
}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """{run kind: (CSV header, sidecar)} of a fresh run of each kind."""
    out = {}
    for i, (kind, argv) in enumerate(RUNS.items()):
        path = tmp_path_factory.mktemp("model_doc") / f"run{i}.csv"
        res = subprocess.run([CLI, *(a.format(out=path) for a in argv)], capture_output=True, text=True)
        assert res.returncode == 0, f"{kind}: {res.stderr}"
        header = path.read_text().split("\n", 1)[0].split(",")
        out[kind] = (header, tomllib.loads(path.with_suffix(".toml").read_text()))
    return out


def _missing(names):
    return sorted(n for n in names if n not in DOCUMENTED)


@pytest.mark.parametrize("kind", list(RUNS))
def test_every_column_a_run_writes_is_in_the_model_document(written, kind):
    header, _ = written[kind]
    assert len(header) > 20, header
    assert not _missing(header), f"{kind}: columns not in docs/model.md: {_missing(header)}"


@pytest.mark.parametrize("kind", list(RUNS))
def test_every_run_key_of_the_sidecar_is_in_the_model_document(written, kind):
    _, side = written[kind]
    keys = set(side["run"]) | ({"hook_fwd_b_ft", "hook_rear_b_ft"} & set(side.get("aircraft", {})))
    assert not _missing(keys), f"{kind}: sidecar keys not in docs/model.md: {_missing(keys)}"


def test_the_registries_quantities_units_and_states_are_in_the_model_document():
    columns = [f"{q}_{unit}" for q, (_, unit) in QUANTITIES.items()]
    assert not _missing(columns), f"quantities (runfile.QUANTITIES) not documented: {_missing(columns)}"
    assert not _missing(ALLOWED_UNITS), f"units (units.ALLOWED_UNITS) not documented: {_missing(ALLOWED_UNITS)}"
    assert not _missing(STATE_NAMES), f"states (load.model.STATE_TABLE) not documented: {_missing(STATE_NAMES)}"
    others = [n for n in OUTPUT_NAMES if n.rpartition("_")[0] not in QUANTITIES]
    assert not _missing(others), f"model outputs (load.model.OUTPUT_NAMES) not documented: {_missing(others)}"
    clc = [f"clc_force_diff{f}_{u}" for u in FORCE_UNITS for f in ("", "_filt")]
    assert not _missing(clc), f"cable-length signals in each force unit not documented: {_missing(clc)}"
    tables = [f"[{t}]" for t in SIDECAR_TABLES]
    assert not _missing(tables) and not _missing(STATION_KEYS), "sidecar tables or [aircraft] keys not documented"
