"""MavlinkSink: stream the simulation as MAVLink 2 without ever waiting on the network.

``write_columns`` only appends the chunk to a bounded deque. A daemon sender thread owns the socket and the
encoder: it picks the rows each message needs, one every period of simulation time (``rates_hz``). With
``throttle_wall_clock`` each rate is also paced on the wire: it holds its newest picked row, sent once per slot
of a wall-clock grid of its period, so a busy moment never bunches messages and a run faster than real time
never floods the ground station. Without it every picked row is queued (``queue_depth`` messages; the oldest
is dropped and counted) and sent at once. Events, STATUSTEXT and PARAM_VALUE always go through that queue.
The sender also sends HEARTBEAT and SYS_STATUS at 1 Hz of wall time, from the run's first sample or its
controllers' parameters on (so the parameter list is there from the first HEARTBEAT), answers the parameter
protocol for the controllers (``control_step``, ``_answer``) and every COMMAND_LONG / COMMAND_INT with a
COMMAND_ACK (AUTOPILOT_VERSION on request: what the vehicle does, so a ground station stops asking for
missions and FTP), refuses FTP at once, and says at most one slack/taut STATUSTEXT per
``slack_statustext_interval_s``; it reads at most ``RECV_BUDGET`` datagrams per pass (garbage counted in
SYS_STATUS). With a signing key, the link is closed to commands: a PARAM_SET, COMMAND_LONG or
COMMAND_INT without a valid signature is refused, never applied, counted (SYS_STATUS ``errors_count1``)
and reported (a ``link`` event: STATUSTEXT, the MCAP's events); without a key the link is open.
"""
from __future__ import annotations

import collections
import math
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Mapping

import numpy as np

from ... import units
from ...frames import dcm_l_to_e
from ..settings import MavlinkSettings, load_settings
from ..sink import (CONTROLLER_COLUMNS, ColumnsSink, EventDetector, event_levels, has_aircraft, place, slack_masks,
                    value)
from .receiver import LinkReceiver, dialect as _dialect

#: Columns mirrored as NAMED_VALUE_FLOAT under their own names (<= 10 characters; the ACH's command is in
#: y_cmd_ft, the hook command, and under its own name in CONEX_CONTROLLERS).
NAMED_VALUES = ("phi_deg", "theta_deg", "psi_deg", "tau_fwd_g", "tau_rear_g", "T1_lb", "T2_lb", "T3_lb", "T4_lb",
                "y_cmd_ft")
CONEX_MESSAGES = ("CONEX_LOAD_STATE", "CONEX_HOOK_FORCES", "CONEX_CABLE_TENSIONS", "CONEX_CONTROLLERS")
M_PER_FT = 1.0 / units.FT_PER_M
RAD_PER_DEG = 1.0 / units.DEG_PER_RAD
MAV_SEVERITY_WARNING, MAV_PARAM_TYPE_REAL32 = 4, 9
RECV_BUDGET = 64            # datagrams read per pass of the sender loop (a flood cannot starve the sending)
POLL_S = 0.02               # the sender loop's longest wait: how soon a ground station's request is read
#: The messages that change something (with a signing key, only correctly signed ones are accepted)
COMMANDS = ("PARAM_SET", "COMMAND_LONG", "COMMAND_INT")
MAV_RESULT_ACCEPTED, MAV_RESULT_UNSUPPORTED = 0, 3
#: MAVLink FTP (FILE_TRANSFER_PROTOCOL's payload): its header, the NAK opcode and the "unknown command" error
FTP_HEADER, FTP_NAK, FTP_ERR_UNKNOWN_COMMAND, FTP_PAYLOAD_BYTES = struct.Struct("<HBBBBBBI"), 129, 7, 251


class SigningKeyError(ValueError):
    pass


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 signing key in a file: 32 raw bytes or 64 hex digits (whitespace ignored)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"cannot read signing key file {path}: {exc.strerror}") from exc
    digits = raw.strip()
    if len(raw) == 32 or (len(digits) == 64 and all(c in b"0123456789abcdefABCDEF" for c in digits)):
        return raw if len(raw) == 32 else bytes.fromhex(digits.decode())
    raise SigningKeyError(f"signing key file {path} holds {len(raw)} bytes; expected 32 raw bytes or 64 hex digits")


