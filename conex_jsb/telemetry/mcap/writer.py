"""McapSink: the run as an MCAP file that Foxglove opens, written as it goes.

Crash safety: the open chunk is closed and the file flushed to the operating
system at least every ``flush_interval_s`` of wall-clock time, by ``write_columns``
when it notices and by a timer thread when the simulation is busy elsewhere.
A process killed with SIGKILL loses at most that much; ``conex-jsb log
recover`` turns the remains into a well-formed file.
"""
from __future__ import annotations

import functools
import json
import math
import os
import stat
import threading
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import orjson

from ... import units
from ...outfile import json_safe
from ..settings import McapSettings, load_settings
from ..sink import CONTROLLER_COLUMNS, EVENT_KINDS, ColumnsSink, EventDetector, has_aircraft, n_rows, slack_masks
from . import foxglove as fg
from . import render
from .chunkfile import McapFile
from .schemas import CABLE_FIELDS, HOOK_FIELDS, LOAD_STATE_FIELDS, TOPICS, schema_bytes

NS_PER_S = 1_000_000_000


def _config_json(tree: Any) -> bytes:
    """Compact JSON of a run configuration, straight from orjson in the usual case (numbers exact, NaN and
    infinities null, arrays lists, keys str); odd values the tolerant way."""
    try:
        return orjson.dumps(tree, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS)
    except TypeError:
        return orjson.dumps(json_safe(tree), default=str)


def encode_json(msg: Mapping[str, Any]) -> bytes:
    """Compact JSON (orjson: the same numbers ``json`` writes, shortest
    round trip); NaN and infinities (not JSON) become null."""
    try:
        return orjson.dumps(msg, option=orjson.OPT_SERIALIZE_NUMPY)
    except TypeError:                     # odd keys or values: the tolerant way
        return orjson.dumps(json_safe(msg), default=str)


@functools.lru_cache(maxsize=1)
def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("conex-jsb")
    except PackageNotFoundError:
        return "unknown"


