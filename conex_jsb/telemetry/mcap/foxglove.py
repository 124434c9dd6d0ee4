"""Foxglove: the log's schemas (the conex channels', field names carrying units as in docs/model.md, and Foxglove's
well-known types, derived from the definitions foxglove-sdk ships), builders for the Foxglove messages this
project draws (SceneUpdate, Log, LocationFix), and the live view: foxglove-sdk's WebSocket server, to which
McapSink hands every message it writes (the same JSON bytes, topic and schema, stamped with simulation time)."""
from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from ..sink import EVENT_KINDS, event_levels

def _field(f, item: bool = False) -> dict:
    """The JSON schema of one protobuf field (``item``: of one item of a repeated field) as Foxglove's JSON
    encoding writes it: times {sec, nsec}, enums their numbers, bytes base64."""
    if (f.is_repeated if hasattr(f, "is_repeated") else f.label == f.LABEL_REPEATED) and not item:
        return {"type": "array", "items": _field(f, True)}
    if f.message_type is not None:
        if f.message_type.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
            sec = {"type": "integer", "minimum": 0} if f.message_type.name == "Timestamp" else {"type": "integer"}
            return {"type": "object", "title": f.message_type.name.lower(), "properties": {
                "sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
        return _message(f.message_type)
    if f.enum_type is not None:
        return {"title": f.enum_type.full_name, "oneOf": [{"title": v.name, "const": v.number} for v in f.enum_type.values]}
    if f.type == f.TYPE_BYTES:
        return {"type": "string", "contentEncoding": "base64"}
    kind = {f.TYPE_DOUBLE: "number", f.TYPE_FLOAT: "number", f.TYPE_BOOL: "boolean", f.TYPE_STRING: "string"}
    return {"type": kind.get(f.type, "integer")}


def _message(desc) -> dict:
    return {"title": desc.full_name, "type": "object", "properties": {f.name: _field(f) for f in desc.fields}}


@functools.lru_cache(maxsize=None)
def json_schema(name: str) -> dict:
    """The JSON schema of the Foxglove type ``name`` (``foxglove.SceneUpdate`` ...), derived field by field
    from the protobuf definition foxglove-sdk ships (``foxglove.messages.<Type>.get_schema()``, the
    definitions the Foxglove app decodes): never a hand-copied text."""
    import foxglove.messages
    from google.protobuf import descriptor_pb2, descriptor_pool

    schema = getattr(foxglove.messages, name.split(".", 1)[1]).get_schema()
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(bytes(schema.data)).file:
        pool.Add(file)
    return _message(pool.FindMessageTypeByName(name))


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def log_message(t_ns: int, kind: str, text: str) -> dict:
    """An event (sink.EventDetector, a run's ``event``) as foxglove.Log; ``name`` carries the kind."""
    return {"timestamp": stamp(t_ns), "level": event_levels(kind, text)[1], "message": str(text),
            "name": f"conex/{kind}", "file": "", "line": 0}


def location_fix(t_ns: int, lat_deg: float, lon_deg: float, alt_m: float, heading_deg: float) -> dict:
    """The aircraft's position for the Map panel; no covariance known (the simulation's own state)."""
    return {"timestamp": stamp(t_ns), "frame_id": "aircraft", "latitude": float(lat_deg),
            "longitude": float(lon_deg), "altitude": float(alt_m), "position_covariance": [0.0] * 9,
            "position_covariance_type": 0, "heading": float(heading_deg) % 360.0}


IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
#: world (z up, Foxglove's default) -> ned: half a turn about x.
NED_IN_WORLD = {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}


def vec(x: float, y: float, z: float) -> dict:
    return {"x": x, "y": y, "z": z}


def pose(p=(0.0, 0.0, 0.0)) -> dict:
    return {"position": p if isinstance(p, dict) else vec(*p), "orientation": dict(IDENTITY)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def line(points, col: dict, thickness: float, kind: int = 2) -> dict:
    return {"type": kind, "pose": pose(), "thickness": thickness, "scale_invariant": False,
            "points": [p if isinstance(p, dict) else vec(*p) for p in points], "color": col, "colors": [], "indices": []}


def entity(timestamp: dict, frame_id: str, ident: str, **prims: Any) -> dict:
    e = {"timestamp": timestamp, "frame_id": frame_id, "id": ident,
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": []}
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[key] = list(prims.get(key, []))
    return e

@functools.lru_cache(maxsize=None)
def dialect_fields(message: str) -> tuple[str, dict[str, str]]:
    """The description of a conex MAVLink message and of its number fields (unit appended), ``t_s`` for its
    ``time_boot_ms``, from the dialect (mavlink/conex.xml: the one place the load's channels are described)."""
    root = ElementTree.parse(Path(__file__).parents[1] / "mavlink" / "conex.xml").getroot()
    m = next(m for m in root.iter("message") if m.get("name") == message)
    fields = {("t_s", "s") if f.get("name") == "time_boot_ms" else (f.get("name"), f.get("units")): f.text.strip()
              for f in m.iter("field") if f.get("enum") is None}
    return m.findtext("description"), {k: d + (f" [{u}]" if u else "") for (k, u), d in fields.items()}


def _flat(title: str, message: str | None, extra: dict | None = None, open_ended: bool = False) -> dict:
    desc, fields = dialect_fields(message) if message else (
        "host aircraft state (JSBSim); every lat_deg, lon_deg, alt_ft and ac_* channel of the sample",
        {"t_s": dialect_fields("CONEX_LOAD_STATE")[1]["t_s"], "lat_deg": "latitude [deg]",
         "lon_deg": "longitude [deg]", "alt_ft": "altitude [ft]"})
    props = {f: {"type": ["number", "null"], "description": d} for f, d in fields.items()}
    s = {"title": title, "description": desc, "type": "object", "properties": {**props, **(extra or {})},
         "required": ["t_s"]}
    return {**s, "additionalProperties": {"type": ["number", "null"]}} if open_ended else s


@functools.lru_cache(maxsize=None)
def schema(name: str) -> dict:
    """The JSON schema of a channel's type: a conex one, or a Foxglove one (``json_schema``)."""
    if name.startswith("foxglove."):
        return json_schema(name)
    return {
        "conex.RunConfig": {
            "title": "conex.RunConfig", "type": "object", "required": ["config"],
            "description": "The run's configuration, written once at the start so a log describes itself",
            "properties": {"config": {"type": "object", "description": "configuration tree (TOML keys, units in names)"},
                           "conex_jsb_version": {"type": "string"}, "wall_start_unix_ns": {"type": "integer"}}},
        "conex.LoadState": _flat("conex.LoadState", "CONEX_LOAD_STATE"),
        "conex.HookForces": _flat("conex.HookForces", "CONEX_HOOK_FORCES"),
        "conex.CableTensions": _flat("conex.CableTensions", "CONEX_CABLE_TENSIONS", {"slack": {
            "type": "array", "items": {"type": "boolean"}, "description": "cables 1..4 at or below the slack threshold"}}),
        "conex.Controllers": _flat("conex.Controllers", "CONEX_CONTROLLERS", open_ended=True),
        "conex.AircraftState": _flat("conex.AircraftState", None, open_ended=True),
        "conex.Event": {"title": "conex.Event", "type": "object", "required": ["t_s", "kind", "text"],
                        "description": "something happened: a controller switched, a cable went slack or taut, "
                                       "divergence, a ground station set a controller parameter, a ground "
                                       "station's command refused for its signature (link)",
                        "properties": {"t_s": {"type": "number", "description": "simulation time [s]"},
                                       "kind": {"type": "string", "enum": list(EVENT_KINDS)},
                                       "text": {"type": "string"}}},
        "conex.LinkStats": {"title": "conex.LinkStats", "type": "object", "required": ["wall_s"],
                            "description": "ground-station monitor: link quality", "additionalProperties": True,
                            "properties": {"wall_s": {"type": "number"}, "good": {"type": "integer"},
                                           "bad": {"type": "integer"}, "lost": {"type": "integer"},
                                           "loss_fraction": {"type": "number"}}},
    }[name]


def schema_bytes(name: str) -> bytes:
    return json.dumps(schema(name)).encode()


#: topic -> schema name
TOPICS = {
    "/conex/run_config": "conex.RunConfig",
    "/conex/load_state": "conex.LoadState",
    "/conex/hook_forces": "conex.HookForces",
    "/conex/cable_tensions": "conex.CableTensions",
    "/conex/controllers": "conex.Controllers",
    "/conex/aircraft": "conex.AircraftState",
    "/conex/events": "conex.Event",
    "/log": "foxglove.Log",
    "/location": "foxglove.LocationFix",
    "/tf": "foxglove.FrameTransform",
    "/scene": "foxglove.SceneUpdate",
    "/monitor/link": "conex.LinkStats",
}


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (port 0: any free one) for ``--foxglove``; a bad one is a ValueError naming it."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError(f"--foxglove {text!r}: expected HOST:PORT with a port 0..65535")
    return host, int(port)


#: Topics whose last message a viewer gets when it subscribes, however late it connects (latched).
LATCHED = ("/conex/run_config",)
#: Topics only the ground-station monitor's log has (never served live).
MONITOR_TOPICS = ("/monitor/link",)


class LiveServer:
    """A foxglove-sdk WebSocket server in its own context (so nothing else logged in the process shows).
    The server speaks the subprotocol ``foxglove.sdk.v1`` (foxglove-sdk 0.30 refuses the older
    ``foxglove.websocket.v1`` and has no option to accept it). Every channel a run may log is made before
    the server takes its first viewer (a subscription sent the moment a channel made later is advertised
    can meet "Unknown channel ID"). The run configuration is latched: a viewer that subscribes to
    ``/conex/run_config`` at any time gets it (logged again on that channel)."""

    def __init__(self, address: str):
        import foxglove
        from foxglove.websocket import ServerListener

        host, port = parse_address(address)
        self._fg = foxglove
        self.context = foxglove.Context()
        self._channels: dict = {}
        self._latched: dict[str, tuple[int, bytes]] = {}
        live = self

        class Latch(ServerListener):
            def on_subscribe(self, client, channel) -> None:      # foxglove-sdk's thread
                held, ch = live._latched.get(channel.topic), live._channels.get(channel.topic)
                if held is not None and ch is not None:
                    ch.log(held[1], log_time=held[0])

        # a viewer that falls behind keeps up to 10 s of a 100 Hz run's messages queued before it is dropped
        self.server = foxglove.start_server(name="conex-jsb", host=host, port=port, context=self.context,
                                            message_backlog_size=10_000, server_listener=Latch())
        self.address = f"{host}:{self.server.port}"
        for topic, name in TOPICS.items():
            if topic not in MONITOR_TOPICS:
                schema = self._fg.Schema(name=name, encoding="jsonschema", data=schema_bytes(name))
                self._channels[topic] = self._fg.Channel(topic, message_encoding="json", schema=schema,
                                                         context=self.context)

    def log(self, topic: str, log_ns: int, data: bytes) -> None:
        ch = self._channels[topic]
        if topic in LATCHED:
            self._latched[topic] = (int(log_ns), bytes(data))
        ch.log(data, log_time=int(log_ns))

    def close(self) -> None:
        self.server.stop()
