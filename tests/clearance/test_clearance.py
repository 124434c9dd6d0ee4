"""The clearance: deterministic envelopes equal the sweep's first exceedance, a closed-form exceedance
probability inside its interval, a validation report's covariance carried into the samples, identical rows in
this process and on Dask, a SIGKILLed clearance resumed without losing or redoing a finished run, and bad
clearance files refused in one line naming the key (exit 2)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from conex_jsb.cli import main
from conex_jsb.clearance.outputs import write_outputs
from conex_jsb.clearance.run import run_clearance
from conex_jsb.clearance.spec import ClearanceError, load_clearance
from conex_jsb.study.envelope import stable_speed_table
from conex_jsb.study.runner import run_study
from conex_jsb.study.spec import load_study
from conex_jsb.units import ft_to_in

ROOT = Path(__file__).resolve().parents[2]
VOLATILE = ["elapsed_s"]

SWEEP_RUN = """
duration_s = 12
perturb = { psi_deg = 2 }
"""
SPEEDS = [40, 70, 100, 130, 160]
LIMIT_DEG = 5.0


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _deterministic(tmp_path: Path, name: str, extra: str = "") -> Path:
    """A clearance with no uncertain input: the sweep's runs, its speeds, an LCO limit."""
    return _write(tmp_path, name, f"""
[clearance]
name = "deterministic"
airspeeds_kt = {SPEEDS}
{extra}[run]
{SWEEP_RUN}
[metrics]
window_s = 5
[criteria.lco_amplitude_deg]
limit = {LIMIT_DEG}
unit = "deg"
provenance = "estimate: the test's limit"
""")


def test_no_uncertainty_gives_the_sweeps_first_exceedance(tmp_path):
    spec = _deterministic(tmp_path, "det.toml")
    study = _write(tmp_path, "sweep.toml", f"""
        [study]
        name = "sweep"
        [run]
        {SWEEP_RUN}
        [grid]
        "run.airspeed_kt" = {SPEEDS}
        [metrics]
        keep = ["lco_amplitude_deg"]
        window_s = 5
        """)
    run_study(load_study(study), tmp_path / "sweep", workers=0, progress=False)
    sweep = pd.read_parquet(tmp_path / "sweep" / "results.parquet")
    stable_to = float(stable_speed_table(sweep, LIMIT_DEG)["stable_to_kt"].iloc[0])
    exceeds = (sweep["status"] != "ok") | (sweep["lco_amplitude_deg"] >= LIMIT_DEG)
    assert exceeds.any() and not exceeds.all()       # the setup has a boundary inside the tested speeds

    cl = load_clearance(spec)
    summary = run_clearance(cl, tmp_path / "cl", workers=0, progress=False)
    (b,) = summary.envelope.boundary
    assert b["cleared_kt"] == stable_to or (np.isnan(b["cleared_kt"]) and np.isnan(stable_to))
    pts = summary.envelope.points.sort_values("run.airspeed_kt")
    assert list(pts["n"]) == [1] * len(SPEEDS)     # one run decides a deterministic point
    np.testing.assert_array_equal(pts["p"].to_numpy(), exceeds.to_numpy(float))
    np.testing.assert_array_equal(pts["high"].to_numpy(), pts["low"].to_numpy())
    runs = pd.read_parquet(tmp_path / "cl" / "results.parquet")
    np.testing.assert_allclose(runs["lco_amplitude_deg"], sweep["lco_amplitude_deg"], rtol=1e-12)
    files = write_outputs(cl, summary)
    md = (tmp_path / "cl" / "clearance.md").read_text()
    doc = json.loads((tmp_path / "cl" / "clearance.json").read_text())
    if np.isnan(stable_to):
        assert md.splitlines()[0].startswith("This container, on this sling, may not be flown open loop")
        assert doc["cleared_kt"] == {"open-loop": None}
    else:
        assert md.splitlines()[0] == (f"This container, on this sling, may be flown to {stable_to:g} kt open loop, "
                                      f"at 95 % confidence.")
        assert doc["cleared_kt"] == {"open-loop": stable_to}
    assert all(f.exists() for f in files)
    _check_html(tmp_path / "cl", md)


