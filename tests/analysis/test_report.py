"""`conex-jsb report`: the paper table and figures, written without disturbing other sections of the file.

The report is written twice into one folder (module-scoped: each writing is most of the file's time): through
the command line, then again through the library with the shipped calibration result beside it, which replaces
the isolated-load block and adds the calibration block."""

import contextlib
import io
import json
import shutil

import pytest

from conex_jsb.analysis.report import BEGIN, CAL_BEGIN, CAL_END, CALIBRATION_FILE, END, write_report
from conex_jsb.config import load_config
from helpers import ROOT


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    """(folder, the CLI's stdout and stderr, the document and the figures after it, what the second writing
    returned and told)."""
    from conex_jsb.cli import main
    folder = tmp_path_factory.mktemp("report")
    doc = folder / "paper-comparison.md"
    doc.write_text("# Paper comparison\n\n## Controllers\n\nkept text\n")
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        assert main(["report", "--quick", "--json", "--no-progress", "--out", str(folder)]) == 0
    first_text, first_figures = doc.read_text(), {p.name for p in (folder / "figures").iterdir()}
    shutil.copy(ROOT / "docs" / CALIBRATION_FILE, folder / CALIBRATION_FILE)
    steps = []
    again = write_report(load_config("conex-2k"), folder, quick=True, progress=steps.append)
    return folder, out.getvalue(), err.getvalue(), first_text, first_figures, again, steps


def test_report_writes_table_and_figures_and_keeps_other_sections(reported):
    """Through the command line (``--json``: what it wrote; ``--no-progress``: no step messages), then again
    through the library with its progress told."""
    folder, out, err, text, figures, again, steps = reported
    doc = folder / "paper-comparison.md"
    written = json.loads(out)["written"]
    assert written[0] == str(doc) and err == ""
    assert figures == {p.rpartition("/")[2] for p in written[1:]}
    assert "kept text" in text and text.index(BEGIN) < text.index("## Controllers")
    table = text[text.index(BEGIN):text.index(END)]
    for quantity in ("rear-cable slack airspeed", "roll-yaw mode turns unstable", "roll-yaw coupled, 91 kt",
                     "lateral pendulum, 91 kt", "longitudinal pendulum, 91 kt", "cable stretching, 91 kt",
                     "LCO frequency", "LCO amplitude at 80 kt", "LCO amplitude at 100 kt", "hover lateral pendulum"):
        assert quantity in table, quantity
    for fig in ("fig06_trim", "fig08_lco", "fig13_phi_over_ycmd_91kt", "fig14_eigenvectors_91kt", "fig15_root_locus"):
        assert (folder / "figures" / f"{fig}.png").stat().st_size > 10000
    assert doc.read_text().count(BEGIN) == 1 and "kept text" in doc.read_text()    # replaced, never duplicated
    # the same files again, the calibration block's figure after them
    assert [str(p) for p in again] == [*written, str(folder / "figures" / "calibration_lco.png")]
    assert len(steps) >= 4


def test_report_writes_the_calibration_block_from_calibration_json(reported):
    """With the shipped calibration result beside it, the report adds every target and held-out number before
    (reference presets) and after (defaults), the identifiability and, when the result has one, the front, and the
    LCO plot."""
    folder = reported[0]
    cal = json.loads((folder / CALIBRATION_FILE).read_text())
    text = (folder / "paper-comparison.md").read_text()
    block = text[text.index(CAL_BEGIN):text.index(CAL_END)]
    assert text.index(END) < text.index(CAL_BEGIN)
    for row in cal["targets"]:
        assert f"| {row['target']} |" in block, row["target"]
    for name in cal["held_out"]:
        assert f"| {name} |" in block, name
    for key in cal["parameters"]:
        assert f"`{key}`" in block, key
    assert ("Which targets pull against the roll-yaw growth" in block) == bool(cal.get("front"))
    assert "nan" not in block.lower()
    # eq. (5) as printed (docs/model.md's comparison option) in its own column of both tables, every row measured
    targets_table = block[block.index("### Targets (fitted)"):block.index("### Held-out checks")]
    held_table = block[block.index("### Held-out checks"):block.index("![LCO against airspeed]")]
    assert targets_table.count("eq. (5) as printed (after)") == held_table.count("eq. (5) as printed (after)") == 1
    for row in cal["targets"]:
        line = next(x for x in targets_table.splitlines() if x.startswith(f"| {row['target']} |"))
        assert line.count("|") == 8, line
    for name in cal["held_out"]:
        line = next(x for x in held_table.splitlines() if x.startswith(f"| {name} |"))
        assert line.endswith("(within) |") or line.endswith("(**miss**) |"), line
    assert (folder / "figures" / "calibration_lco.png").stat().st_size > 10000