def check_target(url: str) -> str:
    """A mavutil URL of the network kinds (SCHEME:HOST:PORT), checked without touching the network."""
    schemes = ("udpout", "udpin", "udpbcast", "udp", "tcp", "tcpin")
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if scheme not in schemes or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"MAVLink target {url!r}: expected SCHEME:HOST:PORT, a scheme of {', '.join(schemes)} and "
                         f"a port 1..65535 (e.g. udpout:127.0.0.1:14550)")
    return url


def open_connection(url: str, system_id: int, component_id: int, signing_key: bytes | None = None,
                    link_id: int = 0):
    """A pymavlink mavutil connection whose encoder/decoder is the conex dialect (signing with ``signing_key``)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(url, source_system=system_id, source_component=component_id,
                                      autoreconnect=True)
    conn.mav = _dialect().MAVLink(conn, srcSystem=system_id, srcComponent=component_id)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False          # keep mavutil from swapping our dialect out
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True, link_id=link_id, allow_unsigned_callback=lambda *_: True)
    return conn


@dataclass
class _Rate:
    """The messages sent at one rate: ``period_s``, the last row picked (simulation time) and, with the
    wall-clock throttle, the next slot of the wire's grid."""
    period_s: float
    names: list
    last_t_s: float = -math.inf
    next_wall_s: float = 0.0


