"""Reading conex MCAP logs back, including damaged ones: everything before the damage plus where it is
(the mcap library's readers stop at the first damage and do not say where); ``recover`` writes that salvage
as a well-formed MCAP file (the mcap library's Writer)."""
from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from .chunkfile import MAGIC


class McapLogError(ValueError):
    """A log could not be read whole (a bad input: the commands report it in one line). ``contents`` holds
    what was salvaged."""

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
            if ch is not None and ch.message_encoding == "json" and topic in (None, ch.topic):
                yield ch.topic, m.log_time, json.loads(m.data)

    def count(self, topic: str) -> int:
        ids = {cid for cid, ch in self.channels.items() if ch.topic == topic}
        return sum(1 for m in self.messages if m.channel_id in ids)

    def _fail(self, off: int, why: str) -> "LogContents":
        """Note the damage at byte ``off`` (after a corrupt record skipped: "and truncated there")."""
        if self.problem is not None:
            self.problem += f"; and truncated at byte {off}"
        else:
            self.problem, self.problem_offset = f"{self.path}: {why}", off
        return self


def load_log(path: str | Path) -> LogContents:
    """Read everything readable; never raises for damage (see ``problem``). Each complete top-level record
    (opcode, 8-byte length, body: walked here, so the byte offset of a problem is known) is decoded by the
    mcap library's record reader, chunk CRCs checked; a corrupt one is skipped by its length."""
    c = LogContents(path=Path(path))
    data = c.path.read_bytes()
    n = len(data)
    if data[:len(MAGIC)] != MAGIC:
        return c._fail(0, "not an MCAP file (the first 8 bytes are not the MCAP magic)" if n >= len(MAGIC)
                       else f"truncated at byte {n}: shorter than the MCAP magic")
    off = c.good_bytes = len(MAGIC)
    while True:
        if off + 9 > n:
            return c._fail(off, f"truncated at byte {off}: " + ("the file ends without a footer" if off == n else
                                                                f"an incomplete record header ({n - off} of 9 bytes)"))
        opcode, (length,) = data[off], struct.unpack_from("<Q", data, off + 1)
        end = off + 9 + length
        name = Opcode(opcode).name if opcode in Opcode._value2member_map_ else f"opcode 0x{opcode:02x}"
        if end > n:
            return c._fail(off, f"truncated at byte {off}: a {name} record of {length} bytes starts there "
                                f"but only {n - off - 9} bytes follow")
        c.offsets.append((off, name))
        recs = []
        try:
            for r in StreamReader(io.BytesIO(data[off:end]), skip_magic=True, validate_crcs=True).records:
                recs.append(r)
        except EndOfFile:
            pass
        except Exception as exc:      # the framing is intact (the length fits the file): skip it, read on
            why = f"corrupt {name} record at byte {off}: {type(exc).__name__}: {exc}"
            c.skipped.append((off, why))
            if c.problem is None:
                c.problem, c.problem_offset = f"{c.path}: {why}", off
            off = end
            continue
        c.good_bytes = off = end
        for r in recs:
            if isinstance(r, Header):
                c.header = r
            elif isinstance(r, (Schema, Channel)):
                (c.schemas if isinstance(r, Schema) else c.channels)[r.id] = r
            elif isinstance(r, (Message, Metadata)):
                (c.messages if isinstance(r, Message) else c.metadata).append(r)
        if opcode == Opcode.FOOTER:
            if data[off:off + len(MAGIC)] != MAGIC:
                return c._fail(off, f"truncated at byte {off}: the closing magic after the footer is missing")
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
    with open(dst, "wb") as f:
        w = Writer(f)
        w.start(profile=c.header.profile, library=c.header.library or "conex-jsb")
        sids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in c.schemas.items()}
        cids = {cid: w.register_channel(ch.topic, ch.message_encoding, sids.get(ch.schema_id, 0), dict(ch.metadata))
                for cid, ch in c.channels.items()}
        for md in c.metadata:
            w.add_metadata(md.name, dict(md.metadata))
        kept = [m for m in c.messages if m.channel_id in cids]
        for m in kept:
            w.add_message(cids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return RecoverReport(messages=len(kept), channels=len(cids), schemas=len(sids), problem=c.problem,
                         dropped_bytes=0 if c.complete else Path(src).stat().st_size - c.good_bytes)


def run_config(c: LogContents) -> dict[str, Any]:
    for _, _, msg in c.iter_json("/conex/run_config"):
        return msg.get("config", {})
    return {}
