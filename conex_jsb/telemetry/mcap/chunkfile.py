"""An MCAP file written chunk by chunk, with the open chunk's records in one
reusable numpy buffer.

The mcap library's Writer builds a chunk in a ``BytesIO`` (every record copied
in, the buffer copied out again at the end, a fresh one per chunk) and its
message index number by number. Here the records are rendered straight into
``McapFile.buf`` (render.py's ``emit``: no copy between rendering and
compressing), the message index is kept as numpy blocks, and a chunk is
compressed and checksummed from the buffer in place (zstd at a chosen level
with one reused context; the CRC by ``fastcrc`` when it is installed, else
zlib: the same CRC-32). The records and the file layout are the library's:
header, schema and channel records in the chunk that first uses them,
chunks each followed by their message indexes, metadata records between
chunks, and a summary (schemas, channels, statistics, chunk indexes,
metadata indexes, summary offsets) with the footer's CRC. The other records
are serialised by the mcap library's own record classes.
"""
from __future__ import annotations

import struct
import zlib
from typing import IO, Mapping

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

try:
    from fastcrc.crc32 import iso_hdlc as crc32     # zlib's CRC-32, about 10x faster
except ImportError:  # pragma: no cover - fastcrc is a dependency
    crc32 = zlib.crc32

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")                 # opcode, length, channel, sequence, log, publish
_CHUNK_HEAD = struct.Struct("<BQQQQI")               # opcode, length, start, end, uncompressed size, crc
COMPRESSIONS = ("zstd", "lz4", "none")


def _compressor(kind: str, level: int):
    """``(name in the chunk record, compress(buffer) -> bytes)``."""
    if kind == "zstd":
        import zstandard

        return "zstd", zstandard.ZstdCompressor(level=level).compress
    if kind == "lz4":
        import lz4.frame

        return "lz4", lambda b: lz4.frame.compress(b, compression_level=level)
    if kind == "none":
        return "", bytes
    raise ValueError(f"compression {kind!r}: expected one of {', '.join(COMPRESSIONS)}")


def _record(rec) -> bytes:
    rb = RecordBuilder()
    rec.write(rb)
    return rb.end()


