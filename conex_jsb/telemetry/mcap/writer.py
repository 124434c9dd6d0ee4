"""McapSink: the run as an MCAP file that Foxglove opens, written as it goes.

Crash safety: the open chunk is closed and the file flushed to the operating system at least every
``flush_interval_s`` of wall-clock time, by ``write_columns`` when it notices and by a timer thread when the
simulation is busy elsewhere. A process killed with SIGKILL loses at most that much; ``conex-jsb log recover``
turns the remains into a well-formed file.
"""
from __future__ import annotations

import functools
import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import orjson

from ... import __version__, units
from ...config import DEFAULT_LOAD, load_config
from ...outfile import json_safe
from ..settings import McapSettings, load_settings
from ..sink import CONTROLLER_COLUMNS, CONTROLLER_PREFIXES, EVENT_KINDS, ColumnsSink, EventDetector, has_aircraft, n_rows, place, slack_masks
from . import foxglove as fg
from . import render
from .chunkfile import McapFile
from .foxglove import TOPICS, dialect_fields, schema_bytes
from .render import NSEC, SEC, SLACK, slot

NS_PER_S = 1_000_000_000
#: Foxglove's 3D panel works in metres: the scene's lengths (docs/model.md: ft) are drawn in m.
M_PER_FT = units.from_internal(1.0, "m")
_SLACK_JSON = [orjson.dumps([bool(m >> b & 1) for b in range(4)]) for m in range(16)]
_STAMP = {"sec": SEC, "nsec": NSEC}
#: render.scene_rows' inputs per row (the rear hook's are the rig's in a tunnel run)
SCENE_INPUTS = ("phi_deg", "theta_deg", "psi_deg", "x_ft", "y_ft", "z_ft", "hook_fwd_x_ft", "y_hook_fwd_ft",
                "hook_fwd_z_ft", "hook_rear_x_ft", "hook_rear_y_ft", "hook_rear_z_ft", "ac_x_ft", "ac_y_ft", "ac_z_ft",
                "ac_phi_deg", "ac_theta_deg", "ac_psi_deg", "T1_lb", "T2_lb", "T3_lb", "T4_lb")


def encode_json(msg: Any) -> bytes:
    """Compact JSON (orjson: the shortest round trip of each number; NaN and infinities null); odd keys or
    values the tolerant way."""
    try:
        return orjson.dumps(msg, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS)
    except TypeError:
        return orjson.dumps(json_safe(msg), default=str)


@functools.lru_cache(maxsize=1)
def _preset_geometry() -> dict[str, dict[str, Any]]:
    """The ``box``, ``rig`` and ``load`` sections of the default load preset's configuration."""
    cfg = load_config(DEFAULT_LOAD)
    return {k: cfg.section(k) for k in ("box", "rig", "load")}


class Geometry:
    """What the scene needs from the run configuration; a key the run's configuration lacks is the default
    load preset's (``config.DEFAULT_LOAD``)."""

    def __init__(self, meta: Mapping[str, Any]):
        box, rig, load = ({**d, **(meta[k] if isinstance(meta.get(k), Mapping) else {})}
                          for k, d in _preset_geometry().items())
        self.size_ft = tuple(float(box[f"{k}_ft"]) for k in ("length", "width", "height"))
        lp = box["lift_points_ft"]
        self.lift_points_ft = [tuple(float(c) for c in p) for p in (lp.tolist() if hasattr(lp, "tolist") else lp)]
        self.cg_below_centre_ft = float(load["cg_below_centre_ft"])
        self.weight_lb = float(load["weight_lb"])
        self.hook_sep_ft = float(rig["hook_separation_in"]) * units.FT_PER_IN
        self.rear_raise_ft = float(rig["rear_hook_raise_in"]) * units.FT_PER_IN


def _xyz(prefix: str) -> dict:
    return fg.vec(*(slot(prefix + a) for a in "xyz"))


def _quat(prefix: str) -> dict:
    return {a: slot(prefix + a) for a in "xyzw"}


