"""McapSink: written incrementally, read back with the mcap library, Foxglove
schemas validated, SIGKILL mid-run, recovery of truncated files, CSV export."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import tomllib

import jsonschema
import pytest
from mcap.reader import make_reader

from conex_jsb.control.ach import COMMAND as ACH_COMMAND
from conex_jsb.control.cable_length import COMMAND as CLC_LENGTH
from conex_jsb.telemetry.mcap.export import export
from conex_jsb.telemetry.mcap.reader import McapLogError, TruncatedLogError, load_log, open_log, recover
from conex_jsb.telemetry.mcap.writer import McapSink
from conex_jsb.telemetry.sink import LOAD_COLUMNS

from telemetry_synth import synthetic_run

META = {"box": {"length_ft": 8.0, "width_ft": 6.0, "height_ft": 6.0}, "load": {"weight_lb": 2000.0},
        "rig": {"hook_separation_in": 160.0, "rear_hook_raise_in": 26.0, "cable_length_ft": 16.0},
        "load_name": "conex-2k"}


def write_log(path, samples, meta=META, events=()):
    sink = McapSink(path)
    sink.open(meta)
    for s in samples:
        sink.write(s)
    for e in events:
        sink.event(*e)
    sink.close()
    return sink


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    samples = synthetic_run(3.0, ach_on_after_s=1.0, rear_slack_after_s=2.0, aircraft=True)
    write_log(path, samples, events=[(2.5, "divergence", "guard tripped (test)")])
    return path, samples


def test_the_mcap_reader_reads_every_channel(log):
    path, samples = log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        for t in ("/conex/run_config", "/conex/load_state", "/conex/hook_forces", "/conex/cable_tensions",
                  "/conex/controllers", "/conex/aircraft", "/conex/events", "/tf", "/scene"):
            assert t in topics, t
        schemas = {s.id: s for s in summary.schemas.values()}
        assert schemas[topics["/tf"].schema_id].name == "foxglove.FrameTransform"
        assert schemas[topics["/scene"].schema_id].name == "foxglove.SceneUpdate"
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        assert all(ch.message_encoding == "json" for ch in topics.values())
        counts = summary.statistics.channel_message_counts
        assert counts[topics["/conex/load_state"].id] == len(samples)
        assert counts[topics["/conex/run_config"].id] == 1
        times = [m.log_time for _, _, m in reader.iter_messages(topics=["/conex/load_state"])]
    assert all(isinstance(t, int) for t in times)
    assert times == [round(s["t_s"] * 1e9) for s in samples]


def test_every_message_validates_against_its_schema(log):
    path, _ = log
    with open(path, "rb") as f:
        reader = make_reader(f)
        validators = {}
        n = 0
        for schema, channel, msg in reader.iter_messages():
            v = validators.get(schema.id)
            if v is None:
                sch = json.loads(schema.data)
                jsonschema.Draft7Validator.check_schema(sch)
                v = validators[schema.id] = jsonschema.Draft7Validator(sch)
            v.validate(json.loads(msg.data))
            n += 1
    assert n > 1000


def test_scene_draws_container_cables_and_helicopter(log):
    path, samples = log
    c = open_log(path)
    scenes = [m for _, _, m in c.iter_json("/scene")]
    ids = {e["id"] for s in scenes for e in s["entities"]}
    assert {"container", "cables", "helicopter"} <= ids
    first = next(e for e in scenes[0]["entities"] if e["id"] == "cables")
    last = next(e for e in scenes[-1]["entities"] if e["id"] == "cables")
    assert len(first["lines"]) == 4
    # rear cables (1, 2) go slack after 2 s: drawn grey and thin; before, coloured and thick
    assert first["lines"][0]["thickness"] > last["lines"][0]["thickness"]
    assert last["lines"][0]["color"]["a"] < 1.0 and last["lines"][2]["color"]["a"] == 1.0
    cube = next(e for e in scenes[0]["entities"] if e["id"] == "container")["cubes"][0]
    # Foxglove's 3D panel works in metres: the 8 x 6 x 6 ft box is 2.44 x 1.83 x 1.83 m
    assert (cube["size"]["x"], cube["size"]["y"], cube["size"]["z"]) == pytest.approx((2.4384, 1.8288, 1.8288),
                                                                                     abs=1e-12)
    tfs = [m for _, _, m in c.iter_json("/tf")]
    assert {(t["parent_frame_id"], t["child_frame_id"]) for t in tfs} >= {
        ("world", "ned"), ("ned", "load"), ("ned", "aircraft")}
    # the load's place in metres: the sample's x_ft, y_ft, z_ft times 0.3048
    load_tf = next(t for t in tfs if t["child_frame_id"] == "load")
    s0 = samples[0]
    assert [load_tf["translation"][k] for k in "xyz"] == pytest.approx(
        [0.3048 * s0[k] for k in ("x_ft", "y_ft", "z_ft")], rel=1e-12)


def test_events_and_run_config(log):
    path, _ = log
    c = open_log(path)
    ev = [m for _, _, m in c.iter_json("/conex/events")]
    kinds = {(e["kind"], e["text"]) for e in ev}
    assert ("controller", "ACH on") in kinds
    assert ("slack", "cable 1 slack") in kinds and ("slack", "cable 2 slack") in kinds
    assert ("divergence", "guard tripped (test)") in kinds
    cfg = [m for _, _, m in c.iter_json("/conex/run_config")]
    assert len(cfg) == 1 and cfg[0]["config"]["rig"]["hook_separation_in"] == 160.0


CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {tests!r})
    from telemetry_synth import synthetic_sample
    from conex_jsb.telemetry.mcap.writer import McapSink
    sink = McapSink({path!r})
    sink.open({{}})
    sink.write(synthetic_sample(0.0))  # the compiled loops loaded (or compiled, in a fresh clone) first
    print(repr(0.0), repr(time.monotonic()), flush=True)
    t0 = time.monotonic()
    while True:                       # simulation time = wall time, 200 samples/s
        t = time.monotonic() - t0 + 0.005
        sink.write(synthetic_sample(t))
        print(repr(t), repr(time.monotonic()), flush=True)   # written at this (system-wide) clock
        time.sleep(0.005)
""")


