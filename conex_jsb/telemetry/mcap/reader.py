"""Reading conex MCAP logs back, including damaged ones.

The top-level framing (opcode, 8-byte length, body) is walked here so that the
byte offset of a problem is known exactly; every complete record is decoded
by the mcap library's own record reader (chunk CRCs checked). A truncated or
corrupt file yields everything before the damage plus a precise description
of it; ``recover`` writes that salvage out as a well-formed MCAP file.
"""
from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

MAGIC = b"\x89MCAP0\r\n"


class McapLogError(Exception):
    """A log could not be read whole. ``contents`` holds what was salvaged."""

    def __init__(self, message: str, contents: "LogContents | None" = None):
        super().__init__(message)
        self.contents = contents


class TruncatedLogError(McapLogError):
    pass


@dataclass
class LogContents:
    path: Path
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    complete: bool = False           # footer and closing magic present, nothing damaged
    problem: str | None = None       # what is wrong, naming the byte offset
    problem_offset: int | None = None
    records: int = 0                 # complete top-level records read
    offsets: list = field(default_factory=list)   # (byte offset, record kind) of each top-level record
    skipped: list = field(default_factory=list)   # (byte offset, why) of corrupt records skipped over
    good_bytes: int = 0              # length of the undamaged prefix

    def topic_of(self, msg: Message) -> str:
        ch = self.channels.get(msg.channel_id)
        return ch.topic if ch else f"<channel {msg.channel_id}>"

    def iter_json(self, topic: str | None = None) -> Iterator[tuple[str, int, dict]]:
        """(topic, log_time_ns, decoded message) for JSON channels, in file order."""
        for m in self.messages:
            ch = self.channels.get(m.channel_id)
            if ch is None or ch.message_encoding != "json":
                continue
            if topic is not None and ch.topic != topic:
                continue
            yield ch.topic, m.log_time, json.loads(m.data)

    def count(self, topic: str) -> int:
        ids = {cid for cid, ch in self.channels.items() if ch.topic == topic}
        return sum(1 for m in self.messages if m.channel_id in ids)


def _decode_record(raw: bytes) -> list:
    """Decode one complete top-level record (bytes from its opcode on) with the
    mcap library; a chunk yields the records inside it."""
    reader = StreamReader(io.BytesIO(raw), skip_magic=True, validate_crcs=True)
    out = []
    try:
        for rec in reader.records:
            out.append(rec)
    except EndOfFile:
        pass
    return out


def load_log(path: str | Path) -> LogContents:
    """Read everything readable; never raises for damage (see ``problem``)."""
    p = Path(path)
    data = p.read_bytes()
    c = LogContents(path=p)
    n = len(data)
    if n < len(MAGIC) or data[:len(MAGIC)] != MAGIC:
        c.problem = (f"{p}: not an MCAP file (the first 8 bytes are not the MCAP magic)"
                     if n >= len(MAGIC) else f"{p}: truncated at byte {n}: shorter than the MCAP magic")
        c.problem_offset = 0
        return c
    off = len(MAGIC)
    c.good_bytes = off
    while True:
        if off + 9 > n:
            if c.problem is not None:
                c.problem += f"; and truncated at byte {off}"
                return c
            if off == n:
                c.problem = f"{p}: truncated at byte {off}: the file ends without a footer"
            else:
                c.problem = (f"{p}: truncated at byte {off}: an incomplete record header "
                             f"({n - off} of 9 bytes)")
            c.problem_offset = off
            return c
        opcode = data[off]
        (length,) = struct.unpack_from("<Q", data, off + 1)
        end = off + 9 + length
        try:
            name = Opcode(opcode).name
        except ValueError:
            name = f"opcode 0x{opcode:02x}"
        if end > n:
            if c.problem is not None:
                c.problem += f"; and truncated at byte {off}"
                return c
            c.problem = (f"{p}: truncated at byte {off}: a {name} record of {length} bytes starts there "
                         f"but only {n - off - 9} bytes follow")
            c.problem_offset = off
            return c
        c.offsets.append((off, name))
        try:
            recs = _decode_record(data[off:end])
        except Exception as exc:
            # the framing is intact (the length fits the file): skip this record, keep reading
            why = f"corrupt {name} record at byte {off}: {type(exc).__name__}: {exc}"
            c.skipped.append((off, why))
            if c.problem is None:
                c.problem, c.problem_offset = f"{p}: {why}", off
            off = end
            continue
        c.records += 1
        c.good_bytes = end
        for r in recs:
            if isinstance(r, Header):
                c.header = r
            elif isinstance(r, Schema):
                c.schemas[r.id] = r
            elif isinstance(r, Channel):
                c.channels[r.id] = r
            elif isinstance(r, Message):
                c.messages.append(r)
            elif isinstance(r, Metadata):
                c.metadata.append(r)
        off = end
        if opcode == Opcode.FOOTER:
            if data[off:off + len(MAGIC)] != MAGIC:
                c.problem = f"{p}: truncated at byte {off}: the closing magic after the footer is missing"
                c.problem_offset = off
                return c
            c.complete = not c.skipped
            return c


def open_log(path: str | Path) -> LogContents:
    """The whole log; raises TruncatedLogError / McapLogError naming the byte
    offset when it is damaged (the salvage rides on the exception)."""
    c = load_log(path)
    if not c.complete:
        cls = TruncatedLogError if "truncated" in (c.problem or "") else McapLogError
        raise cls(f"{c.problem}; {len(c.messages)} messages before it are intact "
                  f"(conex-jsb log recover {c.path} FIXED.mcap salvages them)", c)
    return c


@dataclass
class RecoverReport:
    messages: int
    channels: int
    schemas: int
    problem: str | None
    dropped_bytes: int


def recover(src: str | Path, dst: str | Path) -> RecoverReport:
    """Write every complete record of ``src`` to a new, well-formed ``dst``."""
    from mcap.writer import Writer

    c = load_log(src)
    if c.header is None:
        raise McapLogError(f"nothing to recover: {c.problem or 'no header record'}", c)
    total = Path(src).stat().st_size
    with open(dst, "wb") as f:
        w = Writer(f)
        w.start(profile=c.header.profile, library=c.header.library or "conex-jsb")
        sid_map, cid_map = {}, {}
        for sid, s in c.schemas.items():
            sid_map[sid] = w.register_schema(s.name, s.encoding, s.data)
        for cid, ch in c.channels.items():
            cid_map[cid] = w.register_channel(ch.topic, ch.message_encoding, sid_map.get(ch.schema_id, 0),
                                              dict(ch.metadata))
        for md in c.metadata:
            w.add_metadata(md.name, dict(md.metadata))
        kept = 0
        for m in c.messages:
            if m.channel_id in cid_map:
                w.add_message(cid_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                kept += 1
        w.finish()
    return RecoverReport(messages=kept, channels=len(cid_map), schemas=len(sid_map), problem=c.problem,
                         dropped_bytes=total - c.good_bytes if not c.complete else 0)


def run_config(c: LogContents) -> dict[str, Any]:
    for _, _, msg in c.iter_json("/conex/run_config"):
        return msg.get("config", {})
    return {}
