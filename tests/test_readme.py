"""The README as a user reads it: its tour runs and prints what it says; its measured blocks are what the committed
results render to (``conex_jsb.docblocks``), and those results agree with a fresh run; it cites nothing outside
the repository.

The tour runs once per module, every command as the README gives it (the durations there are already short),
in one temporary folder, in order."""

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conex_jsb.docblocks import FILES, SWEEP_FILE, TIMINGS_FILE, parse_tour, rendered, within_last_digit
from conex_jsb.analysis.report import CALIBRATION_FILE
from helpers import ROOT

CLI = shutil.which("conex-jsb") or str(Path(sys.executable).parent / "conex-jsb")
README = (ROOT / "README.md").read_text()
TOUR = parse_tour(README)


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    """Each tour step's (exit code, stdout + stderr, wall s), and the folder the tour ran in."""
    here = tmp_path_factory.mktemp("tour")
    out = []
    for step in TOUR:
        t0 = time.perf_counter()
        res = subprocess.run([CLI, *step.argv[1:]], cwd=here, capture_output=True, text=True,
                             env={**os.environ, "COLUMNS": "200"})
        out.append((res.returncode, res.stdout + res.stderr, time.perf_counter() - t0))
    return out, here


def test_the_tour_is_a_list_of_conex_jsb_commands_each_with_what_it_prints():
    assert len(TOUR) >= 8
    for step in TOUR:
        assert step.argv[0] == "conex-jsb" and step.prints, step


@pytest.mark.parametrize("i", range(len(TOUR)), ids=[" ".join(s.argv[1:3]) for s in TOUR])
def test_every_tour_command_exits_0_and_prints_what_the_readme_says(tour, i):
    code, output, _ = tour[0][i]
    step = TOUR[i]
    assert code == 0, f"{' '.join(step.argv)} exited {code}:\n{output[-2000:]}"
    missing = step.matches(output)
    assert missing is None, f"{' '.join(step.argv)} does not print {missing!r}; it printed:\n{output[-3000:]}"


def test_the_generated_blocks_are_what_the_committed_results_render_to():
    for path, text in rendered(ROOT).items():
        assert (ROOT / path).read_text() == text, f"{path} is stale: run python -m conex_jsb.docblocks"
    assert set(FILES) == {Path("README.md"), Path("docs/host.md")}


def test_the_committed_sweep_agrees_with_a_fresh_flight_at_the_precision_the_docs_print(tour):
    """The tour's one-speed sweep (60 kt, open loop) flies the default sweep's 60 kt flight again; the committed
    report's numbers that the README and docs/host.md print (two decimals) must agree to their last digit."""
    _, here = tour
    fresh = [r for r in json.loads((here / "sweep60.json").read_text())["rows"] if r["mode"] == "open loop"]
    committed = {(r["mode"], r["airspeed_kt"]): r for r in json.loads((ROOT / SWEEP_FILE).read_text())["rows"]}
    assert len(fresh) == 1 and fresh[0]["airspeed_kt"] == 60.0
    old = committed[("open loop", 60.0)]
    for key in ("psi_amp_deg", "phi_amp_deg", "theta_trim_deg", "rear_slack_fraction", "hook_max_ft"):
        assert abs(fresh[0][key] - old[key]) <= 0.01, (key, fresh[0][key], old[key])


def test_every_tour_command_has_a_measured_time():
    timed = {c["command"] for c in json.loads((ROOT / TIMINGS_FILE).read_text())["commands"]}
    assert {" ".join(s.argv) for s in TOUR} | {"conex-jsb sweep"} == timed


def test_the_readme_docs_and_package_cite_nothing_outside_the_repository():
    """What a user reads (the README, docs/, and the package's help texts, messages, docstrings, presets and
    dialect, the shipped configs, benchmarks and examples) names no file that lives outside the repository."""
    outside = re.compile(r"MODEL\.md|reference_model\.toml|ARCHITECTURE|shared/reference|\.\./shared")
    paths = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    for folder in ("conex_jsb", "configs", "bench", "examples", "scripts"):
        paths += sorted(p for ext in ("py", "toml", "xml", "md") for p in (ROOT / folder).rglob(f"*.{ext}"))
    hits = [f"{path.relative_to(ROOT)}:{n}" for path in paths
            for n, line in enumerate(path.read_text().splitlines(), 1) if outside.search(line)]
    assert not hits, f"cites a file outside the repository: {hits}"


# The README's paper-results paragraph quotes what tour commands print: (README pattern, the tour command whose
# output has it, output pattern), each pattern capturing the same numbers in the same order.
QUOTED = [
    (r"roll-yaw frequency (\S+) rad/s", "conex-jsb modes", r"roll-yaw coupled\s+\S+\s+\+(\S+)j"),
    (r"roll-yaw growth \((\S+) 1/s", "conex-jsb modes", r"roll-yaw coupled\s+(\S+)\s"),
    (r"cable-stretching modes \((\S+) / (\S+) rad/s", "conex-jsb modes",
     r"(?m)^lateral cable stretching\s+\S+\s+\+(\S+)j[\s\S]*^longitudinal cable stretching\s+\S+\s+\+(\S+)j"),
    (r"ACH margins at 91 kt \((\S+) dB / (\S+) deg", "conex-jsb design-ach",
     r"gain margin\s+(\S+) dB[\s\S]*?phase margin\s+(\S+) deg"),
    (r"the slack speed \((\S+) kt, paper 105", "conex-jsb trim", r"rear cable slack at (\S+) kt"),
]