def test_sigkill_mid_run_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    code = CHILD.format(tests=os.path.dirname(__file__), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    last = 0.0
    written = []                                   # (t_s, monotonic time the write returned)
    t_start = time.monotonic()
    try:
        while time.monotonic() - t_start < 60:
            line = proc.stdout.readline()
            if not line:
                break
            t, at = map(float, line.split())
            written.append((t, at))
            last = t
            if last >= 3.3:
                break
        killed_at = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    assert last >= 3.3, "the child did not run"
    c = load_log(path)
    assert not c.complete
    with pytest.raises(TruncatedLogError, match=r"truncated at byte \d+"):
        open_log(path)
    kept = [m["t_s"] for _, _, m in c.iter_json("/conex/load_state")]
    assert kept, "nothing survived the kill"
    # everything written more than a second (wall clock) before the kill is on disk
    must_keep = [t for t, at in written if at < killed_at - 1.0 - 0.05]
    assert must_keep, "the run was too short to tell"
    assert max(kept) >= max(must_keep), (
        f"written up to {last:.2f} s; a second before the kill {max(must_keep):.2f} s; kept {max(kept):.2f} s")
    fixed = tmp_path / "fixed.mcap"
    rep = recover(path, fixed)
    assert rep.messages == len(c.messages)
    with open(fixed, "rb") as f:
        r = make_reader(f)
        assert r.get_summary().statistics.message_count == rep.messages
        assert sum(1 for _ in r.iter_messages(topics=["/conex/load_state"])) == len(kept)


def test_recover_salvages_every_complete_record_at_any_cut(tmp_path, log):
    path, samples = log
    data = path.read_bytes()
    full = load_log(path)
    prev = -1
    for frac in (0.0005, 0.05, 0.2, 0.37, 0.5, 0.81, 0.999):
        cut = max(9, int(len(data) * frac))
        broken = tmp_path / f"cut{cut}.mcap"
        broken.write_bytes(data[:cut])
        c = load_log(broken)
        assert not c.complete and f"byte {c.problem_offset}" in c.problem
        assert c.problem_offset <= cut
        # what survives is a prefix of the full log, and grows with the cut
        assert [m.data for m in c.messages] == [m.data for m in full.messages[:len(c.messages)]]
        assert len(c.messages) >= prev
        prev = len(c.messages)
        if c.header is None:
            with pytest.raises(McapLogError):
                recover(broken, tmp_path / "x.mcap")
            continue
        fixed = tmp_path / f"fixed{cut}.mcap"
        rep = recover(broken, fixed)
        assert open_log(fixed).complete and len(open_log(fixed).messages) == rep.messages == len(c.messages)
    assert prev > len(full.messages) * 0.9


def test_not_an_mcap_file_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"PK\x03\x04 not an mcap at all")
    with pytest.raises(McapLogError, match="not an MCAP file"):
        open_log(bad)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(TruncatedLogError, match="truncated at byte 0"):
        open_log(empty)


