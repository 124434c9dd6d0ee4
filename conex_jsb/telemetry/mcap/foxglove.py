"""Foxglove well-known types as JSON schemas, derived from the definitions foxglove-sdk ships, and builders
for the messages this project draws (SceneUpdate, Log, LocationFix)."""
from __future__ import annotations

import functools
from typing import Any

from ..sink import is_refusal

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


#: the level of each event kind (sink.EVENT_KINDS); a refused parameter is a WARNING (log_message)
EVENT_LEVEL = {"divergence": 4, "slack": 3, "controller": 2, "param": 2, "run": 2, "other": 2}


def stamp(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def log_message(t_ns: int, kind: str, text: str) -> dict:
    """An event (sink.EventDetector, a run's ``event``) as foxglove.Log; ``name`` carries the kind."""
    level = 3 if is_refusal(kind, text) else EVENT_LEVEL.get(kind, 2)
    return {"timestamp": stamp(t_ns), "level": level, "message": str(text), "name": f"conex/{kind}",
            "file": "", "line": 0}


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


def pose(p=(0.0, 0.0, 0.0), q: dict | None = None) -> dict:
    return {"position": vec(*p), "orientation": dict(q or IDENTITY)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def line(points, col: dict, thickness: float, kind: int = 2, colors=None) -> dict:
    return {"type": kind, "pose": pose(), "thickness": thickness, "scale_invariant": False,
            "points": [vec(*p) for p in points], "color": col, "colors": list(colors or []), "indices": []}


def entity(t_ns: int, frame_id: str, ident: str, **prims: Any) -> dict:
    e = {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": ident,
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": []}
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[key] = list(prims.get(key, []))
    return e
