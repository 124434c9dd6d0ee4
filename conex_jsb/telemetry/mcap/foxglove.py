"""The log's schemas: the conex channels' (field names carry units, MODEL.md) and Foxglove's well-known types,
derived from the definitions foxglove-sdk ships; builders for the Foxglove messages this project draws
(SceneUpdate, Log, LocationFix)."""
from __future__ import annotations

import functools
import json
from typing import Any

from ..sink import EVENT_KINDS, is_refusal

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
            "points": [p if isinstance(p, dict) else vec(*p) for p in points], "color": col, "colors": list(colors or []), "indices": []}


def entity(t_ns: int, frame_id: str, ident: str, **prims: Any) -> dict:
    e = {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": ident,
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": []}
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[key] = list(prims.get(key, []))
    return e

_DESC = {
    "t_s": "simulation time since the run started, s",
    "airspeed_kt": "tunnel or flight airspeed, kt",
    "phi_deg": "load roll (3-2-1 Euler, L relative to E), deg", "theta_deg": "load pitch, deg",
    "psi_deg": "load yaw, deg", "p_dps": "load roll rate (L), deg/s", "q_dps": "load pitch rate (L), deg/s",
    "r_dps": "load yaw rate (L), deg/s", "x_ft": "load c.g. x in E, ft", "y_ft": "load c.g. y in E, ft",
    "z_ft": "load c.g. z in E (down), ft", "u_fps": "inertial velocity along L x, ft/s",
    "v_fps": "inertial velocity along L y, ft/s", "w_fps": "inertial velocity along L z, ft/s",
    "tau_fwd_g": "forward hook force magnitude / load weight, g",
    "tau_rear_g": "rear hook force magnitude / load weight, g",
    "theta_fwd_deg": "forward hook force angle, + load trails aft, deg",
    "phi_fwd_deg": "forward hook force angle, + load hangs right, deg",
    "theta_rear_deg": "rear hook force angle, + load trails aft, deg",
    "phi_rear_deg": "rear hook force angle, + load hangs right, deg",
    "y_hook_fwd_ft": "forward hook lateral position (measured), ft",
    "y_cmd_ft": "forward hook lateral command, ft",
    "T1_lb": "cable 1 (rear-left) tension, lb", "T2_lb": "cable 2 (rear-right) tension, lb",
    "T3_lb": "cable 3 (front-right) tension, lb", "T4_lb": "cable 4 (front-left) tension, lb",
    "ach_cmd_ft": "active cargo hook command, ft", "ach_on": "1 when the ACH is engaged",
    "clc_dL_ft": "cable-length controller length change, ft",
    "clc_on": "1 when the cable-length controller is engaged",
}

LOAD_STATE_FIELDS = ("t_s", "airspeed_kt", "phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps",
                     "x_ft", "y_ft", "z_ft", "u_fps", "v_fps", "w_fps")
HOOK_FIELDS = ("t_s", "tau_fwd_g", "tau_rear_g", "theta_fwd_deg", "phi_fwd_deg", "theta_rear_deg",
               "phi_rear_deg", "y_hook_fwd_ft", "y_cmd_ft")
CABLE_FIELDS = ("t_s", "T1_lb", "T2_lb", "T3_lb", "T4_lb")


def _flat(title: str, desc: str, fields, extra: dict | None = None, open_ended: bool = False) -> dict:
    props = {f: {"type": ["number", "null"], "description": _DESC.get(f, f)} for f in fields}
    props.update(extra or {})
    s = {"title": title, "description": desc, "type": "object", "properties": props, "required": ["t_s"]}
    if open_ended:
        s["additionalProperties"] = {"type": ["number", "null"]}
    return s


SCHEMAS: dict[str, dict] = {
    "conex.RunConfig": {
        "title": "conex.RunConfig", "type": "object", "required": ["config"],
        "description": "The run's configuration, written once at the start so a log describes itself",
        "properties": {"config": {"type": "object", "description": "configuration tree (TOML keys, units in names)"},
                       "conex_jsb_version": {"type": "string"}, "wall_start_unix_ns": {"type": "integer"}}},
    "conex.LoadState": _flat("conex.LoadState", "rigid-body state of the slung load", LOAD_STATE_FIELDS),
    "conex.HookForces": _flat("conex.HookForces", "hook force magnitudes, angles, forward-hook position",
                              HOOK_FIELDS),
    "conex.CableTensions": _flat("conex.CableTensions", "sling cable tensions", CABLE_FIELDS, {
        "slack": {"type": "array", "items": {"type": "boolean"},
                  "description": "cables 1..4 at or below the slack threshold"}}),
    "conex.Controllers": _flat("conex.Controllers", "ACH and cable-length controller state; other "
                               "controller channels (names with units) pass through",
                               ("t_s", "ach_cmd_ft", "ach_on", "clc_dL_ft", "clc_on"), open_ended=True),
    "conex.AircraftState": _flat("conex.AircraftState", "host aircraft state (JSBSim); every lat_deg, "
                                 "lon_deg, alt_ft and ac_* channel of the sample",
                                 ("t_s", "lat_deg", "lon_deg", "alt_ft"), open_ended=True),
    "conex.Event": {"title": "conex.Event", "type": "object", "required": ["t_s", "kind", "text"],
                    "description": "something happened: a controller switched, a cable went slack or taut, "
                                   "divergence, a ground station set a controller parameter",
                    "properties": {"t_s": {"type": "number", "description": _DESC["t_s"]},
                                   "kind": {"type": "string", "enum": list(EVENT_KINDS)},
                                   "text": {"type": "string"}}},
    "conex.LinkStats": {"title": "conex.LinkStats", "type": "object", "required": ["wall_s"],
                        "description": "ground-station monitor: link quality", "additionalProperties": True,
                        "properties": {"wall_s": {"type": "number"}, "good": {"type": "integer"},
                                       "bad": {"type": "integer"}, "lost": {"type": "integer"},
                                       "loss_fraction": {"type": "number"}}},
}


def schema_bytes(name: str) -> bytes:
    return json.dumps(SCHEMAS[name] if name in SCHEMAS else json_schema(name)).encode()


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
