"""MavlinkSink: stream the simulation as MAVLink 2 without ever waiting on the network.

``write`` runs in the simulation's thread. It only decides, from the sample's
simulation time (and, with ``throttle_wall_clock``, the wall clock), which
messages are due, and appends one snapshot of the sample to a bounded deque.
A daemon sender thread owns the socket and the MAVLink encoder: it packs, signs
and sends, and emits HEARTBEAT at 1 Hz of wall-clock time. When the sender
falls behind, the oldest snapshots are dropped (counted in ``stats``); the
socket is non-blocking, and send errors (no listener, vanished listener, full
buffer) are swallowed and counted. Even opening the connection happens in the
sender thread.

The same thread reads what the ground station sends back (at most ``RECV_BUDGET`` datagrams per pass,
garbage counted and dropped) and answers the parameter protocol for the controllers (params.py);
SYS_STATUS goes out with the HEARTBEAT, at 1 Hz of wall-clock time.
"""
from __future__ import annotations

import collections
import math
import threading
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ... import units
from ..mcap.render import quat_from_euler_321, rotate
from ..settings import MavlinkSettings, load_settings
from ..sink import ColumnsSink, EventDetector, has_aircraft, is_refusal, one_row, slack_masks, value
from .params import MAV_PARAM_TYPE_REAL32, ParamLink

#: Values mirrored as NAMED_VALUE_FLOAT: MAVLink name (<= 10 chars) -> sample column.
NAMED_VALUES: dict[str, str] = {
    "phi_deg": "phi_deg", "theta_deg": "theta_deg", "psi_deg": "psi_deg",
    "tau_fwd_g": "tau_fwd_g", "tau_rear_g": "tau_rear_g",
    "T1_lb": "T1_lb", "T2_lb": "T2_lb", "T3_lb": "T3_lb", "T4_lb": "T4_lb",
    "y_cmd_ft": "y_cmd_ft", "ach_cmd_ft": "ach_cmd_ft",
}
assert all(len(n) <= 10 for n in NAMED_VALUES)

M_PER_FT = 1.0 / units.FT_PER_M
EARTH_RADIUS_FT = 6378137.0 * units.FT_PER_M
MAV_TYPE_HELICOPTER = 4
MAV_AUTOPILOT_GENERIC = 0
MAV_STATE_ACTIVE = 4
MAV_SEVERITY = {"divergence": 2, "slack": 4, "controller": 5, "param": 5, "run": 6, "other": 6}
MAV_SEVERITY_WARNING = 4
RECV_BUDGET = 64            # datagrams read per pass of the sender loop (a flood cannot starve the sending)
POLL_S = 0.02               # the sender loop's longest wait: how soon a ground station's request is read


class SigningKeyError(ValueError):
    pass


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 signing key from a file: 32 raw bytes, or 64 hex
    digits (surrounding whitespace ignored)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {p}: {exc.strerror}") from exc
    if len(raw) == 32:
        return raw
    text = raw.decode("ascii", errors="replace").strip()
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    raise SigningKeyError(
        f"signing key file {p} holds {len(raw)} bytes; expected 32 raw bytes or 64 hex digits")


_SCHEMES = ("udpout", "udpin", "udpbcast", "udp", "tcp", "tcpin")


def check_target(url: str) -> str:
    """Validate a mavutil URL of the network kinds without touching the network."""
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in _SCHEMES:
        raise ValueError(f"MAVLink target {url!r}: expected one of {', '.join(s + ':HOST:PORT' for s in _SCHEMES)}"
                         f" (e.g. udpout:127.0.0.1:14550)")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"MAVLink target {url!r}: expected {scheme}:HOST:PORT with a port 1..65535")
    return url


def _dialect():
    from . import conex_dialect

    return conex_dialect