def test_a_corrupt_chunk_is_named_and_what_precedes_it_kept(tmp_path):
    from conex_jsb.telemetry.settings import load_settings

    path = tmp_path / "small_chunks.mcap"
    sink = McapSink(path, load_settings(overrides={"mcap": {"chunk_size_bytes": 20000}}).mcap)
    sink.open(META)
    for s in synthetic_run(3.0):
        sink.write(s)
    sink.close()
    data = bytearray(path.read_bytes())
    full = load_log(path)
    chunks = [off for off, kind in full.offsets if kind == "CHUNK"]
    assert len(chunks) >= 3, "the log should have a chunk per second or so"
    victim = chunks[1]
    data[victim + 60:victim + 76] = bytes(16)          # inside the chunk's compressed records
    broken = tmp_path / "corrupt.mcap"
    broken.write_bytes(bytes(data))
    c = load_log(broken)
    assert not c.complete and c.problem_offset == victim and f"corrupt CHUNK record at byte {victim}" in c.problem
    assert 0 < len(c.messages) < len(full.messages)
    # the chunks after the damaged one are still read
    last_t = max(m.log_time for m in c.messages)
    assert last_t == max(m.log_time for m in full.messages)
    fixed = tmp_path / "fixed.mcap"
    assert recover(broken, fixed).messages == len(c.messages)
    assert open_log(fixed).complete


def test_export_writes_the_measured_run_csv_and_sidecar(tmp_path, log):
    path, samples = log
    out = tmp_path / "run.csv"
    info = export(path, out)
    header = out.read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and set(header) <= set(LOAD_COLUMNS) | {ACH_COMMAND, CLC_LENGTH}   # the log's controller
    assert {"phi_deg", "psi_deg", "tau_fwd_g", "T1_lb", "y_cmd_ft"} <= set(header)
    rows = out.read_text().splitlines()[1:]
    assert len(rows) == len(samples) == info["rows"]
    r = dict(zip(header, rows[37].split(",")))
    assert float(r["phi_deg"]) == pytest.approx(samples[37]["phi_deg"], rel=1e-12)
    side = tomllib.loads(out.with_suffix(".toml").read_text())
    assert side["run"]["load"] == "conex-2k" and side["run"]["scale"] == 1
    assert side["run"]["airspeed_kt"] == pytest.approx(60.0)
    assert side["rig"]["hook_separation_in"] == 160.0