class McapFile:
    """A chunked, indexed MCAP file on ``stream`` (opened by the caller,
    written from its current position, not closed here)."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 1 << 20, compression: str = "zstd", level: int = 1):
        self._f = stream
        self._pos = 0                                  # bytes written to the stream so far
        self.chunk_size = chunk_size
        self._comp_name, self._compress = _compressor(compression, level)
        self.buf = np.empty(max(2 * chunk_size, 1 << 16), dtype=np.uint8)
        self.n = 0                                     # bytes of the open chunk in buf
        self._ix: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (channel, log ns, offset) blocks
        self._ix_one: list[tuple[int, int, int]] = []
        self._c_msgs = 0
        self._c_start = self._c_end = 0
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_counts = np.zeros(8, dtype=np.int64)
        self.message_count = 0
        self._t_start = self._t_end = 0
        self._chunk_indexes: list[bytes] = []            # ChunkIndex records
        self._metadata_indexes: list[MetadataIndex] = []

    # -- the data section ----------------------------------------------------
    def _write(self, data) -> None:
        self._f.write(data)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC + _record(Header(profile=profile, library=library)))

    def reserve(self, nbytes: int) -> np.ndarray:
        """The chunk buffer, with room for ``nbytes`` more after ``n``."""
        need = self.n + nbytes
        if need > len(self.buf):
            grown = np.empty(max(need, 2 * len(self.buf)), dtype=np.uint8)
            grown[:self.n] = self.buf[:self.n]
            self.buf = grown
        return self.buf

    def _append(self, data: bytes) -> int:
        off = self.n
        self.reserve(len(data))[off:off + len(data)] = np.frombuffer(data, dtype=np.uint8)
        self.n = off + len(data)
        return off

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self.schemas) + 1
        s = self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._append(_record(s))
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        cid = len(self.channels) + 1
        c = self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                          schema_id=schema_id, metadata=dict(metadata or {}))
        if cid >= len(self.channel_counts):
            self.channel_counts = np.concatenate((self.channel_counts, np.zeros(cid + 8, dtype=np.int64)))
        self._append(_record(c))
        return cid

    def _times(self, t_min: int, t_max: int, n: int) -> None:
        if self.message_count == 0:
            self._t_start, self._t_end = t_min, t_max
        else:
            self._t_start, self._t_end = min(self._t_start, t_min), max(self._t_end, t_max)
        self.message_count += n
        if self._c_msgs == 0:
            self._c_start, self._c_end = t_min, t_max
        else:
            self._c_start, self._c_end = min(self._c_start, t_min), max(self._c_end, t_max)
        self._c_msgs += n

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0) -> None:
        off = self._append(_MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, sequence & 0xFFFFFFFF,
                                          log_time, publish_time) + data)
        self._ix_one.append((channel_id, log_time, off))
        self.channel_counts[channel_id] += 1
        self._times(log_time, log_time, 1)
        self._maybe_finalize()

    def commit(self, n_end: int, channel: np.ndarray, log_ns: np.ndarray, offsets: np.ndarray) -> None:
        """Records rendered into ``buf[n:n_end]`` (messages of ``channel``,
        ``log_ns`` at ``offsets`` in the chunk, in file order) join the chunk."""
        self.n = n_end
        k = len(channel)
        if k:
            if self._ix_one:
                self._flush_single_index()
            self._ix.append((channel, log_ns, offsets))
            self.channel_counts += np.bincount(channel, minlength=len(self.channel_counts))
            self._times(int(log_ns.min()), int(log_ns.max()), k)
        self._maybe_finalize()

    def _flush_single_index(self) -> None:
        a = np.array(self._ix_one, dtype=np.int64).reshape(-1, 3)
        self._ix.append((a[:, 0], a[:, 1], a[:, 2]))
        self._ix_one.clear()

    def _maybe_finalize(self) -> None:
        if self.n > self.chunk_size:
            self.finalize_chunk()

    def finalize_chunk(self, uncompressed: bool = False) -> None:
        """Compress the open chunk (``uncompressed``: store it as it is, e.g.
        the small first one: no compressor state to set up) and write it and
        its message indexes."""
        if self._c_msgs == 0:
            return
        raw = memoryview(self.buf)[:self.n]
        comp_name = "" if uncompressed else self._comp_name
        data = raw if uncompressed else self._compress(raw)
        name = comp_name.encode()
        start = self._pos
        body_len = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(data)
        self._write(_CHUNK_HEAD.pack(Opcode.CHUNK, body_len, self._c_start, self._c_end, self.n, crc32(raw))
                    + struct.pack("<I", len(name)) + name + struct.pack("<Q", len(data)))
        self._write(data)
        chunk_len = self._pos - start
        if self._ix_one:
            self._flush_single_index()
        ch, lg, of = (np.concatenate(x) for x in zip(*self._ix)) if len(self._ix) > 1 else self._ix[0]
        order = np.argsort(ch, kind="stable")
        ch, pairs = ch[order], np.column_stack((lg[order], of[order])).astype("<u8")
        cids, first = np.unique(ch, return_index=True)
        bounds = np.append(first, len(ch))
        ix_start = self._pos
        offsets = {}
        parts = []
        at = ix_start
        for cid, a, b in zip(cids.tolist(), bounds[:-1].tolist(), bounds[1:].tolist()):
            body = pairs[a:b].tobytes()
            offsets[cid] = at
            part = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(body), cid, len(body)) + body
            parts.append(part)
            at += len(part)
        self._write(b"".join(parts))
        self._chunk_indexes.append(_record(ChunkIndex(       # serialised now, not at the end of the run
            message_start_time=self._c_start, message_end_time=self._c_end, chunk_start_offset=start,
            chunk_length=chunk_len, message_index_offsets=offsets, message_index_length=self._pos - ix_start,
            compression=comp_name, compressed_size=len(data), uncompressed_size=self.n)))
        self.n = 0
        self._ix.clear()
        self._c_msgs = 0

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        rec = _record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec), name=name))
        self._write(rec)

    def flush(self, uncompressed: bool = False) -> None:
        """The open chunk to the file, the file to the operating system."""
        self.finalize_chunk(uncompressed)
        self._f.flush()

    # -- the summary -----------------------------------------------------------
    def finish(self) -> None:
        self.finalize_chunk()
        self._write(_record(DataEnd(data_section_crc=0)))
        summary_start = self._pos
        rb = RecordBuilder()
        offsets = []
        counts = {cid: int(self.channel_counts[cid]) for cid in self.channels}
        stats = Statistics(message_count=self.message_count, schema_count=len(self.schemas),
                           channel_count=len(self.channels), attachment_count=0,
                           metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
                           message_start_time=self._t_start, message_end_time=self._t_end,
                           channel_message_counts=counts)
        for op, recs in ((Opcode.SCHEMA, self.schemas.values()), (Opcode.CHANNEL, self.channels.values()),
                         (Opcode.STATISTICS, [stats]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                         (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, self._metadata_indexes)):
            g = rb.count
            for r in recs:
                if isinstance(r, bytes):
                    rb.write(r)
                else:
                    r.write(rb)
            offsets.append(SummaryOffset(group_opcode=op, group_start=summary_start + g, group_length=rb.count - g))
        summary_offset_start = summary_start + rb.count
        for o in offsets:
            o.write(rb)
        summary = rb.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start),
                         zlib.crc32(summary))
        self._write(summary)
        self._write(_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                   summary_crc=crc)) + MAGIC)
        self._f.flush()