def open_connection(url: str, system_id: int, component_id: int, signing_key: bytes | None = None,
                    link_id: int = 0, sign_outgoing: bool = True, allow_unsigned: bool = True):
    """A pymavlink mavutil connection whose encoder/decoder is the conex dialect."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id,
                                      autoreconnect=True)
    dialect = _dialect()
    conn.mav = dialect.MAVLink(conn, srcSystem=system_id, srcComponent=component_id)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False          # keep mavutil from swapping our dialect out
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=sign_outgoing, link_id=link_id,
                           allow_unsigned_callback=(lambda *_: True) if allow_unsigned else None)
    return conn


class MavlinkStats:
    def __init__(self) -> None:
        self.sent: collections.Counter[str] = collections.Counter()
        self.dropped_queue_full = 0
        self.encode_errors = 0
        self.connect_error: str | None = None
        self.received: collections.Counter[str] = collections.Counter()
        self.bad_received = 0          # datagrams or bytes that are no MAVLink message (or fail the signature)

    def as_dict(self) -> dict[str, Any]:
        return {"sent": dict(self.sent), "dropped_queue_full": self.dropped_queue_full,
                "encode_errors": self.encode_errors, "connect_error": self.connect_error,
                "received": dict(self.received), "bad_received": self.bad_received}


class MavlinkSink(ColumnsSink):
    """Telemetry sink that streams MAVLink 2 to ``target`` (a mavutil URL)."""

    def __init__(self, target: str | None = None, settings: MavlinkSettings | None = None,
                 signing_key_file: str | Path | None = None, rates_hz: Mapping[str, float] | None = None):
        s = settings or load_settings().mavlink
        self.settings = s
        self.target = check_target(target or s.target)
        key_file = signing_key_file if signing_key_file is not None else s.signing_key_file
        self.signing_key = read_signing_key(key_file) if key_file else None
        rates = dict(s.rates_hz)
        if rates_hz:
            rates.update(rates_hz)
        self.heartbeat_period_s = 1.0 / rates.pop("HEARTBEAT", 1.0)
        # messages of one rate are due together: one group per period,
        # [period, names, last sim time sent, last wall time sent]
        groups: dict[float, list] = {}
        for name, hz in rates.items():
            groups.setdefault(1.0 / hz, [1.0 / hz, [], -math.inf, -math.inf])[1].append(name)
        self._groups = list(groups.values())
        self._queue: collections.deque = collections.deque(maxlen=s.queue_depth)
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._detector = EventDetector(s.slack_threshold_lb)
        self.stats = MavlinkStats()
        self.params = ParamLink(s.system_id, s.component_id)
        self._conn = None

    @property
    def _periods(self) -> list[tuple[str, float]]:
        """(message, period in s of simulation time)."""
        return [(name, g[0]) for g in self._groups for name in g[1]]

    # -- simulation thread ------------------------------------------------
    def open(self, meta: Mapping[str, Any] | None = None) -> None:
        """Import pymavlink and the dialect here (seconds on a busy machine, once per process: not in the
        sender thread, where they would hold up the first messages of a paced run), start the sender."""
        from pymavlink import mavutil  # noqa: F401

        _dialect()
        self._meta = dict(meta or {})
        self._thread = threading.Thread(target=self._run, name="mavlink-sender", daemon=True)
        self._thread.start()

    def _enqueue(self, item: tuple) -> None:
        if len(self._queue) == self._queue.maxlen:
            self.stats.dropped_queue_full += 1
        self._queue.append(item)
        self._wake.set()

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples (see sink.py; not changed by the caller afterwards): queued as it is, with its
        wall-clock arrival time; the sender thread picks the rows (``_pick``)."""
        self._enqueue(("columns", columns, time.monotonic()))

    def _pick(self, columns: Mapping[str, Any], now: float) -> list[tuple]:
        """What a chunk sends, in row order: ``("sample", message names, row)`` and ``("event", t, kind, text)``.
        Which rows each message needs is decided on the time column alone; a sample dict is built only for
        those rows. With the wall-clock throttle the chunk arrives at one wall-clock
        instant, so each message is sent at most once per chunk, from its
        newest row (the freshest state for the ground station)."""
        t_col = columns.get("t_s")
        if t_col is None or not len(t_col):
            return []
        tl = np.asarray(t_col, dtype=float).tolist()
        n = len(tl)
        throttle = self.settings.throttle_wall_clock
        out: list[tuple] = []
        due_at: dict[int, list[str]] = {}
        for g in self._groups:
            period = g[0]
            thr = period * 0.999999
            if throttle:
                if now - g[3] >= period * 0.999 and tl[-1] - g[2] >= thr:
                    # the next send is due a period after this one was (not after it happened): chunks that
                    # arrive every few ms (paced frames) keep the rate, not the rate minus their spacing
                    g[2], g[3] = tl[-1], (g[3] + period if now - g[3] < 2 * period else now)
                    due_at.setdefault(n - 1, []).extend(g[1])
                continue
            last = g[2]
            for i, ti in enumerate(tl):
                if ti - last >= thr:
                    last = ti
                    due_at.setdefault(i, []).extend(g[1])
            g[2] = last
        events = self._detector.chunk(columns, n)
        if not due_at and not events:
            return out
        idx = sorted(due_at)
        names = list(columns)
        snap = {}
        if idx:
            sel = np.asarray(idx)
            rows = np.column_stack([np.asarray(columns[k], dtype=float)[sel] for k in names]).tolist()
            snap = dict(zip(idx, rows))
        ev = iter(events)
        e = next(ev, None)
        for i in idx:
            while e is not None and e[0] <= i:
                out.append(("event", tl[e[0]], e[1], e[2]))
                e = next(ev, None)
            out.append(("sample", due_at[i], dict(zip(names, snap[i]))))
        while e is not None:
            out.append(("event", tl[e[0]], e[1], e[2]))
            e = next(ev, None)
        return out

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._enqueue(("event", t_s, kind, text))

    def control_step(self, t_s: float, parameters, log) -> None:
        """Before a control step (simulation thread): apply the ground station's queued parameter sets
        (``log(t_s, kind, text)`` records each, in the MCAP too) and echo them as PARAM_VALUE."""
        self.params.control_step(t_s, parameters, log, lambda name: self._enqueue(("param_value", name)))

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the sender; what it has not sent within ``timeout_s`` is dropped."""
        if self._thread is None:
            return
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout_s)
        self._thread = None

    # -- sender thread ----------------------------------------------------
    def _run(self) -> None:
        s = self.settings
        try:
            self._conn = open_connection(self.target, s.system_id, s.component_id, self.signing_key,
                                         s.signing_link_id)
        except Exception as exc:  # bad URL, port in use: the run goes on without MAVLink
            self.stats.connect_error = f"{self.target}: {exc}"
            return
        mav = self._conn.mav
        next_hb = 0.0
        try:
            while True:
                now = time.monotonic()
                if now >= next_hb:
                    self._send(mav, "HEARTBEAT", mav.heartbeat_encode(
                        MAV_TYPE_HELICOPTER, MAV_AUTOPILOT_GENERIC, 0, 0, MAV_STATE_ACTIVE))
                    self._send(mav, "SYS_STATUS", self._sys_status(mav))
                    next_hb = now + self.heartbeat_period_s
                self._receive(mav)
                while self._queue:
                    try:
                        item = self._queue.popleft()
                    except IndexError:
                        break
                    for it in (self._pick(item[1], item[2]) if item[0] == "columns" else [item]):
                        try:
                            if it[0] == "sample":
                                for name in it[1]:
                                    for msg in self._encode(mav, name, it[2]):
                                        self._send(mav, name, msg)
                            elif it[0] == "param_value":
                                self._param_value(mav, it[1])
                            else:
                                self._statustext(mav, it[2], it[3])
                        except Exception:
                            self.stats.encode_errors += 1
                if self._stop.is_set():
                    return
                self._wake.wait(max(0.0, min(POLL_S, next_hb - time.monotonic())))
                self._wake.clear()
        finally:
            try:
                self._conn.close()
            except Exception:
                pass

    def _statustext(self, mav, kind: str, text: str) -> None:
        """A parameter event's text starts with the parameter's name: no kind prefix (50 characters)."""
        sev = MAV_SEVERITY_WARNING if is_refusal(kind, text) else MAV_SEVERITY.get(kind, 6)
        txt = (text if kind == "param" else f"{kind}: {text}").encode()[:50]
        self._send(mav, "STATUSTEXT", mav.statustext_encode(sev, txt))

    def _param_value(self, mav, name: str) -> None:
        v, count, index = self.params.value_of(name)
        self._send(mav, "PARAM_VALUE", mav.param_value_encode(name.encode(), v, MAV_PARAM_TYPE_REAL32, count, index))

    def _sys_status(self, mav):
        """No sensors, no battery (UINT16_MAX / -1: unknown); comm drops: the sender's queue overflows,
        comm errors: undecodable datagrams received."""
        st = self.stats
        total = sum(st.sent.values()) + st.dropped_queue_full
        drop = int(10000 * st.dropped_queue_full / total) if total else 0
        return mav.sys_status_encode(0, 0, 0, 0, 65535, -1, -1, min(drop, 10000), min(st.bad_received, 65535),
                                     0, 0, 0, 0)

    def _receive(self, mav) -> None:
        """Read what has arrived (non-blocking, at most RECV_BUDGET datagrams) and answer it."""
        conn = self._conn
        reply = lambda name: self._param_value(mav, name)  # noqa: E731
        say = lambda sev, text: self._send(mav, "STATUSTEXT", mav.statustext_encode(sev, text.encode()[:50]))  # noqa: E731
        for _ in range(RECV_BUDGET):
            try:
                data = conn.recv()
            except OSError:
                return
            if not data:
                return
            try:
                msgs = mav.parse_buffer(bytes(data) if isinstance(data, (bytes, bytearray)) else data.encode()) or []
            except Exception:              # robust parsing should not raise; whatever does is garbage
                self.stats.bad_received += 1
                continue
            for m in msgs:
                kind = m.get_type()
                if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):   # garbage can pass as an unknown id
                    self.stats.bad_received += 1
                    continue
                self.stats.received[kind] += 1
                try:
                    self.params.receive(m, reply, say)
                except Exception:
                    self.stats.bad_received += 1

    def _send(self, mav, name: str, msg) -> None:
        mav.send(msg)            # mavudp.write swallows socket errors; the socket never blocks
        self.stats.sent[name] += 1

    def _encode(self, mav, name: str, sm: Mapping[str, float]):
        ms = int(round(value(sm, "t_s", 0.0) * 1000.0)) & 0xFFFFFFFF
        f = lambda k: value(sm, k)  # noqa: E731
        if name == "CONEX_LOAD_STATE":
            yield mav.conex_load_state_encode(ms, f("phi_deg"), f("theta_deg"), f("psi_deg"), f("p_dps"),
                                              f("q_dps"), f("r_dps"), f("x_ft"), f("y_ft"), f("z_ft"),
                                              f("u_fps"), f("v_fps"), f("w_fps"), f("airspeed_kt"))
        elif name == "CONEX_HOOK_FORCES":
            yield mav.conex_hook_forces_encode(ms, f("tau_fwd_g"), f("tau_rear_g"), f("theta_fwd_deg"),
                                               f("phi_fwd_deg"), f("theta_rear_deg"), f("phi_rear_deg"),
                                               f("y_hook_fwd_ft"), f("y_cmd_ft"))
        elif name == "CONEX_CABLE_TENSIONS":
            yield mav.conex_cable_tensions_encode(ms, f("T1_lb"), f("T2_lb"), f("T3_lb"), f("T4_lb"), int(
                slack_masks(one_row(sm), 1, self._detector.slack_threshold_lb)[0]))
        elif name == "CONEX_CONTROLLERS":
            if any(k in sm for k in ("ach_cmd_ft", "ach_on", "clc_dL_ft", "clc_on")):
                yield mav.conex_controllers_encode(ms, f("ach_cmd_ft"), f("clc_dL_ft"),
                                                   int(value(sm, "ach_on", 0.0) >= 0.5),
                                                   int(value(sm, "clc_on", 0.0) >= 0.5))
        elif name == "NAMED_VALUE_FLOAT":
            for mname, col in NAMED_VALUES.items():
                if col in sm:
                    yield mav.named_value_float_encode(ms, mname.encode(), f(col))
        elif name == "ATTITUDE":
            pre = "ac_" if has_aircraft(sm) else ""
            r = 1.0 / units.DEG_PER_RAD
            yield mav.attitude_encode(ms, value(sm, pre + "phi_deg", 0.0) * r, value(sm, pre + "theta_deg", 0.0) * r,
                                      value(sm, pre + "psi_deg", 0.0) * r, value(sm, pre + "p_dps", 0.0) * r,
                                      value(sm, pre + "q_dps", 0.0) * r, value(sm, pre + "r_dps", 0.0) * r)
        elif name == "GLOBAL_POSITION_INT":
            lat, lon, alt_ft, vn, ve, vd, hdg = self._position(sm)
            yield mav.global_position_int_encode(
                ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt_ft * M_PER_FT * 1000)),
                int(round((alt_ft - self.settings.origin_alt_ft) * M_PER_FT * 1000)),
                _i16(vn * M_PER_FT * 100), _i16(ve * M_PER_FT * 100), _i16(vd * M_PER_FT * 100),
                int(round(hdg * 100)) % 36000)
        elif name == "VFR_HUD":
            lat, lon, alt_ft, vn, ve, vd, hdg = self._position(sm)
            pre = "ac_" if has_aircraft(sm) else ""
            v_kt = value(sm, pre + "airspeed_kt", value(sm, "airspeed_kt", 0.0))
            climb = -vd if not pre else value(sm, "ac_vs_fps", -vd)
            yield mav.vfr_hud_encode(v_kt * units.FPS_PER_KT * M_PER_FT, math.hypot(vn, ve) * M_PER_FT,
                                     int(round(hdg)) % 360, 0, alt_ft * M_PER_FT, climb * M_PER_FT)

    def _position(self, sm: Mapping[str, float]):
        """(lat_deg, lon_deg, alt_ft, vn_fps, ve_fps, vd_fps, heading_deg) of the
        aircraft in a flight, of the load (E placed at the configured origin) in a tunnel run."""
        s = self.settings
        if "lat_deg" in sm:
            hdg = value(sm, "ac_psi_deg", 0.0) % 360.0
            vn, ve, vd = (value(sm, "ac_vn_fps", 0.0), value(sm, "ac_ve_fps", 0.0),
                          -value(sm, "ac_vs_fps", 0.0))
            return value(sm, "lat_deg", 0.0), value(sm, "lon_deg", 0.0), value(sm, "alt_ft", 0.0), vn, ve, vd, hdg
        x, y, z = value(sm, "x_ft", 0.0), value(sm, "y_ft", 0.0), value(sm, "z_ft", 0.0)
        r = 1.0 / units.DEG_PER_RAD
        q = quat_from_euler_321.py_func(value(sm, "phi_deg", 0.0) * r, value(sm, "theta_deg", 0.0) * r,
                                        value(sm, "psi_deg", 0.0) * r)
        vn, ve, vd = rotate.py_func(*q, value(sm, "u_fps", 0.0), value(sm, "v_fps", 0.0), value(sm, "w_fps", 0.0))
        lat = s.origin_lat_deg + math.degrees(x / EARTH_RADIUS_FT)
        lon = s.origin_lon_deg + math.degrees(y / (EARTH_RADIUS_FT * math.cos(math.radians(s.origin_lat_deg))))
        return lat, lon, s.origin_alt_ft - z, vn, ve, vd, value(sm, "psi_deg", 0.0) % 360.0


def _i16(v: float) -> int:
    if math.isnan(v):
        return 0
    return max(-32768, min(32767, int(round(v))))
