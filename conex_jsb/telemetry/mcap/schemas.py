"""JSON schemas of the conex channels. Field names carry units (MODEL.md)."""
from __future__ import annotations

import json

from ..sink import EVENT_KINDS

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
    if name in SCHEMAS:
        return json.dumps(SCHEMAS[name]).encode()
    from .foxglove import json_schema

    return json.dumps(json_schema(name)).encode()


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
