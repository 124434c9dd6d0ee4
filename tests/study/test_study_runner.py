"""The runner: in-process, on a local process pool and on a real dask.distributed LocalCluster (worker
processes), with identical results; failures recorded, not fatal; Parquet written per task and resumable."""

import textwrap

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from conex_jsb.study.kinds import run_tunnel_one_by_one
from conex_jsb.study.runner import run_study
from conex_jsb.study.spec import StudyError, load_study

STUDY = """
[study]
name = "runner-test"
kind = "tunnel"
seed = 11
samples = 2
batch_size = 3
[run]
duration_s = 12
airspeed_kt = 78
perturb = { psi_deg = 2 }
[grid]
"run.airspeed_kt" = [60, 100]
"sim.max_rate_radps" = [60.0, 0.02]        # the second trips the divergence guard
"run.sample_rate_hz" = [20.0, 30.0]        # 30 Hz is no whole fraction of 100 Hz: a bad combination
[random]
"load.weight_lb" = { dist = "uniform", low = 2000, high = 4500 }
[metrics]
keep = ["lco_amplitude_deg", "lco_psi_deg", "lco_phi_deg", "min_rear_tension_lb", "min_tension_lb", "peak_hook_force_g"]
window_s = 5
"""
N = 2 * 2 * 2 * 2
VOLATILE = ["elapsed_s"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    p = tmp_path_factory.mktemp("study") / "study.toml"
    p.write_text(textwrap.dedent(STUDY))
    return load_study(p)


@pytest.fixture(scope="module")
def inproc(study, tmp_path_factory):
    out = tmp_path_factory.mktemp("inproc")
    summary = run_study(study, out, workers=0, progress=False)
    return out, summary


def _frame(out):
    return pd.read_parquet(out / "results.parquet").drop(columns=VOLATILE)


def test_failures_are_recorded_not_fatal(study, inproc):
    out, summary = inproc
    df = pd.read_parquet(out / "results.parquet")
    assert summary.n_cases == N and summary.n_run == N and len(df) == N
    assert list(df["case_id"]) == list(range(N))
    bad_rate = df["run.sample_rate_hz"] == 30.0
    assert (df.loc[bad_rate, "status"] == "error").all()
    assert df.loc[bad_rate, "error"].str.contains("sample_rate_hz").all()
    tripped = ~bad_rate & (df["sim.max_rate_radps"] == 0.02)
    assert (df.loc[tripped, "status"] == "diverged").all() and df.loc[tripped, "t_fail_s"].gt(0).all()
    good = ~bad_rate & ~tripped
    assert (df.loc[good, "status"] == "ok").all() and good.sum() == 4
    assert df.loc[good, "lco_amplitude_deg"].gt(0).all()
    assert df.loc[~good, "lco_amplitude_deg"].isna().all()
    assert summary.n_failed == N - 4
    # the effective values are recorded whether swept or not
    np.testing.assert_allclose(df["weight_lb"], df["load.weight_lb"])
    assert (df["cable_length_ft"].dropna() == 16.0).all()


def test_metrics_match_the_one_by_one_path(study, inproc):
    out, _ = inproc
    df = pd.read_parquet(out / "results.parquet").set_index("case_id")
    for case in study.cases():
        if df.loc[case.case_id, "status"] != "ok":
            continue
        ref = run_tunnel_one_by_one(study, case)
        for m in study.metric_names():
            assert df.loc[case.case_id, m] == pytest.approx(ref[m], rel=1e-6, abs=1e-6), m


def test_parts_are_real_parquet_one_per_task(study, inproc):
    out, _ = inproc
    parts = sorted((out / "parts").glob("part-*.parquet"))
    assert len(parts) == -(-N // study.batch_size)
    t = pq.read_table(parts[0])
    assert t.schema.metadata[b"fingerprint"].decode() == study.fingerprint()
    assert set(study.metric_names()) <= set(t.column_names)
    assert len(pd.read_parquet(out / "parts")) == N  # the directory is a dataset too
    assert not list(out.rglob("*.tmp"))


def test_resume_loses_nothing_and_reruns_nothing(study, inproc, tmp_path):
    seen = []

    def interrupt(rows):
        seen.append(len(rows))
        if len(seen) == 2:
            raise KeyboardInterrupt  # the user pressed ^C after two tasks

    with pytest.raises(KeyboardInterrupt):
        run_study(study, tmp_path, workers=0, progress=False, on_rows=interrupt)
    assert len(pd.read_parquet(tmp_path / "parts")) == 2 * study.batch_size
    again = run_study(study, tmp_path, workers=0, progress=False)
    assert again.n_resumed == 2 * study.batch_size and again.n_run == N - 2 * study.batch_size
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(inproc[0]))
    nothing = run_study(study, tmp_path, workers=0, progress=False)
    assert nothing.n_run == 0 and nothing.n_failed == N - 4
    retried = run_study(study, tmp_path, workers=0, progress=False, retry_failed=True)
    assert retried.n_run == N - 4
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(inproc[0]))


def test_another_study_in_the_same_out_is_refused(study, inproc, tmp_path):
    other = load_study_text(tmp_path, STUDY.replace("seed = 11", "seed = 12"))
    with pytest.raises(StudyError, match="another study"):
        run_study(other, inproc[0], workers=0, progress=False)


def load_study_text(tmp_path, text):
    p = tmp_path / "other.toml"
    p.write_text(textwrap.dedent(text))
    return load_study(p)


def test_local_pool_gives_identical_results(study, inproc, tmp_path):
    summary = run_study(study, tmp_path, workers=2, progress=False)
    assert "2 local worker processes" in summary.where
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(inproc[0]))


def test_dask_local_cluster_gives_identical_results(study, inproc, tmp_path):
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster:
        pids = {w.pid for w in cluster.workers.values()}
        assert len(pids) == 2 and all(pids)  # separate worker processes
        summary = run_study(study, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert "Dask cluster" in summary.where and "2 workers" in summary.where
    assert summary.n_run == N
    pd.testing.assert_frame_equal(_frame(tmp_path), _frame(inproc[0]))
