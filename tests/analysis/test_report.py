"""`conex-jsb report`: the paper table and figures, written without disturbing other sections of the file."""

from conex_jsb.analysis.report import BEGIN, END, write_report
from conex_jsb.config import load_config


def test_report_writes_table_and_figures_and_keeps_other_sections(tmp_path, capsys):
    """Through the command line (``--json``: what it wrote; ``--no-progress``: no step messages), then again
    through the library with its progress told."""
    import json

    from conex_jsb.cli import main
    doc = tmp_path / "paper-comparison.md"
    doc.write_text("# Paper comparison\n\n## Controllers\n\nkept text\n")
    assert main(["report", "--quick", "--json", "--no-progress", "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    written = json.loads(out)["written"]
    assert written[0] == str(doc) and err == ""
    assert {p.name for p in (tmp_path / "figures").iterdir()} == {p.rpartition("/")[2] for p in written[1:]}
    text = doc.read_text()
    assert "kept text" in text and text.index(BEGIN) < text.index("## Controllers")
    table = text[text.index(BEGIN):text.index(END)]
    for quantity in ("rear-cable slack airspeed", "roll-yaw mode turns unstable", "roll-yaw coupled, 91 kt",
                     "lateral pendulum, 91 kt", "longitudinal pendulum, 91 kt", "cable stretching, 91 kt",
                     "LCO frequency", "LCO amplitude at 80 kt", "LCO amplitude at 100 kt", "hover lateral pendulum"):
        assert quantity in table, quantity
    for fig in ("fig06_trim", "fig08_lco", "fig13_phi_over_ycmd_91kt", "fig14_eigenvectors_91kt", "fig15_root_locus"):
        assert (tmp_path / "figures" / f"{fig}.png").stat().st_size > 10000
    steps = []
    again = write_report(load_config("conex-2k"), tmp_path, quick=True, progress=steps.append)
    assert doc.read_text().count(BEGIN) == 1 and "kept text" in doc.read_text()    # replaced, never duplicated
    assert [str(p) for p in again] == written and len(steps) >= 4


def test_report_writes_the_calibration_block_from_calibration_json(tmp_path):
    """With the shipped calibration result beside it, the report adds every target and held-out number before
    (reference presets) and after (defaults), the identifiability and, when the result has one, the front, and the
    LCO plot."""
    import json
    import shutil
    from conex_jsb.analysis.report import CAL_BEGIN, CAL_END, CALIBRATION_FILE
    from helpers import ROOT
    shutil.copy(ROOT / "docs" / CALIBRATION_FILE, tmp_path / CALIBRATION_FILE)
    cal = json.loads((tmp_path / CALIBRATION_FILE).read_text())
    write_report(load_config("conex-2k"), tmp_path, quick=True)
    text = (tmp_path / "paper-comparison.md").read_text()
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
    assert (tmp_path / "figures" / "calibration_lco.png").stat().st_size > 10000