class MavlinkSink(ColumnsSink):
    """Telemetry sink that streams MAVLink 2 to ``target`` (a mavutil URL)."""

    def __init__(self, target: str | None = None, settings: MavlinkSettings | None = None,
                 signing_key_file: str | Path | None = None):
        s = self.settings = settings or load_settings().mavlink
        self.target = check_target(target or s.target)
        key_file = signing_key_file if signing_key_file is not None else s.signing_key_file
        self.signing_key = read_signing_key(key_file) if key_file else None
        rates = dict(s.rates_hz)
        self.heartbeat_period_s = 1.0 / rates.pop("HEARTBEAT", 1.0)
        by_period: dict[float, _Rate] = {}
        for name, hz in rates.items():
            by_period.setdefault(1.0 / hz, _Rate(1.0 / hz, [])).names.append(name)
        self._rates = list(by_period.values())
        self._newest: dict[int, dict] = {}     # throttled: rate index -> its newest row not yet sent
        self._queue: collections.deque = collections.deque(maxlen=s.queue_depth)     # messages to send
        self._chunks: collections.deque = collections.deque(maxlen=s.queue_depth)    # chunks to pick from
        self._wake, self._stop = threading.Event(), threading.Event()
        self._thread: threading.Thread | None = None
        self._detector = EventDetector(s.slack_threshold_lb)
        # dropped: messages the full queue pushed out (SYS_STATUS drop_rate_comm)
        # refused: commands refused for their signature
        self.stats = SimpleNamespace(sent=collections.Counter(), dropped=0, encode_errors=0, connect_error=None,
                                     refused=0)
        self._refusals: collections.deque = collections.deque(maxlen=64)    # texts to report
        self._badsig = 0                        # the receiver's count of bad signatures, when last looked at
        self._t_s = 0.0                         # the newest simulation time seen (a refusal's event time)
        #: where the sink's own events go (a Feeder's ``event``: every sink logs them); None: this sink only
        self.events_to = None
        self._live = threading.Event()          # a sample or the parameters arrived: the vehicle is there
        self._slack_said_s, self._slack_held = -math.inf, 0    # the last slack STATUSTEXT, those held since
        self._param_sets: collections.deque = collections.deque(maxlen=64)   # (name, value): station -> simulation
        self._param_names: tuple[str, ...] | None = None                    # published by the simulation
        self._param_values: dict[str, float] = {}
        self._next_publish_s = 0.0

    def open(self, meta: Mapping[str, Any] | None = None) -> None:
        """Import pymavlink and the dialect (seconds on a busy machine: not in the sender thread, where they
        would hold up a paced run's first messages), start the sender."""
        from pymavlink import mavutil  # noqa: F401
        self._messages = {n: getattr(_dialect(), f"MAVLink_{n.lower()}_message") for n in CONEX_MESSAGES}
        self._commands = {getattr(_dialect(), f"MAVLINK_MSG_ID_{n}"): n for n in COMMANDS}
        self._rx = LinkReceiver(self.signing_key, allow_unsigned=self._allow_unsigned)   # the station's messages
        self._thread = threading.Thread(target=self._run, name="mavlink-sender", daemon=True)
        self._thread.start()

    def _allow_unsigned(self, mav, msg_id: int) -> bool:
        """pymavlink's verdict on a message without a valid signature (a key is set): a command is refused
        (counted, its refusal queued for ``_receive`` to report); anything else (a station's HEARTBEAT, a
        parameter read) is let through."""
        bad, self._badsig = mav.signing.badsig_count > self._badsig, mav.signing.badsig_count
        name = self._commands.get(msg_id)
        if name is None:
            return True
        self.stats.refused += 1
        self._refusals.append(f"{name} refused: {'wrong signature' if bad else 'unsigned'}")
        return False

    def _enqueue(self, item: tuple) -> None:
        if len(self._queue) == self._queue.maxlen:
            self.stats.dropped += 1
        self._queue.append(item)
        self._wake.set()

    def write_columns(self, columns: Mapping[str, Any]) -> None:
        """A chunk of samples (sink.py; not changed by the caller afterwards), queued as it is. A chunk the
        full deque pushes out (a sender starved of CPU) counts, unthrottled, as the messages its rows would
        have made; throttled it costs nothing (each rate's newest row replaces the older ones)."""
        if len(self._chunks) == self._chunks.maxlen and not self.settings.throttle_wall_clock:
            t = self._chunks[0]["t_s"]
            self.stats.dropped += sum(len(r.names) * min(len(t), int((t[-1] - t[0]) / r.period_s) + 1)
                                      for r in self._rates) if len(t) else 0
        self._chunks.append(columns)
        self._live.set()
        self._wake.set()

    def _pick(self, columns: Mapping[str, Any]) -> None:
        """The chunk's events and, per message due, its row, queued in row order; throttled, each rate's newest
        due row is kept in ``_newest`` instead (replacing one not yet sent). Rows are due one period of
        simulation time apart; a row dict is built only for the rows sent."""
        tl = np.asarray(columns.get("t_s", ()), dtype=float).tolist()
        self._t_s = tl[-1] if tl else self._t_s
        throttle, due = self.settings.throttle_wall_clock, []
        for k, r in enumerate(self._rates):
            mine = []
            for i, ti in enumerate(tl):
                if ti - r.last_t_s >= r.period_s * 0.999999:
                    r.last_t_s = ti
                    mine.append(i)
            due += [(i, k) for i in (mine[-1:] if throttle else mine)]
        masks = slack_masks(columns, len(tl), self._detector.slack_threshold_lb)
        items = [(i, 0, ("event", tl[i], kind, text)) for i, kind, text in self._detector.chunk(columns, len(tl), masks)]
        if due:
            names, sel = list(columns), sorted({i for i, _ in due})
            rows = dict(zip(sel, np.column_stack([np.asarray(columns[k], dtype=float)[sel] for k in names]
                                                 + [masks[sel]]).tolist()))
            names.append("slack_mask")
            for i, k in due:
                if throttle:
                    self._newest[k] = dict(zip(names, rows[i]))
                else:
                    items += [(i, 1, ("sample", [n], dict(zip(names, rows[i])))) for n in self._rates[k].names]
        for *_, item in sorted(items, key=lambda e: e[:2]):
            self._enqueue(item)

    def event(self, t_s: float, kind: str, text: str) -> None:
        self._enqueue(("event", t_s, kind, text))

    def control_step(self, t_s: float, parameters, log) -> None:
        """Before a control step (simulation thread): publish the controllers' parameters (``parameters``:
        control.params.ControllerParameters; every 0.1 s of simulation time, so an *_ENABLE also follows the
        controllers' own on/off times), apply the ground station's queued PARAM_SETs (a refused one keeps the
        old value), log each (``log(t_s, "param", text)``: MCAP event and STATUSTEXT), echo it as PARAM_VALUE."""
        if self._param_names is None or t_s >= self._next_publish_s:
            self._param_values, self._param_names = parameters.values(), tuple(parameters.names())
            self._next_publish_s = t_s + 0.1
            self._live.set()
        from ...control.params import ParameterError

        while self._param_sets:
            name, v = self._param_sets.popleft()
            try:
                old, new = parameters.set(name, v)
                text = f"{name} = {new:g} (was {old:g})"
            except ParameterError as exc:
                text = str(exc)
            self._param_values = parameters.values()
            log(t_s, "param", text)
            if name in self._param_values:
                self._enqueue(("param_value", name))

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop the sender; what it has not sent within ``timeout_s`` is dropped."""
        if self._thread is not None:
            self._stop.set()
            self._wake.set()
            self._thread.join(timeout_s)
            self._thread = None

    # -- sender thread ----------------------------------------------------
    def _run(self) -> None:
        s = self.settings
        try:
            conn = self._conn = open_connection(self.target, s.system_id, s.component_id, self.signing_key,
                                                s.signing_link_id)
        except Exception as exc:  # bad URL, port in use: the run goes on without MAVLink
            self.stats.connect_error = f"{self.target}: {exc}"
            return
        mav, next_hb = conn.mav, 0.0
        try:
            while True:
                now = time.monotonic()
                if now >= next_hb and self._live.is_set():
                    self._send(mav, "HEARTBEAT", mav.heartbeat_encode(4, 0, 0, 0, 4))   # helicopter, generic, active
                    self._send(mav, "SYS_STATUS", self._sys_status(mav))
                    next_hb = now + self.heartbeat_period_s
                self._receive(mav)
                if self._chunks:         # the backlog as one chunk: one pick, whatever the chunks' number
                    batch = [self._chunks.popleft() for _ in range(len(self._chunks))]
                    same = all(c.keys() == batch[0].keys() for c in batch)
                    for c in [{k: np.concatenate([c[k] for c in batch]) for k in batch[0]}] if same else batch:
                        self._pick(c)
                wait = next_hb - now
                for k, r in enumerate(self._rates):      # paced on the wire: one send per slot of the grid
                    if k not in self._newest:
                        continue
                    if now < r.next_wall_s:
                        wait = min(wait, r.next_wall_s - now)
                        continue
                    row = self._newest.pop(k)
                    r.next_wall_s = r.next_wall_s + r.period_s if now - r.next_wall_s < r.period_s \
                        else now + r.period_s        # more than a slot late: the grid starts again
                    self._send_item(mav, ("sample", r.names, row))
                while self._queue:
                    self._send_item(mav, self._queue.popleft())
                if self._stop.is_set():
                    return
                self._wake.wait(max(0.0, min(POLL_S, wait)))
                self._wake.clear()
        finally:
            conn.close()

    def _send_item(self, mav, item: tuple) -> None:
        try:
            if item[0] == "sample":
                for name in item[1]:
                    for msg in self._encode(mav, name, item[2]):
                        self._send(mav, name, msg)
            elif item[0] == "param_value":
                names = self._param_names
                self._send(mav, "PARAM_VALUE", mav.param_value_encode(
                    item[1].encode(), self._param_values[item[1]], MAV_PARAM_TYPE_REAL32, len(names),
                    names.index(item[1])))
            else:       # a parameter event's text starts with the parameter's name: no kind prefix
                _, t_s, kind, text = item
                if kind == "slack":
                    if self._slack_said_s <= t_s < self._slack_said_s + self.settings.slack_statustext_interval_s:
                        self._slack_held += 1      # the MCAP keeps every one; the message pane one per interval
                        return
                    text += f" (+{self._slack_held} more)" if self._slack_held else ""
                    self._slack_said_s, self._slack_held = t_s, 0
                self._say(mav, event_levels(kind, text)[0], text if kind == "param" else f"{kind}: {text}")
        except Exception:
            self.stats.encode_errors += 1

    def _say(self, mav, severity: int, text: str) -> None:
        self._send(mav, "STATUSTEXT", mav.statustext_encode(severity, text.encode()[:50]))

    def _sys_status(self, mav):
        """No sensor present or enabled, none failed (health: a set bit is no error, so every bit of
        MAV_SYS_STATUS_SENSOR is set: a ground station sees no fence breach and no sensor failure); no battery
        (UINT16_MAX / -1: unknown); drop_rate_comm: messages the sender's queue dropped, in 0.01 % of those
        queued; errors_comm: undecodable datagrams received; errors_count1: commands refused for their
        signature."""
        st = self.stats
        drop = int(10000 * st.dropped / max(1, sum(st.sent.values()) + st.dropped))
        healthy = sum(b for b, e in _dialect().enums["MAV_SYS_STATUS_SENSOR"].items()
                      if not e.name.endswith(("ENUM_END", "EXTENSION_USED")))
        return mav.sys_status_encode(0, 0, healthy, 0, 65535, -1, -1, drop, min(self._rx.stats.bad, 65535),
                                     min(st.refused, 65535), 0, 0, 0)

    def _command(self, mav, msg) -> None:
        """A COMMAND_LONG or COMMAND_INT answered with COMMAND_ACK: MAV_CMD_REQUEST_MESSAGE of
        AUTOPILOT_VERSION and MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES accepted and answered with
        AUTOPILOT_VERSION; anything else MAV_RESULT_UNSUPPORTED (the vehicle flies no missions, takes no
        commands: its controllers are set through parameters)."""
        d, cmd = _dialect(), int(msg.command)
        wanted = cmd == d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
            cmd == d.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == d.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        self._send(mav, "COMMAND_ACK", mav.command_ack_encode(
            cmd, MAV_RESULT_ACCEPTED if wanted else MAV_RESULT_UNSUPPORTED, 0, 0, msg.get_srcSystem(),
            msg.get_srcComponent()))
        if wanted:
            self._send(mav, "AUTOPILOT_VERSION", self._autopilot_version(mav))

    def _autopilot_version(self, mav):
        """What the vehicle does: MAVLink 2, COMMAND_INT, the parameter protocol (values as C casts to float:
        every parameter is a REAL32); no missions, fence, rally points, FTP or offboard control. The
        software version is conex-jsb's (major, minor, patch; an official release type)."""
        from ... import __version__

        d = _dialect()
        caps = d.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | d.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | \
            d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        parts = [int(p) if p.isdigit() else 0 for p in (__version__.split("+")[0].split(".") + ["0"] * 3)[:3]]
        sw = (min(parts[0], 255) << 24) | (min(parts[1], 255) << 16) | (min(parts[2], 255) << 8) | \
            d.FIRMWARE_VERSION_TYPE_OFFICIAL
        return mav.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)

    def _refuse_ftp(self, mav, msg) -> None:
        """No files here: an FTP request is answered at once with a NAK (unknown command), so a ground station
        that tries FTP first (MAVProxy's parameter download) falls back to the parameter protocol instead of
        waiting for its timeout."""
        seq, session, opcode = FTP_HEADER.unpack_from(bytes(msg.payload))[:3]
        nak = FTP_HEADER.pack((seq + 1) % 65536, session, FTP_NAK, 1, opcode, 0, 0, 0)
        payload = list(nak) + [FTP_ERR_UNKNOWN_COMMAND] + [0] * (FTP_PAYLOAD_BYTES - len(nak) - 1)
        self._send(mav, "FILE_TRANSFER_PROTOCOL", mav.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), payload))

    def _receive(self, mav) -> None:
        """Read what has arrived (non-blocking, at most RECV_BUDGET datagrams; the monitor's receive path counts
        the garbage) and answer it."""
        for _ in range(RECV_BUDGET):
            try:
                data = self._conn.recv()
            except OSError:
                return
            if not data:
                return
            for m in self._rx.feed(bytes(data)):
                try:
                    self._answer(mav, m)
                except Exception:
                    self._rx.stats.bad += 1
            while self._refusals:
                (self.events_to or self.event)(self._t_s, "link", self._refusals.popleft())

    def _answer(self, mav, msg) -> None:
        """PARAM_REQUEST_LIST and _READ answered with PARAM_VALUE from the values the simulation last
        published; a PARAM_SET queued for the next control step; a command acknowledged (``_command``).
        For another system or component: ignored."""
        kind, names, s = msg.get_type(), self._param_names, self.settings
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "COMMAND_LONG", "COMMAND_INT",
                        "FILE_TRANSFER_PROTOCOL") \
                or (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)) not in \
                ((0, 0), (s.system_id, 0), (0, s.component_id), (s.system_id, s.component_id)):
            return
        if kind.startswith("COMMAND"):
            self._command(mav, msg)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._refuse_ftp(mav, msg)
        elif names is None:
            self._say(mav, MAV_SEVERITY_WARNING, "no controller parameters in this run" if self._live.is_set()
                      else "no controller parameters: none flies yet")
        elif kind == "PARAM_SET":
            self._param_sets.append((str(msg.param_id), float(msg.param_value)))
        else:
            i = int(msg.param_index) if kind == "PARAM_REQUEST_READ" else -1
            for name in names if kind == "PARAM_REQUEST_LIST" else [names[i] if 0 <= i < len(names) else msg.param_id]:
                if name in self._param_values:
                    self._send_item(mav, ("param_value", name))

    def _send(self, mav, name: str, msg) -> None:
        mav.send(msg)            # mavudp.write swallows socket errors; the socket never blocks
        self.stats.sent[name] += 1

    def _encode(self, mav, name: str, sm: Mapping[str, float]):
        ms = int(round(value(sm, "t_s", 0.0) * 1000.0)) & 0xFFFFFFFF
        cls = self._messages.get(name)
        if cls is not None:          # the conex messages carry the columns of their field names
            if name != "CONEX_CONTROLLERS" or any(k in sm for k in CONTROLLER_COLUMNS):
                yield cls(ms, *[value(sm, k) if t == "float" else int(value(sm, k, 0.0) >= 0.5) if k.endswith("_on")
                                else int(value(sm, k, 0.0)) for k, t in zip(cls.fieldnames[1:], cls.fieldtypes[1:])])
        elif name == "NAMED_VALUE_FLOAT":
            for col in NAMED_VALUES:
                if col in sm:
                    yield mav.named_value_float_encode(ms, col.encode(), value(sm, col))
        elif name == "ATTITUDE":          # the aircraft's in a flight, the load's in a tunnel run
            pre = "ac_" if has_aircraft(sm) else ""
            yield mav.attitude_encode(ms, *[value(sm, pre + k, 0.0) * RAD_PER_DEG for k in (
                "phi_deg", "theta_deg", "psi_deg", "p_dps", "q_dps", "r_dps")])
        else:
            lat, lon, alt_ft, vn, ve, vd, hdg = self._position(sm)
            if name == "GLOBAL_POSITION_INT":
                cm_s = [_i16(v * M_PER_FT * 100) for v in (vn, ve, vd)]
                yield mav.global_position_int_encode(
                    ms, round(lat * 1e7), round(lon * 1e7), round(alt_ft * M_PER_FT * 1000),
                    round((alt_ft - self.settings.origin_alt_ft) * M_PER_FT * 1000), *cm_s, round(hdg * 100) % 36000)
            elif name == "VFR_HUD":
                pre = "ac_" if has_aircraft(sm) else ""
                v_kt = value(sm, pre + "airspeed_kt", value(sm, "airspeed_kt", 0.0))
                climb = value(sm, "ac_vs_fps", -vd) if pre else -vd
                yield mav.vfr_hud_encode(v_kt * units.FPS_PER_KT * M_PER_FT, math.hypot(vn, ve) * M_PER_FT,
                                         round(hdg) % 360, 0, alt_ft * M_PER_FT, climb * M_PER_FT)

    def _position(self, sm: Mapping[str, float]):
        """(lat_deg, lon_deg, alt_ft, vn_fps, ve_fps, vd_fps, heading_deg) of the aircraft in a flight, of
        the load (E's origin placed at the configured origin, x north, y east) in a tunnel run."""
        s = self.settings
        if "lat_deg" in sm:
            return (value(sm, "lat_deg", 0.0), value(sm, "lon_deg", 0.0), value(sm, "alt_ft", 0.0),
                    value(sm, "ac_vn_fps", 0.0), value(sm, "ac_ve_fps", 0.0), -value(sm, "ac_vs_fps", 0.0),
                    value(sm, "ac_psi_deg", 0.0) % 360.0)
        euler = [value(sm, k, 0.0) * RAD_PER_DEG for k in ("psi_deg", "theta_deg", "phi_deg")]
        vn, ve, vd = dcm_l_to_e.py_func(*euler) @ [value(sm, k, 0.0) for k in ("u_fps", "v_fps", "w_fps")]
        lat, lon, alt = place(*(value(sm, k, 0.0) for k in ("x_ft", "y_ft", "z_ft")),
                              (s.origin_lat_deg, s.origin_lon_deg, s.origin_alt_ft))
        return lat, lon, alt, vn, ve, vd, value(sm, "psi_deg", 0.0) % 360.0


def _i16(v: float) -> int:
    return 0 if math.isnan(v) else max(-32768, min(32767, round(v)))
