"""McapSink: the run as an MCAP file that Foxglove opens, written as it goes.

Crash safety: the open chunk is closed and the file flushed to the operating
system at least every ``flush_interval_s`` of wall-clock time, by ``write``
when it notices and by a timer thread when the simulation is busy elsewhere.
A process killed with SIGKILL loses at most that much; ``conex-jsb log
recover`` turns the remains into a well-formed file.
"""
from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from mcap.writer import CompressionType, Writer

from ... import units
from ..settings import McapSettings, load_settings
from ..sink import CONTROLLER_COLUMNS, EventDetector, has_aircraft, n_rows, rows_of, slack_masks, value
from . import foxglove as fg
from .schemas import CABLE_FIELDS, HOOK_FIELDS, LOAD_STATE_FIELDS, TOPICS, schema_bytes

NS_PER_S = 1_000_000_000
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def _clean(v: Any) -> Any:
    """JSON has no NaN or infinity: they become null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _jsonable(tree: Any) -> Any:
    if isinstance(tree, Mapping):
        return {str(k): _jsonable(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_jsonable(v) for v in tree]
    if hasattr(tree, "tolist"):
        return _jsonable(tree.tolist())
    if isinstance(tree, float):
        return _clean(tree)
    if isinstance(tree, (int, str, bool)) or tree is None:
        return tree
    return str(tree)


_ENCODE = json.JSONEncoder(separators=(",", ":"), allow_nan=True).encode


def encode_json(msg: Mapping[str, Any]) -> bytes:
    """Compact JSON; NaN and infinities (not JSON) become null."""
    text = _ENCODE(msg)
    if "NaN" in text or "Infinity" in text:
        text = json.dumps(_jsonable(msg), separators=(",", ":"), allow_nan=False)
    return text.encode()


def t_ns(t_s: float) -> int:
    return int(round(t_s * NS_PER_S))


#: The MCAP Message record's fixed part: opcode, record length, channel id,
#: sequence, log time, publish time (little endian, packed; the MCAP spec).
_MSG_HEADER = np.dtype([("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("seq", "<u4"),
                        ("log", "<u8"), ("pub", "<u8")])
_OP_MESSAGE = 0x05


class BulkWriter(Writer):
    """The mcap library's Writer plus ``add_messages``: a whole batch of
    messages appended to the open chunk in one go (records built with numpy,
    joined once), with the same chunk, message-index and statistics
    bookkeeping ``add_message`` does one message at a time. Relies on the
    Writer's private state (mcap 1.x); the tests read every log back with the
    mcap library's reader, so a change there shows."""

    def add_messages(self, channel_ids: np.ndarray, log_ns: np.ndarray, datas: list[bytes],
                     seqs: np.ndarray) -> None:
        n = len(datas)
        if n == 0:
            return
        cb = getattr(self, "_Writer__chunk_builder", None)
        st = getattr(self, "_Writer__statistics", None)
        if cb is None or st is None:          # no chunking: one at a time
            for c, t, d, q in zip(channel_ids.tolist(), log_ns.tolist(), datas, seqs.tolist()):
                self.add_message(c, t, d, t, q)
            return
        lens = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        hdr = np.empty(n, dtype=_MSG_HEADER)
        hdr["op"] = _OP_MESSAGE
        hdr["len"] = lens + 22
        hdr["channel"] = channel_ids
        hdr["seq"] = seqs
        hdr["log"] = log_ns
        hdr["pub"] = log_ns
        hb = hdr.tobytes()
        w = _MSG_HEADER.itemsize
        parts: list[bytes] = [None] * (2 * n)  # type: ignore[list-item]
        parts[0::2] = [hb[i:i + w] for i in range(0, n * w, w)]
        parts[1::2] = datas
        base = cb.record_writer.count
        offsets = base + np.concatenate(([0], np.cumsum(lens + w)[:-1]))
        t_min, t_max = int(log_ns.min()), int(log_ns.max())
        if st.message_count == 0:
            st.message_start_time = t_min
        else:
            st.message_start_time = min(t_min, st.message_start_time)
        st.message_end_time = max(t_max, st.message_end_time)
        st.message_count += n
        if cb.num_messages == 0:
            cb.message_start_time = t_min
        else:
            cb.message_start_time = min(cb.message_start_time, t_min)
        cb.message_end_time = max(cb.message_end_time, t_max)
        cb.num_messages += n
        cl, tl, ol = channel_ids.tolist(), log_ns.tolist(), offsets.tolist()
        from mcap.records import MessageIndex

        for cid in set(cl):
            cnt = cl.count(cid)
            st.channel_message_counts[cid] += cnt
            mi = cb.message_indices.get(cid)
            if not mi:
                mi = cb.message_indices[cid] = MessageIndex(channel_id=cid, records=[])
            if cnt == n:
                mi.records.extend(zip(tl, ol))
            else:
                mi.records.extend((t, o) for c, t, o in zip(cl, tl, ol) if c == cid)
        cb.record_writer.write(b"".join(parts))
        self._Writer__maybe_finalize_chunk()


