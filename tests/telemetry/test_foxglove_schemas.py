"""The Foxglove types in the MCAP against Foxglove's published definitions (the foxglove-schemas-protobuf
package: the same .proto files the Foxglove app decodes), field by field and level by level, and a
foxglove.Log message for every event, read back with the mcap reader."""
import json

import jsonschema
import pytest
from foxglove_schemas_protobuf import FrameTransform_pb2, LocationFix_pb2, Log_pb2, SceneUpdate_pb2
from google.protobuf.descriptor import FieldDescriptor as FD
from mcap.reader import make_reader

from conex_jsb.telemetry.mcap import foxglove as fg
from conex_jsb.telemetry.mcap.foxglove import TOPICS, schema_bytes
from conex_jsb.telemetry.mcap.writer import McapSink

from telemetry_synth import synthetic_run


_STRING = (FD.TYPE_STRING,)
_INTEGER = (FD.TYPE_INT32, FD.TYPE_INT64, FD.TYPE_UINT32, FD.TYPE_UINT64, FD.TYPE_FIXED32, FD.TYPE_FIXED64,
            FD.TYPE_SFIXED32, FD.TYPE_SFIXED64, FD.TYPE_SINT32, FD.TYPE_SINT64)
_NUMBER = (FD.TYPE_DOUBLE, FD.TYPE_FLOAT)
_TIME = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def _compare(js: dict, desc, where: str, out: list[str]) -> None:
    """Every field of the protobuf message ``desc`` in the JSON schema ``js`` with a matching type, and
    nothing more (recursively)."""
    props = js.get("properties", {})
    fields = {f.name: f for f in desc.fields}
    if set(props) != set(fields):
        out.append(f"{where}: JSON {sorted(props)} vs published {sorted(fields)}")
    for name, f in fields.items():
        p = props.get(name)
        if p is None:
            continue
        repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == FD.LABEL_REPEATED
        if repeated:
            if p.get("type") != "array":
                out.append(f"{where}.{name}: published repeated, JSON {p.get('type')}")
                continue
            p = p["items"]
        if f.message_type is not None:
            if f.message_type.full_name in _TIME:
                if set(p.get("properties", {})) != {"sec", "nsec"}:
                    out.append(f"{where}.{name}: a time is {{sec, nsec}} in JSON")
            else:
                _compare(p, f.message_type, f"{where}.{name}", out)
        elif f.enum_type is not None:
            published = {v.name: v.number for v in f.enum_type.values}
            ours = {e["title"]: e["const"] for e in p.get("oneOf", [])}
            if ours != published:
                out.append(f"{where}.{name}: enum {ours} vs published {published}")
        elif f.type in _STRING and p.get("type") != "string" or f.type in _INTEGER and p.get("type") != "integer" \
                or f.type in _NUMBER and p.get("type") != "number" or f.type == FD.TYPE_BOOL and p.get("type") != "boolean":
            if not (f.type == FD.TYPE_BYTES and p.get("contentEncoding") == "base64"):
                out.append(f"{where}.{name}: published type {f.type}, JSON {p}")


@pytest.mark.parametrize("name, desc", [("foxglove.Log", Log_pb2.Log.DESCRIPTOR),
                                        ("foxglove.LocationFix", LocationFix_pb2.LocationFix.DESCRIPTOR),
                                        ("foxglove.FrameTransform", FrameTransform_pb2.FrameTransform.DESCRIPTOR),
                                        ("foxglove.SceneUpdate", SceneUpdate_pb2.SceneUpdate.DESCRIPTOR)])
def test_schema_matches_foxglove_published_definition(name, desc):
    assert name in TOPICS.values()
    problems: list[str] = []
    _compare(json.loads(schema_bytes(name)), desc, name, problems)
    assert not problems, "\n".join(problems)