def _check_html(out, md: str) -> None:
    """clearance.html is the Markdown report as one page: the sentence to sign first, every table, the figure
    embedded byte for byte."""
    import base64
    from html.parser import HTMLParser

    class Page(HTMLParser):
        def __init__(self):
            super().__init__()
            self.first_p, self.tables, self.imgs, self._in_p = None, 0, [], False

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            self.tables += tag == "table"
            if tag == "img":
                self.imgs.append(a["src"])
            if tag == "p" and self.first_p is None:
                self._in_p, self.first_p = True, ""

        def handle_endtag(self, tag):
            self._in_p = self._in_p and tag != "p"

        def handle_data(self, data):
            if self._in_p:
                self.first_p += data

    page = Page()
    page.feed((out / "clearance.html").read_text(encoding="utf-8"))
    assert page.first_p == md.splitlines()[0]
    assert page.tables == sum(1 for a, b in zip(md.splitlines(), md.splitlines()[1:])
                              if a.startswith("|") and b.startswith("| ---"))
    (src,) = page.imgs
    assert src.startswith("data:image/png;base64,")
    assert base64.b64decode(src.split(",", 1)[1]) == (out / "clearance.png").read_bytes()


def test_exceedance_probability_in_closed_form_lies_in_its_interval(tmp_path):
    """An airspeed indication error e ~ N(0, sigma): the load flies at v + e, and its rear cables are slack
    in the static equilibrium (a short run from rest there) exactly when v + e is above the static slack speed
    v0, so P(slack at v) = Phi((v - v0) / sigma)."""
    from conex_jsb.analysis.trim import slack_airspeed_kt
    from conex_jsb.config import load_config
    v0 = slack_airspeed_kt(load_config("conex-2k"))
    sigma = 4.0
    speeds = [round(v0 + d, 3) for d in (-6.0, -2.0, 0.5, 2.0, 6.0)]
    spec = _write(tmp_path, "slack.toml", f"""
        [clearance]
        name = "slack"
        airspeeds_kt = {speeds}
        samples_min = 32
        samples_max = 32
        batch_size = 32
        seed = 5
        [run]
        duration_s = 1
        [metrics]
        window_s = 1
        [criteria.rear_slack_fraction]
        limit = 0.0
        unit = "1"
        provenance = "choice: any slack"
        [uncertain."run.airspeed_error_kt"]
        dist = "normal"
        mean = 0.0
        std = {sigma}
        provenance = "estimate: the test's indication error"
        """)
    summary = run_clearance(load_clearance(spec), tmp_path / "out", workers=0, progress=False)
    pts = summary.envelope.points.sort_values("run.airspeed_kt")
    truth = norm.cdf((pts["run.airspeed_kt"].to_numpy() - v0) / sigma)
    assert (pts["n"] == 32).all()
    assert np.all(pts["low"].to_numpy() <= truth) and np.all(truth <= pts["high"].to_numpy()), (
        list(zip(pts["p"], truth)))
    assert not summary.envelope.failures or all(f["status"] == "no_equilibrium" for f in summary.envelope.failures)
    # each sample's own cleared airspeed falls as its indication error rises: the one input ranks first, negative
    (b,) = summary.envelope.boundary
    (sens,) = b["sensitivity"]
    assert sens["input"] == "run.airspeed_error_kt" and sens["spearman"] < -0.9 and sens["moves_cleared_kt"] < 0
    assert b["binding"]["input"] == "run.airspeed_error_kt"