def _json_key(k: str) -> str:
    return json.dumps(k).replace("%", "%%")


class _FlatTemplate:
    """A flat channel's JSON for a whole chunk of rows in one ``%`` formatting:
    one template per row (``%r`` of a Python float is the JSON number ``json``
    writes; absent columns are a constant null), rows separated by newlines
    (never inside compact JSON), split once."""

    def __init__(self, fields: tuple[str, ...], present, tail: str = ""):
        parts, self.cols = [], []
        for k in fields:
            if k in present:
                parts.append(f"{_json_key(k)}:%r")
                self.cols.append(k)
            else:
                parts.append(f"{_json_key(k)}:null")
        self.fields = fields
        self.tail = tail
        self.row = "{" + ",".join(parts) + tail + "}"

    def encode(self, columns, sel: np.ndarray, extra_args: list | None = None,
               slow=None) -> list[bytes]:
        """``extra_args``: one more argument per row (the tail's %s); ``slow(i)``
        the message of row i as a dict, for rows holding NaN or infinity
        (not JSON: those go through ``encode_json``)."""
        k = len(sel)
        vals = np.column_stack([columns[c][sel] for c in self.cols]) if self.cols else np.zeros((k, 0))
        rows = vals.tolist()
        if extra_args is None:
            flat = [v for r in rows for v in r]
        else:
            flat = []
            for r, a in zip(rows, extra_args):
                flat.extend(r)
                flat.append(a)
        datas = ("\n".join([self.row] * k) % tuple(flat)).encode().split(b"\n")
        if self.cols:
            bad = np.flatnonzero(~np.isfinite(vals).all(axis=1))
            for j in bad.tolist():
                datas[j] = encode_json(slow(j))
        return datas


_SLACK_JSON = ["[" + ",".join("true" if m & (1 << b) else "false" for b in range(4)) + "]" for m in range(16)]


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

    def hooks_e(self, s: Mapping[str, float]):
        """Forward and rear hook in E: from the sample when it carries them
        (hook_fwd_x_ft ... hook_rear_z_ft, host flights), else the tunnel rig."""
        if "hook_fwd_x_ft" in s:
            return ((value(s, "hook_fwd_x_ft"), value(s, "hook_fwd_y_ft"), value(s, "hook_fwd_z_ft")),
                    (value(s, "hook_rear_x_ft"), value(s, "hook_rear_y_ft"), value(s, "hook_rear_z_ft")))
        return ((0.0, value(s, "y_hook_fwd_ft", 0.0) if "y_hook_fwd_ft" in s else 0.0, 0.0),
                (-self.hook_sep_ft, 0.0, -self.rear_raise_ft))


