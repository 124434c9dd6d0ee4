"""Foxglove well-known types as JSON schemas, built field by field from the
Foxglove schema reference (docs: "Message schemas"), and builders for the
FrameTransform and SceneUpdate messages this project draws.

Every field of FrameTransform and SceneUpdate (and of all the primitives a
SceneEntity may hold) is declared, so Foxglove's JSON decoder and any JSON
Schema validator accept the messages as the real types."""
from __future__ import annotations

import math
from typing import Any

from ..sink import is_refusal

# -- schema building blocks ----------------------------------------------------


def _num(desc: str) -> dict:
    return {"type": "number", "description": desc}


def _obj(title: str, desc: str, props: dict, required: list[str] | None = None) -> dict:
    return {"title": title, "description": desc, "type": "object", "properties": props,
            "required": list(props) if required is None else required}


def _time(desc: str) -> dict:
    return {"type": "object", "title": "time", "description": desc, "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _duration(desc: str) -> dict:
    return {"type": "object", "title": "duration", "description": desc, "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _vector3(desc: str) -> dict:
    return _obj("foxglove.Vector3", desc, {a: _num(f"{a} coordinate length") for a in "xyz"})


def _point3(desc: str) -> dict:
    return _obj("foxglove.Point3", desc, {a: _num(f"{a} coordinate position") for a in "xyz"})


def _quaternion(desc: str) -> dict:
    return _obj("foxglove.Quaternion", desc, {a: _num(f"{a} value") for a in "xyzw"})


def _color(desc: str) -> dict:
    names = {"r": "Red", "g": "Green", "b": "Blue", "a": "Alpha"}
    return _obj("foxglove.Color", desc, {k: _num(f"{v} value between 0 and 1") for k, v in names.items()})


def _pose(desc: str) -> dict:
    return _obj("foxglove.Pose", desc, {
        "position": _vector3("Point denoting position in 3D space"),
        "orientation": _quaternion("Quaternion denoting orientation in 3D space")})


def _array(items: dict, desc: str) -> dict:
    return {"type": "array", "items": items, "description": desc}


def _enum(title: str, desc: str, entries: list[tuple[str, int, str]]) -> dict:
    return {"title": title, "description": desc,
            "oneOf": [{"title": n, "const": v, "description": d} for n, v, d in entries]}


def _indices() -> dict:
    return _array({"type": "integer", "minimum": 0},
                  "Indices into the `points` and `colors` attribute arrays; empty means no indexing.")


def frame_transform_schema() -> dict:
    s = _obj("foxglove.FrameTransform",
             "A transform between two reference frames in 3D space: the position and orientation of a "
             "child frame within a parent frame (translation applied first, then rotation).", {
                 "timestamp": _time("Timestamp of transform"),
                 "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
                 "child_frame_id": {"type": "string", "description": "Name of the child frame"},
                 "translation": _vector3("Translation component of the transform: the child frame's origin in the parent frame"),
                 "rotation": _quaternion("Rotation component of the transform: the child frame's orientation in the parent frame"),
             })
    return s


def scene_update_schema() -> dict:
    arrow = _obj("foxglove.ArrowPrimitive", "A primitive representing an arrow", {
        "pose": _pose("Position of the arrow's tail and orientation of the arrow (identity points along +x)"),
        "shaft_length": _num("Length of the arrow shaft"),
        "shaft_diameter": _num("Diameter of the arrow shaft"),
        "head_length": _num("Length of the arrow head"),
        "head_diameter": _num("Diameter of the arrow head"),
        "color": _color("Color of the arrow")})
    cube = _obj("foxglove.CubePrimitive", "A primitive representing a cube or rectangular prism", {
        "pose": _pose("Position of the center of the cube and orientation of the cube"),
        "size": _vector3("Size of the cube along each axis"),
        "color": _color("Color of the cube")})
    sphere = _obj("foxglove.SpherePrimitive", "A primitive representing a sphere or ellipsoid", {
        "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
        "size": _vector3("Size (diameter) of the sphere along each axis"),
        "color": _color("Color of the sphere")})
    cylinder = _obj("foxglove.CylinderPrimitive",
                    "A primitive representing a cylinder, elliptic cylinder, or truncated cone", {
                        "pose": _pose("Position of the center of the cylinder and orientation; flat faces perpendicular to z"),
                        "size": _vector3("Size of the cylinder's bounding box"),
                        "bottom_scale": _num("0-1, ratio of the bottom face diameter to the bounding box"),
                        "top_scale": _num("0-1, ratio of the top face diameter to the bounding box"),
                        "color": _color("Color of the cylinder")})
    line = _obj("foxglove.LinePrimitive", "A primitive representing a series of points connected by lines", {
        "type": _enum("foxglove.LineType", "Drawing primitive to use for lines", [
            ("LINE_STRIP", 0, "Connected line segments: 0-1, 1-2, ..., (n-1)-n"),
            ("LINE_LOOP", 1, "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0"),
            ("LINE_LIST", 2, "Individual line segments: 0-1, 2-3, 4-5, ...")]),
        "pose": _pose("Origin of lines relative to reference frame"),
        "thickness": _num("Line thickness"),
        "scale_invariant": {"type": "boolean", "description": "Whether `thickness` is in screen pixels (true) or world units (false)"},
        "points": _array(_point3("A point representing a position in 3D space"), "Points along the line"),
        "color": _color("Solid color for the whole line; ignored if `colors` is non-empty"),
        "colors": _array(_color("A color in RGBA format"), "Per-point colors (same length as `points` if non-empty)"),
        "indices": _indices()})
    triangles = _obj("foxglove.TriangleListPrimitive",
                     "A primitive representing a set of triangles or a surface tiled by triangles", {
                         "pose": _pose("Origin of triangles relative to reference frame"),
                         "points": _array(_point3("A point representing a position in 3D space"),
                                          "Vertices, taken as triples (0-1-2, 3-4-5, ...)"),
                         "color": _color("Solid color for the whole shape; ignored if `colors` is non-empty"),
                         "colors": _array(_color("A color in RGBA format"), "Per-vertex colors"),
                         "indices": _indices()})
    text = _obj("foxglove.TextPrimitive", "A primitive representing a text label", {
        "pose": _pose("Position of the center of the text box and orientation of the text"),
        "billboard": {"type": "boolean", "description": "Whether the text always faces the camera (true) or respects the orientation (false)"},
        "font_size": _num("Font size (height of one line of text)"),
        "scale_invariant": {"type": "boolean", "description": "Whether `font_size` is in screen pixels (true) or world units (false)"},
        "color": _color("Color of the text"),
        "text": {"type": "string", "description": "Text"}})
    model = _obj("foxglove.ModelPrimitive",
                 "A primitive representing a 3D model file loaded from an external URL or embedded data", {
                     "pose": _pose("Origin of model relative to reference frame"),
                     "scale": _vector3("Scale factor to apply to the model along each axis"),
                     "color": _color("Solid color for the whole model if `override_color` is true"),
                     "override_color": {"type": "boolean", "description": "Whether to use `color` instead of the model's materials"},
                     "url": {"type": "string", "description": "URL pointing to model file; one of `url` or `data` should be non-empty"},
                     "media_type": {"type": "string", "description": "Media type of embedded model (e.g. model/gltf-binary)"},
                     "data": {"type": "string", "contentEncoding": "base64", "description": "Embedded model"}})
    kv = _obj("foxglove.KeyValuePair", "A key with its associated value", {
        "key": {"type": "string", "description": "Key"}, "value": {"type": "string", "description": "Value"}})
    entity = _obj("foxglove.SceneEntity",
                  "A visual element in a 3D scene; its primitives share one frame of reference", {
                      "timestamp": _time("Timestamp of the entity"),
                      "frame_id": {"type": "string", "description": "Frame of reference"},
                      "id": {"type": "string", "description": "Identifier; replaces any prior entity on the topic with the same id"},
                      "lifetime": _duration("Time after `timestamp` when the entity is removed; zero keeps it until replaced"),
                      "frame_locked": {"type": "boolean", "description": "Whether the entity follows `frame_id` as it moves (true) or keeps its place in the fixed frame (false)"},
                      "metadata": _array(kv, "Additional user-provided metadata; keys must be unique"),
                      "arrows": _array(arrow, "Arrow primitives"),
                      "cubes": _array(cube, "Cube primitives"),
                      "spheres": _array(sphere, "Sphere primitives"),
                      "cylinders": _array(cylinder, "Cylinder primitives"),
                      "lines": _array(line, "Line primitives"),
                      "triangles": _array(triangles, "Triangle list primitives"),
                      "texts": _array(text, "Text primitives"),
                      "models": _array(model, "Model primitives")})
    deletion = _obj("foxglove.SceneEntityDeletion", "Command to remove previously published entities", {
        "timestamp": _time("Only matching entities earlier than this timestamp are deleted"),
        "type": _enum("foxglove.SceneEntityDeletionType", "Type of deletion action to perform", [
            ("MATCHING_ID", 0, "Delete the existing entity on the same topic that has the provided `id`"),
            ("ALL", 1, "Delete all existing entities on the same topic")]),
        "id": {"type": "string", "description": "Identifier which must match if `type` is MATCHING_ID"}})
    return _obj("foxglove.SceneUpdate", "An update to the entities displayed in a 3D scene", {
        "deletions": _array(deletion, "Scene entities to delete"),
        "entities": _array(entity, "Scene entities to add or replace")})


#: foxglove.Log's levels (name, value)
LOG_LEVELS = (("UNKNOWN", 0), ("DEBUG", 1), ("INFO", 2), ("WARNING", 3), ("ERROR", 4), ("FATAL", 5))
#: the level of each event kind (sink.EVENT_KINDS); a refused parameter is a WARNING (log_message)
EVENT_LEVEL = {"divergence": 4, "slack": 3, "controller": 2, "param": 2, "run": 2, "other": 2}


def log_schema() -> dict:
    return _obj("foxglove.Log", "A log message", {
        "timestamp": _time("Timestamp of log message"),
        "level": _enum("foxglove.LogLevel", "Log level", [
            ("UNKNOWN", 0, "Unknown log level"), ("DEBUG", 1, "Debug log level"), ("INFO", 2, "Info log level"),
            ("WARNING", 3, "Warning log level"), ("ERROR", 4, "Error log level"), ("FATAL", 5, "Fatal log level")]),
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"}})


def location_fix_schema() -> dict:
    kv = _obj("foxglove.KeyValuePair", "A key with its associated value", {
        "key": {"type": "string", "description": "Key"}, "value": {"type": "string", "description": "Value"}})
    return _obj("foxglove.LocationFix", "A navigation satellite fix for any Global Navigation Satellite System", {
        "timestamp": _time("Timestamp of the message"),
        "frame_id": {"type": "string", "description": "Frame for the sensor; the latitude and longitude "
                                                      "properties are at the origin of this frame"},
        "latitude": _num("Latitude in degrees"),
        "longitude": _num("Longitude in degrees"),
        "altitude": _num("Altitude in meters"),
        "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9,
                                "description": "Position covariance (m^2) in the ENU frame, row-major 3x3"},
        "position_covariance_type": _enum("foxglove.PositionCovarianceType", "Type of covariance", [
            ("UNKNOWN", 0, "Unknown position covariance type"),
            ("APPROXIMATED", 1, "Position covariance is approximated"),
            ("DIAGONAL_KNOWN", 2, "Position covariance is per-axis, so put it along the diagonal"),
            ("KNOWN", 3, "Position covariance of the fix is known")]),
        "heading": _num("Heading in degrees, clockwise from north (optional)"),
        "velocity": _vector3("Velocity in the ENU frame, m/s (optional)"),
        "color": _color("Color used to visualize the location (optional)"),
        "metadata": _array(kv, "Additional user-provided metadata (optional)")},
        required=["timestamp", "frame_id", "latitude", "longitude", "altitude", "position_covariance",
                  "position_covariance_type"])


# -- message builders ----------------------------------------------------------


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


def quat_from_euler_321(phi_rad: float, theta_rad: float, psi_rad: float) -> dict:
    cr, sr = math.cos(phi_rad / 2), math.sin(phi_rad / 2)
    cp, sp = math.cos(theta_rad / 2), math.sin(theta_rad / 2)
    cy, sy = math.cos(psi_rad / 2), math.sin(psi_rad / 2)
    return {"w": cr * cp * cy + sr * sp * sy, "x": sr * cp * cy - cr * sp * sy,
            "y": cr * sp * cy + sr * cp * sy, "z": cr * cp * sy - sr * sp * cy}


def rotate(q: dict, v) -> tuple[float, float, float]:
    """v rotated by the unit quaternion q (L -> E for the load's attitude). Pure
    Python on purpose: the telemetry path stays free of numba dispatch (and of
    its first-call compile stall)."""
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
#: world (z up, Foxglove's default) -> ned: half a turn about x.
NED_IN_WORLD = {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}


def vec(x: float, y: float, z: float) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


def pose(p=(0.0, 0.0, 0.0), q: dict | None = None) -> dict:
    return {"position": vec(*p), "orientation": dict(q or IDENTITY)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def frame_transform(t_ns: int, parent: str, child: str, translation, rotation: dict) -> dict:
    return {"timestamp": stamp(t_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": vec(*translation), "rotation": dict(rotation)}


def line(points, col: dict, thickness: float, kind: int = 2, colors=None) -> dict:
    return {"type": kind, "pose": pose(), "thickness": thickness, "scale_invariant": False,
            "points": [vec(*p) for p in points], "color": col, "colors": list(colors or []), "indices": []}


def entity(t_ns: int, frame_id: str, ident: str, **prims: Any) -> dict:
    e = {"timestamp": stamp(t_ns), "frame_id": frame_id, "id": ident,
         "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True, "metadata": []}
    for key in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[key] = list(prims.get(key, []))
    return e
