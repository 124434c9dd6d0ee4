"""An MCAP file written chunk by chunk, the open chunk's records in one reusable numpy buffer.

The mcap library's Writer builds a chunk in a ``BytesIO`` and its message index number by number (its cost a
message: docs/telemetry.md, Cost). Here render.py's ``emit`` writes the records straight into ``McapFile.buf``, the
message index is kept as numpy blocks, and a chunk is compressed (one reused zstd context) and checksummed
(``fastcrc``: zlib's CRC-32 polynomial, in compiled code) from the buffer in place. Records and layout are the library's,
and every record but the hot ones is serialised by its record classes: header; schemas and channels in the
chunk that first uses them; chunks each followed by their message indexes; metadata between chunks; the
summary (schemas, channels, statistics, chunk and metadata indexes, summary offsets) and the footer's CRC.
"""
from __future__ import annotations

import struct
import zlib
from typing import IO, Mapping

import numpy as np
from fastcrc.crc32 import iso_hdlc as crc32
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex, Schema,
                          Statistics, SummaryOffset)

MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")                 # opcode, length, channel, sequence, log, publish


def _compressor(kind: str, level: int):
    """``(name in the chunk record, compress(buffer) -> bytes)``."""
    if kind == "zstd":
        import zstandard

        return "zstd", zstandard.ZstdCompressor(level=level).compress
    if kind == "lz4":
        import lz4.frame

        return "lz4", lambda b: lz4.frame.compress(b, compression_level=level)
    return "", bytes


def _record(rec) -> bytes:
    rb = RecordBuilder()
    rec.write(rb)
    return rb.end()


class McapFile:
    """A chunked, indexed MCAP file on ``stream`` (opened by the caller, written from its current position,
    not closed here)."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 1 << 20, compression: str = "zstd", level: int = 1):
        self._f, self._pos, self.chunk_size = stream, 0, chunk_size
        self._comp_name, self._compress = _compressor(compression, level)
        self.buf = np.empty(max(2 * chunk_size, 1 << 16), dtype=np.uint8)
        self.n = 0                                     # bytes of the open chunk in buf
        self._ix: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (channel, log ns, offset) blocks
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.channel_counts = np.zeros(8, dtype=np.int64)   # per channel id: messages so far, the next sequence
        self.message_count = 0
        self._t = [2 ** 64, 0, 2 ** 64, 0]               # first and last log time: of the file, of the chunk
        self._chunk_indexes: list[bytes] = []            # ChunkIndex records
        self._metadata_indexes: list[MetadataIndex] = []

    def _write(self, data) -> None:
        self._f.write(data)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC + _record(Header(profile=profile, library=library)))

    def reserve(self, nbytes: int) -> np.ndarray:
        """The chunk buffer, with room for ``nbytes`` more after ``n``."""
        if self.n + nbytes > len(self.buf):
            grown = np.empty(max(self.n + nbytes, 2 * len(self.buf)), dtype=np.uint8)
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
        self._append(_record(s := Schema(id=sid, name=name, encoding=encoding, data=data)))
        self.schemas[sid] = s
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        cid = len(self.channels) + 1
        self.channels[cid] = c = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                         schema_id=schema_id, metadata=dict(metadata or {}))
        if cid >= len(self.channel_counts):
            self.channel_counts = np.concatenate((self.channel_counts, np.zeros(cid + 8, dtype=np.int64)))
        self._append(_record(c))
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        seq = int(self.channel_counts[channel_id])
        self.channel_counts[channel_id] = seq + 1
        off = self._append(_MSG_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id, seq & 0xFFFFFFFF,
                                          log_time, publish_time) + data)
        self.commit(self.n, *(np.array([x], dtype=np.int64) for x in (channel_id, log_time, off)))

    def commit(self, n_end: int, channel: np.ndarray, log_ns: np.ndarray, offsets: np.ndarray) -> None:
        """Records rendered into ``buf[n:n_end]`` (messages of ``channel``, ``log_ns`` at ``offsets`` in the
        chunk, in file order; counted in ``channel_counts`` by the renderer) join the chunk."""
        self.n = n_end
        if len(channel):
            self._ix.append((channel, log_ns, offsets))
            self.message_count += len(channel)
            lo, hi = int(log_ns.min()), int(log_ns.max())
            self._t = [min(self._t[0], lo), max(self._t[1], hi), min(self._t[2], lo), max(self._t[3], hi)]
        if self.n > self.chunk_size:
            self.finalize_chunk()

    def finalize_chunk(self, uncompressed: bool = False) -> None:
        """Compress the open chunk (``uncompressed``: store it as it is, e.g. the small first one: no compressor
        state to set up) and write it and its message indexes."""
        if not self._ix:
            return
        raw = memoryview(self.buf)[:self.n]
        comp_name = "" if uncompressed else self._comp_name
        data = raw if uncompressed else self._compress(raw)
        name, start, (c_start, c_end) = comp_name.encode(), self._pos, self._t[2:]
        self._write(struct.pack("<BQQQQII", Opcode.CHUNK, 32 + len(name) + 8 + len(data), c_start, c_end, self.n,
                                crc32(raw), len(name)) + name + struct.pack("<Q", len(data)))
        self._write(data)
        chunk_len = self._pos - start
        ch, lg, of = (np.concatenate(x) for x in zip(*self._ix))
        order = np.argsort(ch, kind="stable")
        ch, pairs = ch[order], np.column_stack((lg[order], of[order])).astype("<u8")
        cids, first = np.unique(ch, return_index=True)
        ix_start, offsets, parts = self._pos, {}, []
        for cid, a, b in zip(cids.tolist(), first.tolist(), np.append(first[1:], len(ch)).tolist()):
            offsets[cid] = ix_start + sum(map(len, parts))
            body = pairs[a:b].tobytes()
            parts.append(struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(body), cid, len(body)) + body)
        self._write(b"".join(parts))
        self._chunk_indexes.append(_record(ChunkIndex(       # serialised now, not at the end of the run
            message_start_time=c_start, message_end_time=c_end, chunk_start_offset=start,
            chunk_length=chunk_len, message_index_offsets=offsets, message_index_length=self._pos - ix_start,
            compression=comp_name, compressed_size=len(data), uncompressed_size=self.n)))
        self.n, self._t[2:] = 0, [2 ** 64, 0]
        self._ix.clear()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        rec = _record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(rec), name=name))
        self._write(rec)

    def flush(self, uncompressed: bool = False) -> None:
        """The open chunk to the file, the file to the operating system."""
        self.finalize_chunk(uncompressed)
        self._f.flush()

    def finish(self) -> None:
        """The last chunk, the data end and the summary."""
        self.finalize_chunk()
        self._write(_record(DataEnd(data_section_crc=0)))
        summary_start, rb, offsets = self._pos, RecordBuilder(), []
        t0, t1 = (self._t[0], self._t[1]) if self.message_count else (0, 0)
        stats = Statistics(message_count=self.message_count, schema_count=len(self.schemas),
                           channel_count=len(self.channels), attachment_count=0,
                           metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
                           message_start_time=t0, message_end_time=t1,
                           channel_message_counts={cid: int(self.channel_counts[cid]) for cid in self.channels})
        for op, recs in ((Opcode.SCHEMA, self.schemas.values()), (Opcode.CHANNEL, self.channels.values()),
                         (Opcode.STATISTICS, [stats]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                         (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, self._metadata_indexes)):
            g = rb.count
            for r in recs:
                rb.write(r) if isinstance(r, bytes) else r.write(rb)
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