class McapSink:
    """Telemetry sink writing ``path`` (MCAP, JSON-encoded channels)."""

    def __init__(self, path: str | Path, settings: McapSettings | None = None, slack_threshold_lb: float = 1.0,
                 profile: str = ""):
        self.path = Path(path)
        self.settings = settings or load_settings().mcap
        self._lock = threading.Lock()
        self._writer: BulkWriter | None = None
        self._file = None
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._seq: dict[str, int] = {}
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
        self.messages_written = 0

    # -- plumbing ------------------------------------------------------------
    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name = TOPICS[topic]
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._schemas[name] = self._writer.register_schema(name, "jsonschema", schema_bytes(name))
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        return cid

    def register_topic(self, topic: str, schema_name: str, schema: Mapping[str, Any]) -> None:
        """A channel beyond the standard ones (the monitor's raw MAVLink topics)."""
        with self._lock:
            if topic in self._channels or self._writer is None:
                return
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._schemas[schema_name] = self._writer.register_schema(
                    schema_name, "jsonschema", json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)

    def add(self, topic: str, log_ns: int, msg: Mapping[str, Any], publish_ns: int | None = None) -> None:
        """Append one JSON message (caller holds no lock)."""
        data = encode_json(msg)
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            self._writer.add_message(self._channel(topic), log_ns, data,
                                     log_ns if publish_ns is None else publish_ns, seq)
            self.messages_written += 1
            self._maybe_flush_locked()

    def _maybe_flush_locked(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_flush >= self.settings.flush_interval_s:
            self._writer.flush()      # closes the open chunk, writes it, flushes the file
            self._last_flush = now

    def _timer_loop(self) -> None:
        period = self.settings.flush_interval_s
        while not self._stop.wait(period / 4):
            with self._lock:
                if self._writer is not None:
                    self._maybe_flush_locked()

    # -- sink interface --------------------------------------------------------
    def open(self, meta: Mapping[str, Any] | None = None) -> None:
        meta = dict(meta or {})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = BulkWriter(self._file, chunk_size=self.settings.chunk_size_bytes,
                              compression=_COMPRESSION[self.settings.compression])
        self._writer.start(profile=self._profile, library="conex-jsb")
        self._geom = Geometry(meta.get("config", meta))
        from importlib.metadata import PackageNotFoundError, version

        try:
            ver = version("conex-jsb")
        except PackageNotFoundError:
            ver = "unknown"
        cfg = _jsonable(meta)
        with self._lock:
            self._writer.add_metadata("run_config", {"json": json.dumps(cfg, allow_nan=False)})
        self.add("/conex/run_config", 0, {"config": cfg, "conex_jsb_version": ver,
                                          "wall_start_unix_ns": time.time_ns()})
        with self._lock:
            self._maybe_flush_locked(force=True)
        self._timer = threading.Thread(target=self._timer_loop, name="mcap-flush", daemon=True)
        self._timer.start()

    def _keys_for(self, sample: Mapping[str, float]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Controller and aircraft keys of this sample (cached per key set)."""
        sig = (len(sample), next(reversed(sample), None)) if sample else (0, None)
        cached = self._key_cache.get(sig)
        if cached is None:
            ctrl = tuple(k for k in sample if k in CONTROLLER_COLUMNS or k.startswith(("ach_", "clc_")))
            ac = tuple(k for k in sample if k.startswith("ac_") or k in ("lat_deg", "lon_deg", "alt_ft"))
            cached = self._key_cache[sig] = (ctrl, ac)
        return cached

    def _log_due(self, t: float) -> bool:
        """Whether the flat channels log the sample at ``t`` (``rate_hz``; 0 = every sample)."""
        hz = self.settings.rate_hz
        if not hz:
            return True
        if t - self._last_log_t >= 0.999999 / hz or t < self._last_log_t:
            self._last_log_t = t
            return True
        return False

    def write(self, sample: Mapping[str, float]) -> None:
        t = float(sample.get("t_s", 0.0))
        ns = t_ns(t)
        g = sample.get
        mask = self._detector.slack_mask(sample)
        if self._log_due(t):
            self.add("/conex/load_state", ns, {k: g(k) for k in LOAD_STATE_FIELDS})
            self.add("/conex/hook_forces", ns, {k: g(k) for k in HOOK_FIELDS})
            cab = {k: g(k) for k in CABLE_FIELDS}
            cab["slack"] = [bool(mask & 1), bool(mask & 2), bool(mask & 4), bool(mask & 8)]
            self.add("/conex/cable_tensions", ns, cab)
            ctrl_keys, ac_keys = self._keys_for(sample)
            if ctrl_keys:
                ctrl = {k: g(k) for k in ctrl_keys}
                ctrl["t_s"] = t
                self.add("/conex/controllers", ns, ctrl)
            if ac_keys:
                ac = {k: g(k) for k in ac_keys}
                ac["t_s"] = t
                self.add("/conex/aircraft", ns, ac)
        for kind, text in self._detector(sample):
            self.event(t, kind, text)
        if t - self._last_scene_t >= 1.0 / self.settings.scene_rate_hz * 0.999999:
            self._last_scene_t = t
            self._write_scene(sample, ns, mask)

    def _template(self, topic: str, fields: tuple[str, ...], present, tail: str = "") -> _FlatTemplate:
        key = (topic, fields, tuple(k for k in fields if k in present), tail)
        tp = self._templates.get(key)
        if tp is None:
            tp = self._templates[key] = _FlatTemplate(fields, present, tail)
        return tp

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples (sink.py): the same messages ``write`` of each
        row makes, but the flat channels' JSON is formatted for the whole
        chunk at once and the messages go to the file in one batch."""
        n = n_rows(columns)
        if n == 0:
            return
        cols = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
        t = cols["t_s"] if "t_s" in cols else np.zeros(n)
        tl = t.tolist()
        ns = np.rint(t * NS_PER_S).astype(np.int64)
        masks = slack_masks(cols, n, self._detector.slack_threshold_lb)
        hz = self.settings.rate_hz
        if hz:
            keep, last, thr = [], self._last_log_t, 0.999999 / hz
            for i, ti in enumerate(tl):
                if ti - last >= thr or ti < last:
                    last = ti
                    keep.append(i)
            self._last_log_t = last
            sel = np.asarray(keep, dtype=np.int64)
        else:
            sel = np.arange(n)
        batch: list[tuple[str, np.ndarray, list[bytes]]] = []   # (topic, log ns, data) in emission order
        if len(sel):
            sns, present = ns[sel], cols.keys()
            tsel = t[sel].tolist()

            def slow(fields, j, extra=None):
                i = int(sel[j])
                d = {k: (float(cols[k][i]) if k in cols else None) for k in fields}
                d.update(extra or {})
                return d

            for topic, fields in (("/conex/load_state", LOAD_STATE_FIELDS), ("/conex/hook_forces", HOOK_FIELDS)):
                tp = self._template(topic, fields, present)
                batch.append((topic, sns, tp.encode(cols, sel, slow=lambda j, f=fields: slow(f, j))))
            m_sel = masks[sel].tolist()
            tp = self._template("/conex/cable_tensions", CABLE_FIELDS, present, ',"slack":%s')
            batch.append(("/conex/cable_tensions", sns, tp.encode(
                cols, sel, [_SLACK_JSON[m] for m in m_sel],
                slow=lambda j: slow(CABLE_FIELDS, j, {"slack": [bool(m_sel[j] & (1 << b)) for b in range(4)]}))))
            ctrl_keys, ac_keys = self._keys_for(cols)
            for topic, keys in (("/conex/controllers", ctrl_keys), ("/conex/aircraft", ac_keys)):
                if keys:
                    tp = self._template(topic, keys, present, ',"t_s":%r')
                    batch.append((topic, sns, tp.encode(
                        cols, sel, tsel, slow=lambda j, f=keys: slow(f, j, {"t_s": tsel[j]}))))
        pending: list[tuple[str, int, bytes]] = []
        for i, kind, text in self._detector.chunk(cols, n, masks):
            pending.append(("/conex/events", int(ns[i]), encode_json(self._event_msg(tl[i], kind, text))))
        period = 1.0 / self.settings.scene_rate_hz * 0.999999
        scene_rows, last = [], self._last_scene_t
        for i, ti in enumerate(tl):
            if ti - last >= period:
                last = ti
                scene_rows.append(i)
        self._last_scene_t = last
        if scene_rows:
            names = list(cols)
            sr = np.asarray(scene_rows)
            vals = np.column_stack([cols[k][sr] for k in names]).tolist()
            emit = lambda topic, log_ns, data: pending.append((topic, log_ns, data))  # noqa: E731
            ac = has_aircraft(cols)
            for i, row in zip(scene_rows, vals):
                self._write_scene(dict(zip(names, row)), int(ns[i]), int(masks[i]), emit, ac)
        for topic, log_ns, data in pending:
            batch.append((topic, np.array([log_ns], dtype=np.int64), [data]))
        self._add_batch(batch)

    def _add_batch(self, batch: list[tuple[str, np.ndarray, list[bytes]]]) -> None:
        """Messages of several topics, each topic's in time order, to the file
        in log-time order (ties: in the order given)."""
        with self._lock:
            if self._writer is None:
                raise RuntimeError(f"{self.path}: write after close")
            cids, seqs, datas = [], [], []
            for topic, log_ns, d in batch:
                k = len(d)
                cids.append(np.full(k, self._channel(topic), dtype=np.int64))
                s0 = self._seq.get(topic, 0)
                self._seq[topic] = s0 + k
                seqs.append(np.arange(s0, s0 + k, dtype=np.int64))
                datas.extend(d)
            if not datas:
                return
            log_ns = np.concatenate([b[1] for b in batch])
            order = np.argsort(log_ns, kind="stable")
            cid, seq = np.concatenate(cids)[order], np.concatenate(seqs)[order]
            data = [datas[i] for i in order.tolist()]
            self._writer.add_messages(cid, log_ns[order], data, seq)
            self.messages_written += len(data)
            self._maybe_flush_locked()

    @staticmethod
    def _event_msg(t_s: float, kind: str, text: str) -> dict:
        return {"t_s": float(t_s), "kind": kind if kind in ("controller", "slack", "divergence", "run") else "other",
                "text": str(text)}

    def event(self, t_s: float, kind: str, text: str) -> None:
        self.add("/conex/events", t_ns(t_s), self._event_msg(t_s, kind, text))

    def close(self) -> None:
        self._stop.set()
        if self._timer is not None:
            self._timer.join(2.0)
            self._timer = None
        with self._lock:
            if self._writer is not None:
                self._writer.finish()
                self._writer = None
            if self._file is not None:
                self._file.close()
                self._file = None

    # -- Foxglove scene ----------------------------------------------------------
    def _write_scene(self, s: Mapping[str, float], ns: int, slack_mask: int, emit=None,
                     aircraft: bool | None = None) -> list[tuple[str, bytes]]:
        """The /tf frames and the /scene of one sample, as (topic, JSON) in
        order; sent through ``emit(topic, ns, data)`` when given, else added."""
        leaves = self._scene_leaves(s, slack_mask, aircraft)
        if leaves is None:
            return []
        t = ns / NS_PER_S
        heli = t - self._last_heli_t >= 1.0 or t < self._last_heli_t   # static shape: once a second is enough
        if heli:
            self._last_heli_t = t
        vals = leaves + [ns // NS_PER_S, ns % NS_PER_S]
        if math.isfinite(math.fsum(leaves)):            # NaN or an infinity anywhere shows in the sum
            out = [(topic, (tmpl % tuple([vals[k] for k in order])).encode())
                   for topic, tmpl, order in self._scene_templates(len(leaves), heli)]
        else:                                           # NaN is not JSON: the slow path makes it null
            out = [(topic, encode_json(msg)) for topic, msg in self._scene_msgs(vals, heli)]
        if emit is not None:
            for topic, data in out:
                emit(topic, ns, data)
        else:
            self._add_batch([(topic, np.array([ns], dtype=np.int64), [data]) for topic, data in out])
        return out

    def _scene_leaves(self, s: Mapping[str, float], slack_mask: int, aircraft: bool | None = None
                      ) -> list[float] | None:
        """Every number of the scene that changes from sample to sample, in a
        fixed order (``_scene_msgs`` places them); None when the load's pose is not finite."""
        g = self._geom
        d = 1.0 / units.DEG_PER_RAD
        phi, theta, psi = (value(s, "phi_deg", 0.0) * d, value(s, "theta_deg", 0.0) * d,
                           value(s, "psi_deg", 0.0) * d)
        cg = (value(s, "x_ft", 0.0), value(s, "y_ft", 0.0), value(s, "z_ft", 0.0))
        if not all(math.isfinite(c) for c in (*cg, phi, theta, psi)):
            return None
        q_load = fg.quat_from_euler_321(phi, theta, psi)
        fwd, rear = g.hooks_e(s)
        # the aircraft frame: given by the sample in a flight, else placed on the rig's hooks
        if (has_aircraft(s) if aircraft is None else aircraft) and "ac_x_ft" in s:
            ac_pos = (value(s, "ac_x_ft", 0.0), value(s, "ac_y_ft", 0.0), value(s, "ac_z_ft", 0.0))
            ac_q = fg.quat_from_euler_321(value(s, "ac_phi_deg", 0.0) * d, value(s, "ac_theta_deg", 0.0) * d,
                                          value(s, "ac_psi_deg", 0.0) * d)
        else:
            mid = tuple((a + b) / 2 for a, b in zip(fwd, rear))
            ac_pos = (mid[0], 0.0, mid[2])
            ac_q = fg.quat_from_euler_321(0.0, math.atan2(rear[2] - fwd[2], fwd[0] - rear[0]) * -1.0, 0.0)
        c_off = (0.0, 0.0, -g.cg_below_centre_ft)       # box centre from the c.g., L frame
        L = [*cg, q_load["x"], q_load["y"], q_load["z"], q_load["w"],
             *ac_pos, ac_q["x"], ac_q["y"], ac_q["z"], ac_q["w"]]
        for i, lp in enumerate(g.lift_points_ft):
            hook = rear if i < 2 else fwd              # cables 1, 2 rear; 3, 4 forward
            r = fg.rotate(q_load, (lp[0] + c_off[0], lp[1] + c_off[1], lp[2] + c_off[2]))
            tension = value(s, f"T{i + 1}_lb", 0.0)
            if slack_mask & (1 << i) or not math.isfinite(tension):
                col, thick = (0.6, 0.6, 0.6, 0.5), 0.05
            else:
                frac = max(0.0, min(1.0, tension / max(g.weight_lb, 1.0)))
                col, thick = (frac, 1.0 - frac, 0.1, 1.0), 0.12
            L += [*hook, cg[0] + r[0], cg[1] + r[1], cg[2] + r[2], *col, thick]
        L += [*fwd, *rear]
        return [float(v) for v in L]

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
        c_off = (0.0, 0.0, -g.cg_below_centre_ft)
        container = ent("load", "container", cubes=[{
            "pose": fg.pose(c_off), "size": fg.vec(*g.size_ft), "color": fg.color(0.8, 0.55, 0.2, 0.9)}])
        cables = ent("ned", "cables", lines=lines, spheres=[
            {"pose": fg.pose(h), "size": fg.vec(0.6, 0.6, 0.6), "color": fg.color(0.9, 0.9, 0.9, 1.0)}
            for h in (fwd, rear)])
        ents = [container, cables]
        if heli:
            h = self._helicopter(0)
            h["timestamp"] = dict(stamp)
            ents.append(h)
        out.append(("/scene", {"deletions": [], "entities": ents}))
        return out

    _SENTINEL = 777_000_000

    def _scene_templates(self, n_leaves: int, heli: bool) -> list[tuple[str, str, list[int]]]:
        """(topic, %-template, which value goes in each %r) of the scene's
        messages: the messages built once with sentinel numbers, JSON-encoded,
        the sentinels replaced by %r. Per sample only the numbers are formatted."""
        key = (n_leaves, heli)
        cached = self._key_cache.get(("scene", key))
        if cached is None:
            import re

            S = self._SENTINEL
            vals = [S + k + 0.5 for k in range(n_leaves)] + [S + n_leaves, S + n_leaves + 1]
            cached = []
            pat = re.compile(r"7770\d{5}(?:\.5)?")
            for topic, msg in self._scene_msgs(vals, heli):
                text = encode_json(msg).decode().replace("%", "%%")
                order = [int(m.group()[:9]) - S for m in pat.finditer(text)]
                cached.append((topic, pat.sub("%r", text), order))
            self._key_cache[("scene", key)] = cached
        return cached

    _HELI = None

    def _helicopter(self, ns: int) -> dict:
        """A schematic tandem-rotor outline in the aircraft frame (x fwd, y right, z down; ft):
        fuselage plan and side view, two rotor discs. Origin between the hooks."""
        if McapSink._HELI is None:
            top = [(26, -6, -0.5), (26, 6, -0.5), (-25, 6, -0.5), (-25, -6, -0.5)]
            side = [(26, 0, 0), (29, 0, -5), (26, 0, -11), (-19, 0, -12), (-25, 0, -17), (-28, 0, -17),
                    (-25, 0, 0)]
            McapSink._HELI = (top, side)
        top, side = McapSink._HELI
        grey = fg.color(0.3, 0.5, 0.35, 1.0)
        discs = [{"pose": fg.pose((x, 0.0, z)), "size": fg.vec(60.0, 60.0, 0.3), "bottom_scale": 1.0,
                  "top_scale": 1.0, "color": fg.color(0.5, 0.5, 0.5, 0.25)} for x, z in ((20.0, -15.0), (-20.0, -19.0))]
        return fg.entity(ns, "aircraft", "helicopter", lines=[fg.line(top, grey, 0.2, kind=1),
                                                               fg.line(side, grey, 0.2, kind=1)],
                         cylinders=discs)