def _set_aside(path: Path) -> Path | None:
    """An old log at ``path`` (a plain file, one link) renamed to a hidden
    name beside it, to be deleted later: truncating it where it is frees its
    cached pages at once (up to ~6 ms for a 7 MB log), on the simulation's
    time. None when there is none (or it cannot be moved: then ``open``
    truncates it as usual)."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        return None
    aside = path.with_name(f".{path.name}.replaced-{os.getpid()}-{time.monotonic_ns()}")
    try:
        os.rename(path, aside)
    except OSError:
        return None
    return aside


def t_ns(t_s: float) -> int:
    return int(round(t_s * NS_PER_S))


#: The scene's inputs per row (render.scene_leaves' columns): column, value
#: when absent, whether deg -> rad. Hooks 6-11 are set by the caller.
_SCENE_INPUTS = (
    ("phi_deg", 0.0, True), ("theta_deg", 0.0, True), ("psi_deg", 0.0, True),
    ("x_ft", 0.0, False), ("y_ft", 0.0, False), ("z_ft", 0.0, False),
    ("", 0.0, False), ("y_hook_fwd_ft", 0.0, False), ("", 0.0, False),
    ("", 0.0, False), ("", 0.0, False), ("", 0.0, False),
    ("ac_x_ft", 0.0, False), ("ac_y_ft", 0.0, False), ("ac_z_ft", 0.0, False),
    ("ac_phi_deg", 0.0, True), ("ac_theta_deg", 0.0, True), ("ac_psi_deg", 0.0, True),
    ("T1_lb", 0.0, False), ("T2_lb", 0.0, False), ("T3_lb", 0.0, False), ("T4_lb", 0.0, False),
)


#: Foxglove's 3D panel works in metres: the scene's lengths (computed in ft) are drawn in m.
M_PER_FT = units.from_internal(1.0, "m")


@functools.lru_cache(maxsize=8)
def _length_leaves(n_leaves: int) -> np.ndarray:
    """Which of the scene's leaves (``_scene_leaves``' order) are lengths: the c.g., the aircraft's place,
    per cable the hook, the lift point and the thickness, the two hooks (not the quaternions, colours)."""
    n_lift = (n_leaves - 20) // 11
    mask = [True] * 3 + [False] * 4 + [True] * 3 + [False] * 4
    mask += ([True] * 6 + [False] * 4 + [True]) * n_lift + [True] * 6
    assert len(mask) == n_leaves
    return np.array(mask)


_SLACK_JSON = [("[" + ",".join("true" if m & (1 << b) else "false" for b in range(4)) + "]").encode()
               for m in range(16)]
_NO_TEXT = np.zeros(1, dtype=np.uint8)


class Geometry:
    """What the scene needs from the run configuration (defaults: MODEL.md)."""

    def __init__(self, meta: Mapping[str, Any]):
        box = meta.get("box", {}) if isinstance(meta.get("box"), Mapping) else {}
        rig = meta.get("rig", {}) if isinstance(meta.get("rig"), Mapping) else {}
        load = meta.get("load", {}) if isinstance(meta.get("load"), Mapping) else {}
        self.size_ft = (float(box.get("length_ft", 8.0)), float(box.get("width_ft", 6.0)),
                        float(box.get("height_ft", 6.0)))
        lp = box.get("lift_points_ft", [[-4, -3, -3], [-4, 3, -3], [4, 3, -3], [4, -3, -3]])
        self.lift_points_ft = [tuple(float(c) for c in p) for p in (lp.tolist() if hasattr(lp, "tolist") else lp)]
        self.cg_below_centre_ft = float(load.get("cg_below_centre_ft", 0.0))
        self.weight_lb = float(load.get("weight_lb", 2000.0))
        self.hook_sep_ft = float(rig.get("hook_separation_in", 160.0)) * units.FT_PER_IN
        self.rear_raise_ft = float(rig.get("rear_hook_raise_in", 26.0)) * units.FT_PER_IN


class McapSink(ColumnsSink):
    """Telemetry sink writing ``path`` (MCAP, JSON-encoded channels) and, with ``live`` (live.LiveServer),
    serving every message live; ``path`` None: live only (the file goes to the null device)."""

    def __init__(self, path: str | Path | None, settings: McapSettings | None = None, slack_threshold_lb: float = 1.0,
                 profile: str = "", live: Any = None):
        self.path = Path(os.devnull if path is None else path)
        self.settings = settings or load_settings().mcap
        self._lock = threading.Lock()
        self._writer: McapFile | None = None
        self._file = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seqc = np.zeros(8, dtype=np.int64)      # next sequence number, per channel id
        self._detector = EventDetector(slack_threshold_lb)
        self._last_flush = time.monotonic()
        self._last_scene_t = -math.inf
        self._last_heli_t = -math.inf
        self._last_log_t = -math.inf
        self._templates: dict = {}
        self._key_cache: dict = {}
        self._stop = threading.Event()
        self._timer: threading.Thread | None = None
        self._geom = Geometry({})
        self._profile = profile
        self._stale: Path | None = None
        self.messages_written = 0
        self.live = live                              # a live.LiveServer: every message also served live

    # -- plumbing ------------------------------------------------------------
    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name = TOPICS[topic]
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", schema_bytes(name))
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
            self._grow_seq(cid)
        return cid

    def _grow_seq(self, cid: int) -> None:
        if cid >= len(self._seqc):
            self._seqc = np.concatenate((self._seqc, np.zeros(cid + 8, dtype=np.int64)))

    def register_topic(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> None:
        """A channel beyond the standard ones (the monitor's raw MAVLink topics)."""
        with self._lock:
            if topic in self._channels or self._writer is None:
                return
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schemas[schema_name] = self._writer.register_schema(
                    schema_name, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = cid = self._writer.register_channel(topic, "json", sid)
            self._grow_seq(cid)

    def add(self, topic: str, log_ns: int, msg: Mapping[str, Any], publish_ns: int | None = None) -> None:
        """Append one JSON message (caller holds no lock)."""
        self._add_raw(topic, log_ns, encode_json(msg), publish_ns)

    def _add_raw(self, topic: str, log_ns: int, data: bytes, publish_ns: int | None = None) -> None:
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            cid = self._channel(topic)
            seq = int(self._seqc[cid])
            self._seqc[cid] = seq + 1
            self._writer.add_message(cid, log_ns, data, log_ns if publish_ns is None else publish_ns, seq)
            self.messages_written += 1
            self._maybe_flush_locked()
        if self.live is not None:
            self.live.log(topic, log_ns, data)

    def _maybe_flush_locked(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_flush >= self.settings.flush_interval_s:
            self._writer.flush()      # closes the open chunk, writes it, flushes the file
            self._last_flush = now

    def _timer_loop(self) -> None:
        self._drop_stale()                    # the old log's pages are freed here, not on the simulation's time
        period = self.settings.flush_interval_s
        while not self._stop.wait(period / 4):
            with self._lock:
                if self._writer is not None:
                    self._maybe_flush_locked()

    # -- sink interface --------------------------------------------------------
    def open(self, meta: Mapping[str, Any] | None = None) -> None:
        """Create the file, write the header and the run configuration, start the flush timer."""
        meta = dict(meta or {})      # the folder must exist: a log is never put into a folder made for it
        render.warm_up()
        self._stale = _set_aside(self.path)       # None for the null device (not a regular file)
        self._file = open(self.path, "wb")
        self._writer = McapFile(self._file, chunk_size=self.settings.chunk_size_bytes,
                                compression=self.settings.compression, level=self.settings.compression_level)
        self._writer.start(profile=self._profile, library="conex-jsb")
        self._geom = Geometry(meta.get("config", meta))
        cfg = _config_json(meta)
        with self._lock:
            self._writer.add_metadata("run_config", {"json": cfg.decode()})
        # what encode_json makes of {"config": ..., "conex_jsb_version": ..., "wall_start_unix_ns": ...}
        self._add_raw("/conex/run_config", 0, b'{"config":' + cfg + b',"conex_jsb_version":' + orjson.dumps(_version())
                      + b',"wall_start_unix_ns":' + str(time.time_ns()).encode() + b"}")
        with self._lock:
            self._writer.flush(uncompressed=True)      # on disk at once; small: stored as it is
            self._last_flush = time.monotonic()
        self._timer = threading.Thread(target=self._timer_loop, name="mcap-flush", daemon=True)
        self._timer.start()

    def _drop_stale(self) -> None:
        if self._stale is not None:
            try:
                os.unlink(self._stale)
            except OSError:
                pass
            self._stale = None

    def _keys_for(self, sample: Mapping[str, float]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Controller and aircraft keys of this sample (cached per key set)."""
        sig = (len(sample), next(reversed(sample), None)) if sample else (0, None)
        cached = self._key_cache.get(sig)
        if cached is None:
            ctrl = tuple(k for k in sample if k in CONTROLLER_COLUMNS or k.startswith(("ach_", "clc_")))
            ac = tuple(k for k in sample if k.startswith("ac_") or k in ("lat_deg", "lon_deg", "alt_ft"))
            cached = self._key_cache[sig] = (ctrl, ac)
        return cached

    def _flat_layout(self, keys_ctrl: tuple[str, ...], keys_ac: tuple[str, ...], present
                     ) -> tuple[render.Layout, list[str]]:
        """The flat channels of one row as one layout (cached per column
        set): its numbers, in order, are the float columns returned (the
        ``t_s`` tails of controllers and aircraft use ``t``); then the slack flags."""
        key = ("flat", keys_ctrl, keys_ac, tuple(k for k in LOAD_STATE_FIELDS + HOOK_FIELDS + CABLE_FIELDS
                                                 if k in present))
        cached = self._templates.get(key)
        if cached is not None:
            return cached
        cols: list[str] = []

        def slot(name: str) -> render.Slot:
            if name not in cols:
                cols.append(name)
            return render.Slot(cols.index(name))

        def fields(names, **tail) -> list:
            return render.pieces({**{k: slot(k) if k in present else None for k in names}, **tail})

        msgs = [("/conex/load_state", fields(LOAD_STATE_FIELDS)), ("/conex/hook_forces", fields(HOOK_FIELDS)),
                ("/conex/cable_tensions", fields(CABLE_FIELDS, slack=render.Slot(render.SLACK)))]
        for topic, keys in (("/conex/controllers", keys_ctrl), ("/conex/aircraft", keys_ac)):
            if keys:
                msgs.append((topic, fields(keys, t_s=slot("\0t"))))
        cached = self._templates[key] = (render.Layout([(self._channel(tp), m) for tp, m in msgs]), cols)
        return cached

    def _scene_layout(self, n_leaves: int, heli: bool) -> render.Layout:
        """The scene's messages as a layout: leaf k is number k, then the stamp's sec and nsec."""
        key = ("scene-layout", n_leaves, heli)
        cached = self._templates.get(key)
        if cached is None:
            vals = [render.Slot(k) for k in range(n_leaves)] + [render.Slot(render.SEC), render.Slot(render.NSEC)]
            cached = self._templates[key] = render.Layout(
                [(self._channel(topic), render.pieces(msg)) for topic, msg in self._scene_msgs(vals, heli)])
        return cached

    def _layouts(self, flat: render.Layout | None, n_leaves: int | None) -> render.Layouts:
        key = ("layouts", id(flat), n_leaves)
        cached = self._templates.get(key)
        if cached is None:
            scene = [None, None] if n_leaves is None else [self._scene_layout(n_leaves, h) for h in (False, True)]
            cached = self._templates[key] = render.Layouts([flat] + scene, _SLACK_JSON)
        return cached

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples (sink.py), rendered at once straight into the open MCAP chunk (render.py's
        ``emit``: orjson formats the numbers of all rows in one call, one compiled loop writes the records);
        the events of the chunk follow its rows."""
        n = n_rows(columns)
        if n == 0:
            return
        cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        t = cols["t_s"] if "t_s" in cols else np.zeros(n)
        ns = np.rint(t * NS_PER_S).astype(np.int64)
        masks = slack_masks(cols, n, self._detector.slack_threshold_lb)
        sel = self._due_rows(t, "_last_log_t", self.settings.rate_hz, "log")
        scene_rows = self._due_rows(t, "_last_scene_t", self.settings.scene_rate_hz, "scene")
        events = self._detector.chunk(cols, n, masks)
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            flat, ftxt, m_flat = None, _NO_TEXT, 0
            flat_row = np.zeros(n, dtype=np.bool_)
            if len(sel):
                ctrl_keys, ac_keys = self._keys_for(cols)
                flat, names = self._flat_layout(ctrl_keys, ac_keys, cols.keys())
                every = len(sel) == n                  # rate_hz = 0: no row picking, no copies per column
                vals = np.empty((len(sel), len(names)))
                for j, c in enumerate(names):
                    col = t if c == "\0t" else cols[c]
                    vals[:, j] = col if every else col[sel]
                ftxt = render.numbers_text(vals)
                m_flat = len(names)
                flat_row[sel] = True
            scene_kind = np.full(n, -1, dtype=np.int8)
            stxt, m_scene, n_leaves, n_heli, n_scene = _NO_TEXT, 0, None, 0, 0
            if len(scene_rows):
                leaves, ok = self._scene_leaf_matrix(cols, scene_rows, masks)
                rows = scene_rows[ok]
                heli = np.zeros(len(rows), dtype=np.int8)
                for j, tj in enumerate((ns[rows] / NS_PER_S).tolist()):
                    if tj - self._last_heli_t >= 1.0 or tj < self._last_heli_t:
                        self._last_heli_t = tj
                        heli[j] = 1
                scene_kind[rows] = heli
                m_scene = n_leaves = leaves.shape[1]
                stxt = render.numbers_text(leaves[ok])
                n_scene, n_heli = len(rows), int(heli.sum())
            lay = self._layouts(flat, n_leaves)
            w = self._writer
            n_msgs = sum(len(lo.messages) * k for lo, k in zip(lay.layouts, (len(sel), n_scene - n_heli, n_heli))
                         if lo is not None)
            buf = w.reserve(lay.bound((len(sel), n_scene - n_heli, n_heli)))
            ix = np.empty((3, n_msgs), dtype=np.int64)
            end, k = render.emit(lay.kind, lay.a, lay.b, lay.bounds, lay.consts, lay.ch_off, lay.ch_len, ns,
                                 flat_row, scene_kind, masks, ftxt, m_flat, stxt, m_scene, self._seqc, buf, w.n,
                                 ix[0], ix[1], ix[2])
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
        if "lat_deg" in cols and len(scene_rows):    # host flights: the Map panel's fix, at the scene rate
            for i in scene_rows.tolist():
                lat, lon = float(cols["lat_deg"][i]), float(cols["lon_deg"][i])
                if math.isfinite(lat) and math.isfinite(lon):
                    alt, psi = (float(cols[k][i]) if k in cols else 0.0 for k in ("alt_ft", "ac_psi_deg"))
                    self.add("/location", int(ns[i]), fg.location_fix(int(ns[i]), lat, lon, alt * M_PER_FT, psi))

    def _due_rows(self, t: np.ndarray, attr: str, hz: float, what: str) -> np.ndarray:
        """Rows due at ``hz`` of simulation time (0: every row) after the last
        one written (``self.<attr>``, updated): the test ``write`` makes per
        row (``log`` also restarts when time goes back)."""
        if not hz:
            return np.arange(len(t))
        thr = 0.999999 / hz if what == "log" else 1.0 / hz * 0.999999
        keep = np.empty(len(t), dtype=np.int64)
        k, last = render.due_rows(np.ascontiguousarray(t, dtype=float), float(getattr(self, attr)), thr,
                                  what == "log", keep)
        setattr(self, attr, last)
        return keep[:k]

    @staticmethod
    def _event_msg(t_s: float, kind: str, text: str) -> dict:
        return {"t_s": float(t_s), "kind": kind if kind in EVENT_KINDS else "other",
                "text": str(text)}

    def event(self, t_s: float, kind: str, text: str) -> None:
        """``/conex/events`` (conex.Event) and its copy for Foxglove's Log panel, ``/log`` (foxglove.Log)."""
        ns = t_ns(t_s)
        self.add("/conex/events", ns, self._event_msg(t_s, kind, text))
        self.add("/log", ns, fg.log_message(ns, kind, text))

    def close(self) -> None:
        self._stop.set()                      # the timer thread ends on its own (not waited for: joining
        self._timer = None                    # a sleeping thread cost up to ms); the lock keeps it off the file
        with self._lock:
            if self._writer is not None:
                self._writer.finish()
                self._writer = None
            if self._file is not None:
                self._file.close()
                self._file = None
        self._drop_stale()
        if self.live is not None:
            self.live.close()
            self.live = None

    def _scene_leaf_matrix(self, cols: Mapping[str, np.ndarray], rows: np.ndarray, masks: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
        """``_scene_leaves`` of each of ``rows`` at once (k x leaves), and
        which rows have a finite pose (the others draw no scene)."""
        g = self._geom
        k = len(rows)

        def col(name: str, default: float) -> np.ndarray:
            c = cols.get(name)
            return np.full(k, default) if c is None else c[rows]

        d = 1.0 / units.DEG_PER_RAD
        inp = np.empty((k, 22))
        for j, (name, default, scale) in enumerate(_SCENE_INPUTS):
            if name == "y_hook_fwd_ft" and "hook_fwd_x_ft" in cols:
                name = "hook_fwd_y_ft"
            c = cols.get(name)
            inp[:, j] = (default if c is None else c[rows]) * (d if scale else 1.0)
        if "hook_fwd_x_ft" in cols:                  # the hooks from the sample (host flights)
            for j, name in ((6, "hook_fwd_x_ft"), (8, "hook_fwd_z_ft"), (9, "hook_rear_x_ft"),
                            (10, "hook_rear_y_ft"), (11, "hook_rear_z_ft")):
                inp[:, j] = cols[name][rows] if name in cols else math.nan
            if "hook_fwd_y_ft" not in cols:
                inp[:, 7] = math.nan
        else:                                        # the tunnel rig
            inp[:, 6], inp[:, 8] = 0.0, 0.0
            inp[:, 9], inp[:, 10], inp[:, 11] = -g.hook_sep_ft, 0.0, -g.rear_raise_ft
        lift = np.array(g.lift_points_ft, dtype=float).reshape(-1, 3)
        out = np.empty((k, 14 + 11 * len(lift) + 6))
        ok = np.empty(k, dtype=np.bool_)
        render.scene_leaves(inp, np.ascontiguousarray(masks[rows], dtype=np.int64), lift,
                            np.array([0.0, 0.0, -g.cg_below_centre_ft]), g.weight_lb,
                            bool(has_aircraft(cols) and "ac_x_ft" in cols), out, ok)
        out[:, _length_leaves(out.shape[1])] *= M_PER_FT
        return out, ok

    def _scene_msgs(self, vals: list, heli: bool) -> list[tuple[str, dict]]:
        """The /tf and /scene messages from ``vals`` = the leaves + [sec, nsec]."""
        g = self._geom
        it = iter(vals)
        nx = lambda k: [next(it) for _ in range(k)]  # noqa: E731
        stamp = {"sec": vals[-2], "nsec": vals[-1]}

        def tf(parent, child, trans, rot):
            return {"timestamp": dict(stamp), "parent_frame_id": parent, "child_frame_id": child,
                    "translation": fg.vec(*trans), "rotation": dict(rot)}

        def quat():
            x, y, z, w = nx(4)
            return {"x": x, "y": y, "z": z, "w": w}

        def ent(*a, **k):
            e = fg.entity(0, *a, **k)
            e["timestamp"] = dict(stamp)
            return e

        cg = nx(3)
        q_load = quat()
        ac_pos = nx(3)
        ac_q = quat()
        out = [("/tf", tf("world", "ned", (0, 0, 0), fg.NED_IN_WORLD)), ("/tf", tf("ned", "load", cg, q_load)),
               ("/tf", tf("ned", "aircraft", ac_pos, ac_q))]
        lines = []
        for _ in g.lift_points_ft:
            hook, end, col, (thick,) = nx(3), nx(3), nx(4), nx(1)
            lines.append(fg.line([hook, end], fg.color(*col), thick))
        fwd, rear = nx(3), nx(3)
        m = M_PER_FT
        c_off_m = (0.0, 0.0, -g.cg_below_centre_ft * m)
        container = ent("load", "container", cubes=[{
            "pose": fg.pose(c_off_m), "size": fg.vec(*(v * m for v in g.size_ft)),
            "color": fg.color(0.8, 0.55, 0.2, 0.9)}])
        cables = ent("ned", "cables", lines=lines, spheres=[
            {"pose": fg.pose(h), "size": fg.vec(0.6 * m, 0.6 * m, 0.6 * m), "color": fg.color(0.9, 0.9, 0.9, 1.0)}
            for h in (fwd, rear)])
        ents = [container, cables]
        if heli:
            h = self._helicopter(0)
            h["timestamp"] = dict(stamp)
            ents.append(h)
        out.append(("/scene", {"deletions": [], "entities": ents}))
        return out

    _HELI = None

    def _helicopter(self, ns: int) -> dict:
        """A schematic tandem-rotor outline in the aircraft frame (x fwd, y right, z down; given in ft, drawn in m):
        fuselage plan and side view, two rotor discs. Origin between the hooks."""
        if McapSink._HELI is None:
            top = [(26, -6, -0.5), (26, 6, -0.5), (-25, 6, -0.5), (-25, -6, -0.5)]
            side = [(26, 0, 0), (29, 0, -5), (26, 0, -11), (-19, 0, -12), (-25, 0, -17), (-28, 0, -17),
                    (-25, 0, 0)]
            McapSink._HELI = (top, side)
        top, side = McapSink._HELI
        m = M_PER_FT                                   # drawn in metres
        top, side = ([tuple(c * m for c in p) for p in pts] for pts in (top, side))
        grey = fg.color(0.3, 0.5, 0.35, 1.0)
        discs = [{"pose": fg.pose((x * m, 0.0, z * m)), "size": fg.vec(60.0 * m, 60.0 * m, 0.3 * m), "bottom_scale": 1.0,
                  "top_scale": 1.0, "color": fg.color(0.5, 0.5, 0.5, 0.25)} for x, z in ((20.0, -15.0), (-20.0, -19.0))]
        return fg.entity(ns, "aircraft", "helicopter", lines=[fg.line(top, grey, 0.2 * m, kind=1),
                                                               fg.line(side, grey, 0.2 * m, kind=1)],
                         cylinders=discs)
