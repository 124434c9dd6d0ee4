"""What every ``conex-jsb`` subcommand promises a user, checked on the real command line (``conex-jsb``
processes, the real simulation): a bad choice or number is one line and exit 2 in every subcommand, the
ranges the messages state are the ranges accepted, ``--plot`` works bare, a run's sidecar is never
overwritten by another run without ``--force``, results folders follow one rule, and the long commands share
their options."""

from __future__ import annotations

import argparse
import subprocess

import pytest

from conex_jsb.cli import build_parser
from test_cli_failures import COMMAND, STUDY, conex, files, one_error_line


def conex_all(*argvs, cwd) -> list[subprocess.CompletedProcess]:
    """Independent ``conex-jsb`` commands run at once (each a real process), their results in order."""
    procs = [subprocess.Popen([*COMMAND, *argv], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for argv in argvs]
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        out.append(subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr))
    return out


def _leaves(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(command words, parser) of every leaf subcommand of ``parser``."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, child in subs[0].choices.items():
        yield from _leaves(child, prefix + (name,))


def _bad_argument(parser: argparse.ArgumentParser) -> tuple[list[str], str]:
    """Arguments ``parser`` refuses and a word its error names: an option with a choice it does not offer,
    else with a number that is not one, else (a subcommand with neither) its required arguments missing."""
    options = [a for a in parser._actions if a.option_strings and a.nargs != 0]
    for a in options:
        if a.choices:
            return [a.option_strings[-1], "no-such-choice"], a.option_strings[-1]
    for a in options:
        if a.type in (float, int):
            return [a.option_strings[-1], "not-a-number"], a.option_strings[-1]
    assert any(a.required for a in parser._actions), parser.prog
    return [], "required"


def test_a_bad_choice_or_number_is_one_line_and_exit_2_in_every_subcommand(tmp_path):
    cases = []
    for words, parser in _leaves(build_parser()):
        argv, word = _bad_argument(parser)
        cases.append((words, word, [*words, *argv]))
    assert len(cases) >= 15                       # every subcommand of the tour, the nested ones included
    for (words, option, _), r in zip(cases, conex_all(*(argv for _, _, argv in cases), cwd=tmp_path)):
        assert r.returncode == 2, (words, r.stderr)
        line = one_error_line(r, "error:", option)
        assert "usage:" not in r.stderr
        assert line.startswith("conex-jsb"), line
    assert files(tmp_path) == set()


@pytest.mark.parametrize("command, allowed", [(["tunnel"], "(0, "), (["fly"], "(0, 3600]"),
                                              (["sweep", "--open-loop", "--speeds", "60"], "(0, 3600]")])
def test_a_zero_duration_is_refused_by_a_range_that_excludes_zero(tmp_path, command, allowed):
    r = conex(*command, "--duration", "0", cwd=tmp_path)
    assert r.returncode == 2
    line = one_error_line(r, "--duration", "0.0", "allowed: " + allowed)
    assert "[0," not in line
    assert files(tmp_path) == set()


def test_the_shortest_tunnel_run_the_range_allows_runs(tmp_path):
    r = conex("tunnel", "--duration", "0.01", "--out", "run.csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert {"run.csv", "run.toml"} <= files(tmp_path)


@pytest.fixture(scope="module")
def swept_run(tmp_path_factory):
    """A tunnel run with the hook's frequency sweep: what ``freqresp`` reads."""
    folder = tmp_path_factory.mktemp("swept")
    r = conex("tunnel", "--input", "sweep", "--duration", "60", "--out", "run.csv", cwd=folder)
    assert r.returncode == 0, r.stderr
    return folder / "run.csv"


def test_a_bare_plot_writes_its_default_file_and_says_where(swept_run):
    folder = swept_run.parent
    cases = ((["freqresp", "run.csv", "--plot"], "run_freqresp.png"),
             (["trim", "--airspeeds", "60,80", "--plot"], "trim.png"), (["modes", "--plot"], "modes.png"))
    for (_, name), r in zip(cases, conex_all(*(argv for argv, _ in cases), cwd=folder)):
        assert r.returncode == 0, r.stderr
        assert (folder / name).stat().st_size > 0
        assert f"wrote {name}" in r.stdout, r.stdout


def test_a_plot_name_that_is_no_figure_is_one_line(swept_run):
    r = conex("freqresp", "--plot", "run.csv", "run.csv", cwd=swept_run.parent)
    assert r.returncode == 2
    one_error_line(r, "--plot run.csv", "not a figure name", ".png")


def test_freqresp_says_what_its_cost_means_and_keeps_model_and_data_phase_on_one_branch(swept_run):
    import json

    import numpy as np

    from conex_jsb.analysis.freqresp import CIFER_J_GOOD, CIFER_J_VERY_GOOD
    folder = swept_run.parent
    as_json, as_text = conex_all(["freqresp", "run.csv", "--json"], ["freqresp", "run.csv"], cwd=folder)
    doc, text = json.loads(as_json.stdout), as_text.stdout            # roll: its phase near 180 deg
    j = doc["cifer_cost_J"]
    word = "very good" if j <= CIFER_J_VERY_GOOD else "good" if j <= CIFER_J_GOOD else "poor"
    assert f"J = {j:.1f}" in text and f": {word} (" in text, text
    coherent = np.array(doc["coherence"]) >= 0.6
    gap = np.abs(np.array(doc["phase_deg"]) - np.array(doc["model_phase_deg"]))[coherent]
    assert np.median(gap) < 180.0                   # one branch: never 360 deg apart


def test_a_run_never_overwrites_another_runs_sidecar_without_force(tmp_path):
    assert conex("tunnel", "--duration", "1", "--out", "run.csv", cwd=tmp_path).returncode == 0
    sidecar = (tmp_path / "run.toml").read_text()
    r = conex("tunnel", "--duration", "1", "--airspeed", "60", "--out", "run.parquet", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--out run.parquet", "run.toml", "run.csv", "--force")
    assert (tmp_path / "run.toml").read_text() == sidecar and not (tmp_path / "run.parquet").exists()
    r = conex("tunnel", "--duration", "1", "--out", "run.csv", cwd=tmp_path)       # the same run again: its own
    assert r.returncode == 0, r.stderr
    r = conex("tunnel", "--duration", "1", "--airspeed", "60", "--out", "run.parquet", "--force", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "airspeed_kt = 60.0" in (tmp_path / "run.toml").read_text()


def test_a_file_option_of_a_long_command_fails_before_the_work_and_creates_no_folder(tmp_path):
    r = conex("calibrate", "--param", "aero.cd_x=1.05:2.6", "--targets", "t.toml", "--out", "no/fit.json",
              cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "--out", "'no'", "does not exist")
    assert files(tmp_path) == set()


@pytest.mark.parametrize("command", [["study", "study.toml", "--out"], ["report", "--quick", "--out"],
                                     ["validate", "run.csv", "--out"],
                                     ["design-ach", "--flight", "--plots"]])
def test_a_results_folder_is_created_only_inside_an_existing_folder(tmp_path, command):
    """A command whose option names a results folder creates that folder (the study test of test_cli_failures
    writes into a new ``res``), never its parents; a file option never creates one (test_cli_failures)."""
    (tmp_path / "study.toml").write_text(STUDY)
    (tmp_path / "run.csv").write_text("t_s,phi_deg\n0,0\n")
    r = conex(*command, "no/such", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, command[-1], "'no'", "does not exist")
    assert files(tmp_path) == {"study.toml", "run.csv"}


@pytest.fixture(scope="module")
def own_run(tmp_path_factory):
    """A noise-free tunnel run the model made itself: most of its channels never move."""
    folder = tmp_path_factory.mktemp("own")
    r = conex("tunnel", "--duration", "10", "--out", "run.csv", cwd=folder)
    assert r.returncode == 0, r.stderr
    return folder / "run.csv"


def test_validate_prints_its_verdict_and_a_table_and_nrms_means_something_on_still_channels(own_run):
    import json
    folder = own_run.parent
    r = conex("validate", "run.csv", "--effects", "rate_damping_yaw", "--json-file", "report.json", "--no-progress",
              cwd=folder)
    assert r.returncode == 0, r.stderr
    report = json.loads((folder / "report.json").read_text())
    lines = r.stdout.splitlines()
    assert lines[0] == report["verdict"]
    assert lines[1].split()[:3] == ["channel", "NRMS", "before"]
    rows = {ln.split()[0]: ln.split() for ln in lines[2:] if ln.split() and ln.split()[0] in report["baseline"]}
    assert set(rows) == set(report["baseline"])                 # every channel, one row each
    assert "wrote report.json" in r.stdout and r.stderr.strip() == ""    # --no-progress: no step messages
    for ch, err in report["baseline"].items():                 # the model replays its own noise-free run
        assert err["nrms"] is not None and err["nrms"] < 0.01, (ch, err)     # (was 2.8e5 on tau_fwd_g: std ~ 0)
        assert err["theil"] < 0.01, (ch, err)                             # (was 1.0 where both sit at 0)


def test_validate_json_is_the_report_on_stdout_before_or_after_the_run(own_run):
    """``--json`` is a flag as in every command: before the run's name it does not take the name for a file."""
    import json
    run_text = own_run.read_text()
    after, before = conex_all(["validate", "run.csv", "--effects", "rate_damping_yaw", "--json"],
                              ["validate", "--json", "run.csv", "--effects", "rate_damping_yaw"], cwd=own_run.parent)
    docs = []
    for r in (after, before):
        assert r.returncode == 0, r.stderr
        docs.append(json.loads(r.stdout))
        assert {"verdict", "baseline", "final", "effects_added"} <= set(docs[-1])
    assert docs[0]["verdict"] == docs[1]["verdict"] and docs[0]["baseline"].keys() == docs[1]["baseline"].keys()
    assert own_run.read_text() == run_text                     # the run is read, never taken for the report's file


LONG_COMMANDS = ("tunnel", "fly", "sweep", "study", "validate", "calibrate", "report")


def test_every_long_command_takes_no_progress_and_json():
    leaves = {" ".join(words): parser for words, parser in _leaves(build_parser())}
    for name in LONG_COMMANDS:
        options = {o for a in leaves[name]._actions for o in a.option_strings}
        assert {"--no-progress", "--json"} <= options, name


@pytest.mark.parametrize("command", [["tunnel", "--duration", "2"], ["fly", "--airspeed", "60", "--duration", "1"]])
def test_the_wrote_line_and_the_json_summary_list_every_file_written_with_the_mcap(tmp_path, command):
    import json
    r = conex(*command, "--out", "a.csv", "--mcap", "a.mcap", "--no-progress", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import re
    assert re.fullmatch(r"wrote a\.csv( \(\d+ samples\))?, a\.toml and a\.mcap", r.stdout.splitlines()[-1]), r.stdout
    r = conex(*command, "--out", "b.csv", "--mcap", "b.mcap", "--no-progress", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["written"] == ["b.csv", "b.toml", "b.mcap"]
    assert {"a.csv", "a.toml", "a.mcap", "b.csv", "b.toml", "b.mcap"} == files(tmp_path)


def test_a_sweeps_wrote_line_lists_its_per_speed_logs(tmp_path):
    r = conex("sweep", "--speeds", "60", "--duration", "1", "--open-loop", "--no-progress", "--out", "s.json",
              "--mcap", "s.mcap", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "wrote s.json, s.csv, s.png and s_60kt.mcap", r.stdout
    assert (tmp_path / "s_60kt.mcap").stat().st_size > 0


def test_modes_prints_a_header_with_units_and_flags_exactly_the_unstable_modes(tmp_path):
    import json
    as_json, as_text = conex_all(["modes", "--airspeed", "91", "--json"], ["modes", "--airspeed", "91"], cwd=tmp_path)
    doc, lines = json.loads(as_json.stdout), as_text.stdout.splitlines()
    assert "rad/s" in lines[0] and lines[1].split()[:5] == ["mode", "real_rad_s", "imag_rad_s", "zeta", "stability"]
    rows = lines[2:2 + len(doc["modes"])]
    for m, row in zip(doc["modes"], rows):
        assert row.startswith(m["name"]), (m["name"], row)
        assert ("UNSTABLE" in row) == (m["real_rad_s"] > 0), row
    unstable = [m["name"] for m in doc["modes"] if m["real_rad_s"] > 0]
    assert lines[-1] == ("every mode is stable" if not unstable
                         else "unstable (real part > 0: grows from any disturbance): " + ", ".join(unstable))


def test_trim_columns_carry_their_units_and_each_speed_names_its_unstable_modes(tmp_path):
    import json

    from conex_jsb.runfile import ALLOWED_UNITS
    text, as_json, modes = conex_all(["trim", "--airspeeds", "0,60"], ["trim", "--airspeeds", "0,60", "--json"],
                                     ["modes", "--airspeed", "60", "--json"], cwd=tmp_path)
    lines = text.stdout.splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.split()[0] == "airspeed_kt")
    header = lines[at].split(" unstable modes")[0].split()
    assert lines[at].endswith("unstable modes")
    assert all(name.rpartition("_")[2] in ALLOWED_UNITS for name in header), header
    doc, modes_60 = json.loads(as_json.stdout), json.loads(modes.stdout)["modes"]
    assert doc["trim"][1]["unstable_modes"] == [m["name"] for m in modes_60 if m["unstable"]]
    for rec, row in zip(doc["trim"], lines[at + 1:at + 3]):
        shown = row.split(None, 8)[8]
        assert shown == (", ".join(rec["unstable_modes"]).upper() or "-"), row


def test_lcos_default_window_on_a_controlled_run_starts_once_the_controller_has_settled(tmp_path):
    import json

    from conex_jsb.config import load_config
    settling_s = load_config("conex-2k").value("controllers.design.settling_s")
    r = conex("tunnel", "--duration", "60", "--perturb", "psi_deg=3", "--ach", "lagged-roll", "--ach-on", "30",
              "--out", "ach.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["lco"]["window_s"] == pytest.approx([30.0 + settling_s, 60.0])   # the summary's too
    r, wide = conex_all(["lco", "ach.csv", "--json"], ["lco", "ach.csv", "--window", "30", "--json"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    settled = json.loads(r.stdout)
    assert settled["window_s"] == pytest.approx([30.0 + settling_s, 60.0])
    assert "controllers.design.settling_s" in r.stderr           # says why the window is shorter
    across = json.loads(wide.stdout)
    # across the switch-on the open-loop cycle and its decay read as a 3.4 deg 'LCO'; settled, it is gone
    assert settled["amplitude_deg"]["psi"] < 0.1 * across["amplitude_deg"]["psi"]
    r = conex("tunnel", "--duration", "40", "--ach", "lagged-roll", "--ach-on", "30", "--out", "short.csv",
              cwd=tmp_path)
    r = conex("lco", "short.csv", cwd=tmp_path)
    assert r.returncode == 2
    one_error_line(r, "short.csv", "30 s", "settling_s", "--window")


@pytest.fixture(scope="module")
def short_sweep(tmp_path_factory):
    """The rows of a real short sweep at 60 kt, open loop (the perturbation swinging) and with the ACH on from
    the start (the swing damped out), read back from its JSON report."""
    import json

    from conex_jsb.host.sweep import SpeedResult
    folder = tmp_path_factory.mktemp("sweep")
    r = conex("sweep", "--speeds", "60", "--duration", "30", "--ach", "--ach-on", "0", "--both", "--no-progress",
              "--out", "s.json", cwd=folder)
    assert r.returncode == 0, r.stderr
    return [SpeedResult.from_row(row) for row in json.loads((folder / "s.json").read_text())["rows"]]


def test_the_sweep_figures_legends_sit_off_the_data_and_a_frequency_only_where_the_load_oscillates(short_sweep):
    import numpy as np

    from conex_jsb.config import load_config
    from conex_jsb.host.sweep import by_mode, figure, oscillates
    cfg = load_config("conex-2k")
    fig = figure(short_sweep, cfg)
    fig.canvas.draw()
    legends = 0
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is not None:
            legends += 1
            assert not leg.get_window_extent().overlaps(ax.get_window_extent()), ax.get_title()
    assert legends == 6                                          # one per panel
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if ax.get_ylabel() == "rad/s"]   # one per mode, in order
    modes = by_mode(short_sweep)
    assert len(lines) == len(modes) == 2
    resolution_deg = cfg.value("validation.instrument_resolution_angle_deg")
    drawn = [bool(np.isfinite(float(y))) for ln in lines for y in ln.get_ydata()]
    expected = [oscillates(r, resolution_deg, cfg.sim.tumble_yaw_deg) and bool(np.isfinite(r.lco_frequency_radps))
                for rs in modes.values() for r in rs]
    assert drawn == expected, [(r.mode, r.psi_amp_deg, r.lco_frequency_radps) for r in short_sweep]
    assert expected[0]                                           # the open loop swings: its frequency is drawn


def test_a_controlled_flights_lco_reads_its_configuration_from_the_flight_sidecar(tmp_path):
    """A flight's sidecar holds an [aircraft] table beside the configuration: the settled window is found."""
    import json

    from conex_jsb.config import load_config
    settling_s = load_config("conex-2k").value("controllers.design.settling_s")
    r = conex("fly", "--airspeed", "60", "--duration", "30", "--ach", "--ach-on", "2", "--out", "f.csv", "--json",
              cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["lco"]["window_s"][0] == pytest.approx(2.0 + settling_s)
    r = conex("lco", "f.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["window_s"][0] == pytest.approx(2.0 + settling_s)