def test_runs_that_do_not_finish_are_exceedances_and_listed(tmp_path, capsys):
    spec = _write(tmp_path, "diverge.toml", """
        [clearance]
        name = "diverging"
        airspeeds_kt = [60, 90]
        [base]
        "sim.max_rate_radps" = 0.02          # trips the divergence guard at once
        [run]
        duration_s = 4
        perturb = { psi_deg = 2 }
        [criteria.lco_amplitude_deg]
        limit = 90
        unit = "deg"
        provenance = "choice: nothing an oscillation could exceed"
        """)
    assert main(["clearance", str(spec), "--out", str(tmp_path / "out"), "--workers", "0", "--no-progress",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["command"] == "clearance" and doc["failed_runs"] == 2 and doc["cleared_kt"] == {"open-loop": None}
    assert all(Path(f).exists() for f in doc["files"])
    full = json.loads((tmp_path / "out" / "clearance.json").read_text())
    assert [f["status"] for f in full["failed_runs"]] == ["diverged", "diverged"]
    assert [p["decision"] for p in full["points"]] == ["refused", "refused"] and [p["p"] for p in full["points"]] == [1, 1]
    (b,) = full["boundary"]
    assert b["cleared_kt"] is None and b["binding"]["criterion"] == "run_failed"
    md = (tmp_path / "out" / "clearance.md").read_text()
    assert md.startswith("This container, on this sling, may not be flown open loop at any tested airspeed")
    assert md.count("| diverged |") == 2


def _report(tmp_path: Path, rho: float, load: str = "conex-2k") -> Path:
    """A validation report's effects (the fields conex_jsb.validation.report.build_report writes) and their
    joint covariance (report._covariance, the report's own code)."""
    from conex_jsb.validation.report import _covariance, write_json
    sd = {"cg_offset": 0.1, "rear_hook_height": 0.2}
    par = {"cg_offset": "cg_offset_down_ft", "rear_hook_height": "rear_hook_raise_offset_ft"}
    value = {"cg_offset": 0.3, "rear_hook_height": -0.4}
    added = [{"name": n, "place": "model", "parameters": {par[n]: {"value": value[n], "std": sd[n],
                                                                   "ci95": [value[n] - 1.96 * sd[n], value[n] + 1.96 * sd[n]]}},
              "correlation": {o: rho for o in sd if o != n}} for n in sd]
    from conex_jsb.config import load_config
    cfg = load_config("conex-2k")
    rep = {"run": "flight-test.csv",
           "declared": {"load": load, "cable_model": list(cfg.cable.model), "aero_model": cfg.aero.model},
           "effects_added": added, "covariance": _covariance(added)}
    return write_json(rep, tmp_path / f"report-{load}-{rho}.json")


def _report_spec(tmp_path: Path, how: str, report: Path) -> Path:
    return _write(tmp_path, f"rep-{how}.toml", f"""
        [clearance]
        name = "report"
        airspeeds_kt = [80]
        report = "{report.name}"
        report_uncertainty = "{how}"
        samples_min = 256
        samples_max = 256
        seed = 9
        [criteria.lco_amplitude_deg]
        limit = 2
        unit = "deg"
        provenance = "estimate: the test's limit"
        [uncertain."run.airspeed_error_kt"]
        dist = "uniform"
        low = -2
        high = 2
        provenance = "estimate: the test's indication error (the file's own input, before the report's)"
        """)


def test_a_reports_covariance_is_carried(tmp_path):
    from conex_jsb.config import load_config
    cfg = load_config("conex-2k")
    rep = _report(tmp_path, 0.8)
    corr = load_clearance(_report_spec(tmp_path, "correlated", rep))
    ind = load_clearance(_report_spec(tmp_path, "independent", rep))
    for cl, rho in ((corr, 0.8), (ind, 0.0)):
        assert [q.key for q in cl.uncertain] == ["run.airspeed_error_kt", "cg_offset.cg_offset_down_ft",
                                                 "rear_hook_height.rear_hook_raise_offset_ft"]
        x = cl.samples[:, 1:].astype(float)
        np.testing.assert_allclose(x.std(axis=0), [0.1, 0.2], rtol=0.05)
        assert abs(np.corrcoef(x.T)[0, 1] - rho) < 0.05
        assert abs(np.corrcoef(x[:, 0], cl.samples[:, 0].astype(float))[0, 1]) < 0.1
        np.testing.assert_allclose(x.mean(axis=0), [0.3, -0.4], atol=0.01)
        # the configuration a run flies: the effects' overrides at its sample's values
        cases = cl.study.cases()
        for case in (cases[0], cases[7], cases[200]):
            j = case.case_id % cl.study.samples
            run_cfg = cl.study.case_config(case)
            assert run_cfg.load.cg_below_centre_ft - cfg.load.cg_below_centre_ft == pytest.approx(x[j, 0], abs=1e-12)
            assert run_cfg.rig.rear_hook_raise_in - cfg.rig.rear_hook_raise_in == pytest.approx(ft_to_in(x[j, 1]), abs=1e-9)
            assert cl.study.case_run(case)["airspeed_error_kt"] == cl.samples[j, 0]
    # the spread of what depends on both: var(a/sa + b/sb) = 2 (1 + rho)
    spread = {n: np.var(c.samples[:, 1].astype(float) / 0.1 + c.samples[:, 2].astype(float) / 0.2)
              for n, c in (("corr", corr), ("ind", ind))}
    assert spread["corr"] == pytest.approx(3.6, rel=0.1) and spread["ind"] == pytest.approx(2.0, rel=0.1)


SMALL = """
    [clearance]
    name = "small"
    airspeeds_kt = [80, 120]
    control = ["open-loop", "ach"]
    samples_min = 4
    samples_max = 8
    batch_size = {batch}
    seed = 3
    [base]
    "controllers.ach_lagged_roll.on_s" = 0.0
    [run]
    duration_s = 6
    perturb = {{ psi_deg = 2 }}
    [metrics]
    window_s = 3
    [criteria.lco_amplitude_deg]
    limit = 3.0
    unit = "deg"
    provenance = "estimate: the test's limit"
    [criteria.peak_hook_travel_ft]
    limit = 2.5
    unit = "ft"
    provenance = "estimate: the test's hook travel"
    [uncertain."aero.cd_y"]
    dist = "uniform"
    low = 0.9
    high = 1.3
    provenance = "estimate: the test's range"
    """


def _plain(doc) -> str:
    """A document as JSON text (NaN as null), so that equal documents compare equal."""
    from conex_jsb.outfile import json_safe
    return json.dumps(json_safe(doc), sort_keys=True)


@pytest.fixture(scope="module")
def small_inproc(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    cl = load_clearance(_write(d, "small.toml", SMALL.format(batch=4)))
    summary = run_clearance(cl, d / "out", workers=0, progress=False)
    return cl, summary, pd.read_parquet(d / "out" / "results.parquet").drop(columns=VOLATILE)


def test_dask_gives_the_rows_of_this_process(small_inproc, tmp_path):
    from distributed import Client, LocalCluster
    cl, summary, rows = small_inproc
    assert set(rows["run.control"]) == {"open-loop", "ach"} and (rows["status"] == "ok").any()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        dask = run_clearance(cl, tmp_path, scheduler=client, progress=False)
    assert "Dask cluster" in dask.where and dask.n_run == summary.n_run
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "results.parquet").drop(columns=VOLATILE), rows)
    assert _plain(dask.envelope.boundary) == _plain(summary.envelope.boundary)


def test_sigkill_then_resume_loses_no_finished_run(small_inproc, tmp_path):
    _, summary, rows = small_inproc
    spec = _write(tmp_path, "small.toml", SMALL.format(batch=1))     # one run per stored part
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "conex_jsb.cli", "clearance", str(spec), "--out", str(out), "--workers", "0",
           "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len(list((out / "parts").glob("part-*.parquet"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the clearance finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = len(pd.read_parquet(out / "parts"))
    assert 3 <= finished < len(rows)
    again = run_clearance(load_clearance(spec), out, workers=0, progress=False)
    assert again.n_resumed == finished and again.n_run == len(rows) - finished
    resumed = pd.read_parquet(out / "results.parquet").drop(columns=VOLATILE)
    pd.testing.assert_frame_equal(resumed, rows, check_exact=False, rtol=1e-9)
    assert _plain(again.envelope.boundary) == _plain(summary.envelope.boundary)


BAD = {
    "an unknown criterion": ("[criteria.lco_amplitud_deg]\nlimit = 2\nunit = \"deg\"\nprovenance = \"estimate: x\"\n",
                             "criteria.lco_amplitud_deg"),
    "a limit without its unit": ("[criteria.lco_amplitude_deg]\nlimit = 2\nprovenance = \"estimate: x\"\n",
                                 "criteria.lco_amplitude_deg.unit"),
    "a unit of another quantity": ("[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"ft\"\nprovenance = \"estimate: x\"\n",
                                   "criteria.lco_amplitude_deg.unit"),
    "a limit without provenance": ("[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"deg\"\n",
                                   "criteria.lco_amplitude_deg.provenance"),
    "a distribution outside the parameter's bounds": (
        "[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"deg\"\nprovenance = \"estimate: x\"\n"
        "[uncertain.\"aero.cd_y\"]\ndist = \"uniform\"\nlow = 0.5\nhigh = 1.2\nprovenance = \"estimate: x\"\n",
        "uncertain.aero.cd_y.low"),
    "an untruncated normal on a bounded key": (
        "[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"deg\"\nprovenance = \"estimate: x\"\n"
        "[uncertain.\"load.weight_lb\"]\ndist = \"normal\"\nmean = 500\nstd = 100\nprovenance = \"estimate: x\"\n",
        "uncertain.load.weight_lb.low"),
    "a distribution without provenance": (
        "[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"deg\"\nprovenance = \"estimate: x\"\n"
        "[uncertain.\"aero.cd_y\"]\ndist = \"uniform\"\nlow = 0.9\nhigh = 1.2\n",
        "uncertain.aero.cd_y.provenance"),
    "a report of another load": ("report = \"REPORT\"\n[criteria.lco_amplitude_deg]\nlimit = 2\nunit = \"deg\"\n"
                                 "provenance = \"estimate: x\"\n", "clearance.report"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_clearance_file_is_one_line_naming_the_key(case, tmp_path, capsys):
    body, key = BAD[case]
    head = "[clearance]\nairspeeds_kt = [80]\n"
    if "REPORT" in body:
        head += body.split("\n", 1)[0].replace("REPORT", _report(tmp_path, 0.5, "conex-4k").name) + "\n"
        body = body.split("\n", 1)[1]
    p = tmp_path / "bad.toml"
    p.write_text(head + body)
    with pytest.raises(ClearanceError, match=key.replace(".", r"\.")):
        load_clearance(p)
    assert main(["clearance", str(p), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"'{key}'" in err and err.startswith("conex-jsb clearance: error:"), err


def test_a_flight_clearance_flies_the_host_with_the_ach_in_the_loop(tmp_path):
    spec = _write(tmp_path, "flight.toml", """
        [clearance]
        name = "flight"
        mode = "flight"
        airspeeds_kt = [60]
        control = ["open-loop", "ach"]
        [base]
        "controllers.ach_lagged_roll.on_s" = 0.0
        [run]
        duration_s = 2
        perturb = { psi_deg = 3 }
        [metrics]
        window_s = 1
        [criteria.peak_hook_travel_ft]
        limit = 2.5
        unit = "ft"
        provenance = "estimate: the test's hook travel"
        """)
    summary = run_clearance(load_clearance(spec), tmp_path / "out", workers=0, progress=False)
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet").set_index("run.control")
    assert (rows["status"] == "ok").all(), rows["error"].tolist()
    assert rows.loc["open-loop", "peak_hook_travel_ft"] == 0.0 < rows.loc["ach", "peak_hook_travel_ft"]
    assert [b["run.control"] for b in summary.envelope.boundary] == ["open-loop", "ach"]


def test_a_second_axis_is_cleared_at_each_value_and_signed_at_the_lowest(tmp_path):
    spec = _deterministic(tmp_path, "axis.toml", '[axis]\nkey = "load.weight_lb"\nvalues = [2000, 4000]\n')
    cl = load_clearance(spec)
    summary = run_clearance(cl, tmp_path / "out", workers=0, progress=False)
    by_weight = {b["load.weight_lb"]: b["cleared_kt"] for b in summary.envelope.boundary}
    rows = pd.read_parquet(tmp_path / "out" / "results.parquet")
    for w, v in by_weight.items():
        g = rows[rows["load.weight_lb"] == w].sort_values("run.airspeed_kt")
        want = stable_speed_table(g, LIMIT_DEG)["stable_to_kt"].iloc[0]
        assert v == want or (np.isnan(v) and np.isnan(want))
        assert g["weight_lb"].eq(w).all() and len(g) == len(SPEEDS)
    write_outputs(cl, summary)
    first = (tmp_path / "out" / "clearance.md").read_text().splitlines()[0]
    if any(np.isnan(v) for v in by_weight.values()):
        at = ", ".join(f"{w:g}" for w, v in by_weight.items() if np.isnan(v))
        assert first == (f"This container, on this sling, may not be flown open loop at any tested airspeed (the "
                         f"slowest tested: {SPEEDS[0]} kt) at load.weight_lb {at}, at 95 % confidence.")
    else:
        assert first == (f"This container, on this sling, may be flown to {min(by_weight.values()):g} kt open loop "
                         f"at every load.weight_lb from 2000 to 4000, at 95 % confidence.")
    assert (tmp_path / "out" / "clearance.png").stat().st_size > 10_000


@pytest.mark.parametrize("sampling", ["sobol", "lhs"])
def test_sampling_is_seeded_and_stratified(tmp_path, sampling):
    def samples(seed):
        text = SMALL.format(batch=4).replace("seed = 3", f"seed = {seed}").replace(
            "samples_max = 8", f'samples_max = 64\nsampling = "{sampling}"')
        return load_clearance(_write(tmp_path, f"s{seed}.toml", text)).samples[:, 0].astype(float)
    a, b, c = samples(1), samples(1), samples(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # uniform on [0.9, 1.3]: each of the 64 equal strata holds one sample (both designs stratify one input)
    strata = np.floor((a - 0.9) / 0.4 * 64).astype(int)
    assert sorted(strata) == list(range(64))


def test_the_shipped_examples_are_valid_clearances():
    cl = load_clearance(ROOT / "examples" / "clearance" / "conex2k_tunnel.toml")
    assert cl.control == ["open-loop", "ach"] and len(cl.criteria) == 4 and len(cl.uncertain) == 2
    assert cl.study.samples == cl.samples_max == 128 and cl.samples.shape == (128, 2)
    fl = load_clearance(ROOT / "examples" / "clearance" / "conex2k_flight_300.toml")
    assert fl.mode == fl.study.kind == "flight" and fl.study.n_cases() == 300