class McapSink(ColumnsSink):
    """Telemetry sink writing ``path`` (MCAP, JSON-encoded channels) and, with ``live`` (foxglove.LiveServer),
    serving every message live; ``path`` None: live only (the file goes to the null device). ``origin``
    (latitude deg, longitude deg, altitude ft of E's origin): a tunnel run's load on the Map panel too."""

    def __init__(self, path: str | Path | None, settings: McapSettings | None = None,
                 slack_threshold_lb: float | None = None, profile: str = "", live: Any = None,
                 origin: tuple[float, float, float] | None = None):
        """``settings`` None: the presets' ``[telemetry.mcap]``; ``slack_threshold_lb`` None: the presets'
        ``telemetry.mavlink.slack_threshold_lb`` (the events channel then says what MAVLink says)."""
        preset = load_settings() if settings is None or slack_threshold_lb is None else None
        if slack_threshold_lb is None:
            slack_threshold_lb = preset.mavlink.slack_threshold_lb
        self.path = Path(os.devnull if path is None else path)
        self.settings = settings or preset.mcap
        self._lock = threading.Lock()
        self._writer: McapFile | None = None
        self._file = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._detector = EventDetector(slack_threshold_lb)
        self._last_flush = time.monotonic()
        self._last = [-math.inf, -math.inf]          # the last row picked for the flat channels, the scene
        self._last_heli_t = -math.inf
        self._layouts: dict = {}
        self._stop = threading.Event()
        self._geom = Geometry({})
        self._profile = profile
        self.messages_written = 0
        self.live = live                              # a foxglove.LiveServer: every message also served live
        self.origin = origin

    # -- plumbing ------------------------------------------------------------
    def _channel(self, topic: str, schema_name: str | None = None, schema: bytes | None = None) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name = schema_name or TOPICS[topic]
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", schema or schema_bytes(name))
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        return cid

    def register_topic(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> None:
        """A channel beyond the standard ones (the monitor's raw MAVLink topics)."""
        with self._lock:
            if self._writer is not None:
                self._channel(topic, schema_name, json.dumps(schema).encode())

    def add(self, topic: str, log_ns: int, msg: Mapping[str, Any], publish_ns: int | None = None) -> None:
        """Append one JSON message (caller holds no lock)."""
        self._add_raw(topic, log_ns, encode_json(msg), publish_ns)

    def _add_raw(self, topic: str, log_ns: int, data: bytes, publish_ns: int | None = None) -> None:
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            self._writer.add_message(self._channel(topic), log_ns, data, log_ns if publish_ns is None else publish_ns)
            self.messages_written += 1
            self._maybe_flush_locked()
        if self.live is not None:
            self.live.log(topic, log_ns, data)

    def _maybe_flush_locked(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= self.settings.flush_interval_s:
            self._writer.flush()      # closes the open chunk, writes it, flushes the file
            self._last_flush = now

    def _timer_loop(self) -> None:
        while not self._stop.wait(self.settings.flush_interval_s / 4):
            with self._lock:
                if self._writer is not None:
                    self._maybe_flush_locked()

    # -- sink interface --------------------------------------------------------
    def open(self, meta: Mapping[str, Any] | None = None) -> None:
        """Create the file, write the header and the run configuration, start the flush timer."""
        meta = dict(meta or {})      # the folder must exist: a log is never put into a folder made for it
        render.warm_up()
        self._file = open(self.path, "wb")
        s = self.settings
        self._writer = McapFile(self._file, chunk_size=s.chunk_size_bytes, compression=s.compression,
                                level=s.compression_level)
        self._writer.start(profile=self._profile, library="conex-jsb")
        self._geom = Geometry(meta.get("config", meta))
        cfg = encode_json(meta)
        with self._lock:
            self._writer.add_metadata("run_config", {"json": cfg.decode()})
        # what encode_json makes of {"config": ..., "conex_jsb_version": ..., "wall_start_unix_ns": ...}
        self._add_raw("/conex/run_config", 0, b'{"config":' + cfg + b',"conex_jsb_version":' + orjson.dumps(__version__)
                      + b',"wall_start_unix_ns":' + str(time.time_ns()).encode() + b"}")
        with self._lock:
            self._writer.flush(uncompressed=True)      # on disk at once; small: stored as it is
            self._last_flush = time.monotonic()
        threading.Thread(target=self._timer_loop, name="mcap-flush", daemon=True).start()

    def _layouts_for(self, cols: Mapping[str, np.ndarray]) -> render.Layouts:
        """The flat channels' layout for this column set (cached), the scene's with and without the helicopter."""
        lay = self._layouts.get(key := tuple(cols))
        if lay is None:
            ctrl = [k for k in cols if k in CONTROLLER_COLUMNS or k.startswith(CONTROLLER_PREFIXES)]
            ac = [k for k in cols if k.startswith("ac_") or k in ("lat_deg", "lon_deg", "alt_ft")]

            def fields(names, **tail) -> dict:
                return {**{k: slot(k) if k in cols else None for k in names}, **tail}

            msgs = [(tp, fields(dialect_fields(m)[1], **tail)) for tp, m, tail in (
                ("/conex/load_state", "CONEX_LOAD_STATE", {}), ("/conex/hook_forces", "CONEX_HOOK_FORCES", {}),
                ("/conex/cable_tensions", "CONEX_CABLE_TENSIONS", {"slack": SLACK}))]
            msgs += [(topic, fields(keys, t_s=slot("t_s"))) for topic, keys in
                     (("/conex/controllers", ctrl), ("/conex/aircraft", ac)) if keys]
            lay = self._layouts[key] = render.Layouts(
                [[(self._channel(tp), m) for tp, m in ms] for ms in (msgs, self._scene_msgs(False),
                                                                     self._scene_msgs(True))], _SLACK_JSON)
        return lay

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples (sink.py), rendered at once straight into the open MCAP chunk (render.py's
        ``emit``); the events of the chunk follow its rows."""
        n = n_rows(columns)
        if n == 0:
            return
        cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        t = cols.setdefault("t_s", np.zeros(n))
        ns = np.rint(t * NS_PER_S).astype(np.int64)
        masks = slack_masks(cols, n, self._detector.slack_threshold_lb)
        flat = self._due(t, 0, self.settings.rate_hz)
        scene = self._due(t, 1, self.settings.scene_rate_hz)
        events = self._detector.chunk(cols, n, masks)
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            lay = self._layouts_for(cols)
            which = np.full((n, 2), -1, dtype=np.int64)
            which[flat, 0] = 0
            vals = np.column_stack([cols[k] for k in lay.names[0]])
            texts = [render.numbers_text(vals if len(flat) == n else vals[flat])]
            rows = np.zeros(0, dtype=np.int64)
            if len(scene):
                values, names, ok = self._scene_values(cols, scene, masks)
                rows = scene[ok]
                for i, tj in zip(rows.tolist(), (ns[rows] / NS_PER_S).tolist()):
                    heli = tj - self._last_heli_t >= 1.0 or tj < self._last_heli_t
                    self._last_heli_t = tj if heli else self._last_heli_t
                    which[i, 1] = 1 + heli
                at = {name: j for j, name in enumerate(names)}
                texts.append(render.numbers_text(values[ok][:, [at[name] for name in lay.names[1]]]))
            n_heli = int((which[:, 1] == 2).sum())
            counts = (len(flat), len(rows) - n_heli, n_heli)
            w = self._writer
            buf = w.reserve(lay.bound(counts))
            ix = np.empty((3, sum(k * m for k, m in zip(counts, lay.n_msgs))), dtype=np.int64)
            txt = np.concatenate(texts)
            end, k = render.emit(lay.kind, lay.a, lay.b, lay.bounds, lay.consts, lay.ch_off, lay.ch_len, ns, which,
                                 masks, txt, np.array([0, len(texts[0])]), np.array([len(n) for n in lay.names]),
                                 w.channel_counts, buf, w.n, ix)
            if self.live is not None:           # the same records, served live: message data after each header
                topic = {c: tp for tp, c in self._channels.items()}
                bounds = np.append(ix[2, :k], end).tolist()
                for j, (c, t_ns_) in enumerate(zip(ix[0, :k].tolist(), ix[1, :k].tolist())):
                    self.live.log(topic[c], t_ns_, buf[bounds[j] + render.HEADER_SIZE:bounds[j + 1]].tobytes())
            w.commit(end, ix[0, :k], ix[1, :k], ix[2, :k])
            self.messages_written += k
            self._maybe_flush_locked()
        for i, kind, text in events:            # rare: the plain way, after the chunk's rows
            self.event(float(t[i]), kind, text)
        fix, at = None, scene.tolist()          # the Map panel's fix: a flight's aircraft at the scene rate,
        if "lat_deg" in cols:
            fix = [cols["lat_deg"], cols["lon_deg"], *(cols.get(k, np.zeros(n)) for k in ("alt_ft", "ac_psi_deg"))]
        elif self.origin is not None and "x_ft" in cols:    # a tunnel run's load (E at the origin) once a second
            fix = [*place(cols["x_ft"], cols["y_ft"], cols["z_ft"], self.origin), cols.get("psi_deg", np.zeros(n))]
            at = np.flatnonzero(which[:, 1] == 2).tolist()  # (the helicopter's rows: it stays within feet)
        for i in at if fix is not None else ():
            lat, lon, alt, psi = (float(c[i]) for c in fix)
            if math.isfinite(lat) and math.isfinite(lon):
                self.add("/location", int(ns[i]), fg.location_fix(int(ns[i]), lat, lon, alt * M_PER_FT, psi))

    def _due(self, t: np.ndarray, which: int, hz: float) -> np.ndarray:
        """Rows due at ``hz`` of simulation time (0: every row) after the last one picked (``_last[which]``,
        updated; the flat channels also restart when time goes back)."""
        if not hz:
            return np.arange(len(t))
        last, keep = self._last[which], []
        for i, ti in enumerate(t.tolist()):
            if ti - last >= 0.999999 / hz or (which == 0 and ti < last):
                last = ti
                keep.append(i)
        self._last[which] = last
        return np.array(keep, dtype=np.int64)

    def event(self, t_s: float, kind: str, text: str) -> None:
        """``/conex/events`` (conex.Event) and its copy for Foxglove's Log panel, ``/log`` (foxglove.Log)."""
        ns = int(round(t_s * NS_PER_S))
        self.add("/conex/events", ns, {"t_s": float(t_s), "kind": kind if kind in EVENT_KINDS else "other",
                                       "text": str(text)})
        self.add("/log", ns, fg.log_message(ns, kind, text))

    def close(self) -> None:
        self._stop.set()                      # the timer thread ends on its own (not waited for: joining
        with self._lock:                      # a sleeping thread cost up to ms); the lock keeps it off the file
            if self._writer is not None:
                self._writer.finish()
                self._writer = None
            if self._file is not None:
                self._file.close()
                self._file = None
        if self.live is not None:
            self.live.close()
            self.live = None

    def _scene_values(self, cols: Mapping[str, np.ndarray], rows: np.ndarray, masks: np.ndarray
                      ) -> tuple[np.ndarray, list[str], np.ndarray]:
        """The scene's numbers for ``rows`` (k x n, lengths in m; render.scene_rows), the slot of each column
        (``_scene_msgs``), and which rows have a finite pose (the others draw no scene)."""
        g, k, host = self._geom, len(rows), "hook_fwd_x_ft" in cols     # host flights: the hooks from the sample
        inp = np.empty((k, len(SCENE_INPUTS)))
        for j, name in enumerate(SCENE_INPUTS):
            name = "hook_fwd_y_ft" if host and name == "y_hook_fwd_ft" else name
            inp[:, j] = cols[name][rows] if name in cols else (math.nan if host and name.startswith("hook") else 0.0)
        if not host:                                 # the tunnel rig
            inp[:, 9:12] = (-g.hook_sep_ft, 0.0, -g.rear_raise_ft)
        inp[:, [0, 1, 2, 15, 16, 17]] *= 1.0 / units.DEG_PER_RAD
        lift = np.array(g.lift_points_ft, dtype=float).reshape(-1, 3) + [0.0, 0.0, -g.cg_below_centre_ft]
        out = np.empty((k, 20 + 8 * len(lift)))
        render.scene_rows(inp, masks[rows], lift, g.weight_lb, bool(has_aircraft(cols) and "ac_x_ft" in cols),
                          M_PER_FT, out)
        names = [f"{p}{a}" for p, n in (("cg_", 3), ("q_", 4), ("ac_", 3), ("aq_", 4), ("fwd_", 3), ("rear_", 3))
                 for a in "xyzw"[:n]]
        names += [f"c{c}_end_{a}" for c in range(len(lift)) for a in "xyz"]
        return out, names + [f"c{c}_{a}" for c in range(len(lift)) for a in "rgbaw"], np.isfinite(inp[:, :6]).all(1)

    def _scene_msgs(self, heli: bool) -> list[tuple[str, dict]]:
        """The /tf and /scene messages of a row, their numbers as slots (``_scene_values``)."""
        g, m = self._geom, M_PER_FT

        def tf(parent, child, trans, rot):
            return ("/tf", {"timestamp": _STAMP, "parent_frame_id": parent, "child_frame_id": child,
                            "translation": trans, "rotation": dict(rot)})

        lines = [fg.line([_xyz("rear_" if c < 2 else "fwd_"), _xyz(f"c{c}_end_")],
                         {a: slot(f"c{c}_{a}") for a in "rgba"}, slot(f"c{c}_w")) for c in range(len(g.lift_points_ft))]
        ents = [fg.entity(_STAMP, "load", "container", cubes=[{
                    "pose": fg.pose((0.0, 0.0, -g.cg_below_centre_ft * m)), "size": fg.vec(*(v * m for v in g.size_ft)),
                    "color": fg.color(0.8, 0.55, 0.2, 0.9)}]),
                fg.entity(_STAMP, "ned", "cables", lines=lines, spheres=[
                    {"pose": fg.pose(_xyz(h)),
                     "size": fg.vec(0.6 * m, 0.6 * m, 0.6 * m), "color": fg.color(0.9, 0.9, 0.9, 1.0)}
                    for h in ("fwd_", "rear_")])]
        if heli:     # a schematic tandem-rotor outline in the aircraft frame (x fwd, z down), origin between the hooks
            top = [(26, -6, -0.5), (26, 6, -0.5), (-25, 6, -0.5), (-25, -6, -0.5)]
            side = [(26, 0, 0), (29, 0, -5), (26, 0, -11), (-19, 0, -12), (-25, 0, -17), (-28, 0, -17), (-25, 0, 0)]
            grey = fg.color(0.3, 0.5, 0.35, 1.0)
            discs = [{"pose": fg.pose((x * m, 0.0, z * m)), "size": fg.vec(60.0 * m, 60.0 * m, 0.3 * m),
                      "bottom_scale": 1.0, "top_scale": 1.0, "color": fg.color(0.5, 0.5, 0.5, 0.25)}
                     for x, z in ((20.0, -15.0), (-20.0, -19.0))]
            ents.append(fg.entity(_STAMP, "aircraft", "helicopter", cylinders=discs, lines=[
                fg.line([tuple(c * m for c in p) for p in pts], grey, 0.2 * m, kind=1) for pts in (top, side)]))
        return [tf("world", "ned", fg.vec(0, 0, 0), fg.NED_IN_WORLD), tf("ned", "load", _xyz("cg_"), _quat("q_")),
                tf("ned", "aircraft", _xyz("ac_"), _quat("aq_")), ("/scene", {"deletions": [], "entities": ents})]