@pytest.mark.parametrize("readme_pattern, command, output_pattern", QUOTED, ids=[q[0][:30] for q in QUOTED])
def test_the_readme_quotes_the_paper_results_as_a_fresh_tour_prints_them(tour, readme_pattern, command,
                                                                          output_pattern):
    text = re.sub(r"\s+", " ", README)
    quoted = re.search(readme_pattern, text)
    assert quoted, f"the README no longer says {readme_pattern!r}"
    i = next(i for i, s in enumerate(TOUR) if " ".join(s.argv).startswith(command))
    printed = re.search(output_pattern, tour[0][i][1])
    assert printed, f"{command} no longer prints {output_pattern!r}"
    for q, p in zip(quoted.groups(), printed.groups()):
        assert within_last_digit(q.rstrip(".,"), float(p)), (readme_pattern, q, p)


def test_the_readme_quotes_the_calibration_cost_of_the_committed_calibration():
    cal = json.loads((ROOT / "docs" / CALIBRATION_FILE).read_text())
    quoted = re.search(r"cost (\S+) -> (\S+) \(sum of squared", re.sub(r"\s+", " ", README))
    assert quoted and within_last_digit(quoted[1], cal["cost_before"]) and within_last_digit(quoted[2],
                                                                                               cal["cost_after"])


def _subcommands(parser) -> dict[str, set[str]]:
    """'tunnel' / 'config show' / ... -> the option strings its parser accepts (the global ones included)."""
    out: dict[str, set[str]] = {}
    common = {o for a in parser._actions for o in a.option_strings}

    def walk(p, prefix):
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        options = {o for a in p._actions for o in a.option_strings}
        if prefix:
            out[prefix] = options | common
        for action in subs:
            for name, sub in action.choices.items():
                walk(sub, f"{prefix} {name}".strip())
    walk(parser, "")
    return out


def test_every_option_the_readme_commands_table_names_is_an_option_of_its_command():
    from conex_jsb.cli import build_parser
    commands = _subcommands(build_parser())
    table = README.split("## Commands", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in table.splitlines() if line.startswith("| `conex-jsb")]
    assert len(rows) >= 12
    for row in rows:
        first = row.split(" | ")[0]
        named = [max((c for c in commands if re.match(rf"conex-jsb {c}(\s|$)", cmd)), key=len, default=None)
                 for cmd in re.findall(r"`(conex-jsb [^`]*)`", first)]
        assert named and None not in named, f"a command the CLI does not have: {first}"
        accepted = set().union(*(commands[c] for c in named))
        unknown = sorted(set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", row)) - accepted)
        assert not unknown, f"{named}: the README names options the command does not take: {unknown}"


def _report_rows(heading: str) -> dict[str, list[str]]:
    """The rows (name -> cells) of the table under ``heading`` in docs/paper-comparison.md's calibration block,
    which `conex-jsb report` generates."""
    text = (ROOT / "docs" / "paper-comparison.md").read_text().split(heading, 1)[1].split("\n###", 1)[0]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines() if line.startswith("| ")]
    return {r[0]: r for r in rows[1:]}


TARGETS, HELD = "### Targets (fitted), before and after", "### Held-out checks (never fitted), before and after"
# (README pattern, table, row, column index, cell pattern): targets columns are name, paper, aim, before (3), after
# (4), within; held-out ones name, paper, before (2), after (3), within. Both patterns capture one number.
REPORTED = [
    (r"the roll-yaw frequency (\S+) rad/s \(paper 4\.40\)", TARGETS, "roll_yaw_91kt_imag_rad_s", 4, r"(\S+)"),
    (r"the 80 kt limit cycle psi (\S+), phi \S+ deg \(paper 20", TARGETS, "lco_80kt_psi_deg", 4, r"(\S+)"),
    (r"the 80 kt limit cycle psi \S+, phi (\S+) deg \(paper 20", TARGETS, "lco_80kt_phi_deg", 4, r"(\S+)"),
    (r"theta_F changes (\S+) deg", HELD, "theta_fwd_change_0_105kt_deg", 3, r"(\S+) deg"),
    (r"onset is (\S+) kt \(paper 50\)", HELD, "roll_yaw_onset_kt", 3, r"(\S+) kt"),
    (r"the 100 kt cycle psi (\S+), phi \S+ deg", HELD, "lco_100kt_deg", 3, r"psi (\S+),"),
    (r"the 100 kt cycle psi \S+, phi (\S+) deg", HELD, "lco_100kt_deg", 3, r"phi (\S+) deg"),
    (r"coherence at 91 kt is (\S+) \(paper", HELD, "coherence_phi_ycmd_lateral_pendulum_91kt", 3, r"(\S+) \("),
]


@pytest.mark.parametrize("readme_pattern, table, row, column, cell_pattern", REPORTED,
                         ids=[f"{r[2]}-{i}" for i, r in enumerate(REPORTED)])
def test_the_readme_quotes_the_paper_comparison_as_conex_jsb_report_generated_it(readme_pattern, table, row, column,
                                                                                  cell_pattern):
    quoted = re.search(readme_pattern, re.sub(r"\s+", " ", README))
    assert quoted, f"the README no longer says {readme_pattern!r}"
    cell = re.search(cell_pattern, _report_rows(table)[row][column])
    assert cell, (row, _report_rows(table)[row][column])
    assert within_last_digit(quoted[1], float(cell[1])), (readme_pattern, quoted[1], cell[1])


def test_the_readme_counts_the_targets_within_their_aims_as_the_report_does():
    quoted = re.search(r"(\d+) of (\d+) within their aims", re.sub(r"\s+", " ", README))
    rows = _report_rows(TARGETS)
    assert quoted and (int(quoted[1]), int(quoted[2])) == (sum(r[5] == "yes" for r in rows.values()), len(rows))