def test_a_log_message_for_every_event(tmp_path):
    """Events from the detector, per row (write) and per chunk (write_columns), and the run's own
    (a refused parameter: WARNING) each appear once as foxglove.Log, valid against its schema."""
    path = tmp_path / "run.mcap"
    rows = synthetic_run(3.0, ach_on_after_s=1.0, rear_slack_after_s=2.0)
    sink = McapSink(path)
    sink.open({})
    for s in rows[:150]:
        sink.write(s)
    names = list(rows[0])
    sink.write_columns({k: [s[k] for s in rows[150:]] for k in names})
    sink.event(2.9, "param", "ACH_K=100000 refused; allowed [-10000, 10000]")
    sink.event(2.95, "divergence", "guard tripped (test)")
    sink.close()
    events, logs, schemas = [], [], {}
    with path.open("rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages():
            schemas[channel.topic] = json.loads(schema.data)
            if channel.topic == "/conex/events":
                events.append(json.loads(msg.data))
            elif channel.topic == "/log":
                log = json.loads(msg.data)
                jsonschema.validate(log, schemas["/log"])
                logs.append((msg.log_time, log))
    assert schemas["/log"]["title"] == "foxglove.Log"
    texts = [e["text"] for e in events]
    assert {"ACH on", "cable 1 slack", "cable 2 slack"} <= set(texts), texts
    assert sorted(texts) == sorted(m["message"] for _, m in logs)
    by_text = {m["message"]: (t, m) for t, m in logs}
    assert by_text["ACH on"][1]["level"] == 2 and by_text["cable 1 slack"][1]["level"] == 3
    assert by_text["guard tripped (test)"][1]["level"] == 4
    assert by_text["ACH_K=100000 refused; allowed [-10000, 10000]"][1]["level"] == 3
    t, m = by_text["ACH on"]
    assert t == m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"] == 1_000_000_000


def test_a_flight_has_location_fixes_per_row_and_per_chunk(tmp_path):
    """Samples with lat_deg/lon_deg/alt_ft (a host flight) give foxglove.LocationFix at the scene rate, the
    same from write and from write_columns, altitude in metres."""
    rows = synthetic_run(2.0, aircraft=True)
    fixes = {}
    for how in ("rows", "columns"):
        path = tmp_path / f"{how}.mcap"
        sink = McapSink(path)
        sink.open({})
        if how == "rows":
            for s in rows:
                sink.write(s)
        else:
            sink.write_columns({k: [s[k] for s in rows] for k in rows[0]})
        sink.close()
        with path.open("rb") as fh:
            got = [(m.log_time, json.loads(m.data), json.loads(sc.data))
                   for sc, _, m in make_reader(fh).iter_messages(topics=["/location"])]
        for _, fix, schema in got:
            jsonschema.validate(fix, schema)
        fixes[how] = [(t, f) for t, f, _ in got]
    assert len(fixes["rows"]) >= 20 and fixes["rows"] == fixes["columns"]
    t, f = fixes["rows"][0]
    assert (f["latitude"], f["longitude"]) == (rows[0]["lat_deg"], rows[0]["lon_deg"])
    assert f["altitude"] == pytest.approx(rows[0]["alt_ft"] * 0.3048, rel=1e-12)


def test_the_shipped_layout_names_only_channels_and_fields_the_log_has():
    """foxglove_layout.json (in the package): 3D on the scene following the load's frame, plots of
    attitude, hook forces and tensions, the Log panel on /log, the map on /location; each plotted
    path is a field of its topic's schema."""
    from importlib import resources

    from conex_jsb.telemetry.mcap.foxglove import schema

    layout = json.loads(resources.files("conex_jsb.telemetry.mcap").joinpath("foxglove_layout.json").read_text())
    panels = layout["configById"]
    kinds = {pid.split("!")[0] for pid in panels}
    assert {"3D", "Plot", "Log", "map"} <= kinds

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)      # every panel is placed, none twice
    plotted = set()
    for pid, cfg in panels.items():
        for p in cfg.get("paths", []):
            topic, _, field = p["value"].partition(".")
            assert field in schema(TOPICS[topic])["properties"], p["value"]
            plotted.add(field)
    assert {"phi_deg", "theta_deg", "psi_deg", "tau_fwd_g", "tau_rear_g", "T1_lb", "T4_lb"} <= plotted
    assert panels["Log!events"]["topicToRender"] == "/log" and TOPICS["/log"] == "foxglove.Log"
    assert panels["3D!conex"]["followTf"] == "load" and panels["3D!conex"]["topics"]["/scene"]["visible"]
    assert TOPICS[panels["map!flight"]["followTopic"]] == "foxglove.LocationFix"