def test_chunks_reach_the_disk_while_the_simulation_is_busy(tmp_path):
    """No write() for 1.5 s: the timer thread still closes the chunk, so a
    reader sees the samples while the file is open."""
    path = tmp_path / "open.mcap"
    sink = McapSink(path)
    sink.open(META)
    for s in synthetic_run(0.5):
        sink.write(s)
    time.sleep(1.6)
    c = load_log(path)                      # the file is still open: no footer yet
    assert not c.complete and "truncated at byte" in c.problem
    assert c.count("/conex/load_state") == 51
    sink.close()
    assert open_log(path).count("/conex/load_state") == 51


def test_display_rotation_agrees_with_the_core_frames():
    import numpy as np

    from conex_jsb import frames
    from conex_jsb.telemetry.mcap.render import quat_from_euler_321, rotate

    for phi, theta, psi in ((0.3, -0.2, 1.1), (-1.0, 0.7, -2.5), (0.0, 0.0, 0.0)):
        R = frames.dcm_l_to_e(psi, theta, phi)
        for quat, rot in ((quat_from_euler_321, rotate), (quat_from_euler_321.py_func, rotate.py_func)):
            q = quat(phi, theta, psi)
            for v in ((1.0, 0.0, 0.0), (0.3, -2.0, 5.0)):
                assert np.allclose(rot(*q, *v), R @ np.array(v), atol=1e-12)


@pytest.mark.parametrize("compression, level", [("zstd", 1), ("zstd", 3), ("lz4", 0), ("none", 0)])
def test_every_compression_reads_back_with_its_index(tmp_path, compression, level):
    """The chunk writer (chunkfile.py) with each codec: the mcap library reads
    the summary (statistics, chunk and message indexes) and, through the
    indexes, every message in time order, the same as the file in order."""
    from conex_jsb.telemetry.settings import load_settings

    st = load_settings(overrides={"mcap": {"compression": compression, "compression_level": level,
                                           "chunk_size_bytes": 30000}}).mcap
    path = tmp_path / f"{compression}{level}.mcap"
    sink = McapSink(path, st)
    sink.open(META)
    samples = synthetic_run(3.0, ach_on_after_s=1.0, rear_slack_after_s=2.0)
    cols = {k: __import__("numpy").array([s[k] for s in samples]) for k in samples[0]}
    for lo in range(0, len(samples), 64):
        sink.write_columns({k: v[lo:lo + 64] for k, v in cols.items()})
    sink.event(2.5, "divergence", "test")
    sink.close()
    c = open_log(path)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(c.messages) == sink.messages_written
        assert len(summary.chunk_indexes) == summary.statistics.chunk_count >= 3
        first, *rest = summary.chunk_indexes       # the first (header, run configuration) is stored as it is
        assert first.compression == "" and {ci.compression for ci in rest} == {"" if compression == "none" else compression}
        by_index = [(ch.topic, m.log_time, m.sequence, m.data) for _, ch, m in reader.iter_messages(log_time_order=True)]
    in_file = sorted(((c.topic_of(m), m.log_time, m.sequence, m.data) for m in c.messages), key=lambda x: x[1])
    assert sorted(by_index, key=lambda x: (x[1], x[0], x[2])) == sorted(in_file, key=lambda x: (x[1], x[0], x[2]))
    counts = summary.statistics.channel_message_counts
    for cid, ch in summary.channels.items():
        seqs = [m.sequence for m in c.messages if m.channel_id == cid]
        assert counts[cid] == len(seqs) and seqs == list(range(len(seqs))), ch.topic
    assert c.count("/conex/load_state") == len(samples)


def test_log_export_refuses_a_suffix_it_does_not_write(tmp_path, capsys):
    """``log export --out x.parquet`` is one line naming the path and what is allowed, before the log is read."""
    from conex_jsb.cli import main
    out = tmp_path / "run.parquet"
    assert main(["log", "export", str(tmp_path / "missing.mcap"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run.parquet" in err[0] and ".csv" in err[0]
    assert not out.exists() and not out.with_suffix(".toml").exists()
