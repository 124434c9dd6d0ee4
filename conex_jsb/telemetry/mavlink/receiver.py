"""The monitor's receive path: datagrams in, decoded MAVLink messages out, with
link statistics. Pure (no socket): the monitor feeds it what mavutil's socket
returns, and the property tests feed it random and damaged bytes.

Framing is done here, per datagram, so that one damaged packet never swallows
the good ones around it: a candidate packet that fails to decode (bad CRC, bad
length, bad signature, unknown id) is counted once and scanning resumes one
byte later. A packet whose tail is missing is held back and completed from the
next datagram when the two together decode (a split datagram); otherwise it is
counted bad.
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
SIGNATURE_LEN = 13
MAX_PACKET = 10 + 255 + 2 + SIGNATURE_LEN


@dataclass
class SourceStats:
    last_seq: int | None = None
    received: int = 0
    lost: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    last_packet: bytes = b""


@dataclass
class LinkStats:
    datagrams: int = 0
    bytes: int = 0
    good: int = 0
    bad: int = 0
    bad_reasons: collections.Counter = field(default_factory=collections.Counter)
    sources: dict = field(default_factory=dict)
    per_message: collections.Counter = field(default_factory=collections.Counter)
    last_rx_wall_s: float | None = None

    @property
    def lost(self) -> int:
        return sum(s.lost for s in self.sources.values())

    @property
    def duplicates(self) -> int:
        return sum(s.duplicates for s in self.sources.values())

    @property
    def out_of_order(self) -> int:
        return sum(s.out_of_order for s in self.sources.values())

    @property
    def loss_fraction(self) -> float:
        rx = sum(s.received for s in self.sources.values())
        lost = self.lost
        return lost / (rx + lost) if rx + lost else 0.0


class LinkReceiver:
    """Decode MAVLink datagrams with the conex dialect (pymavlink's generated
    decoder, including MAVLink 2 signature checks when a key is given)."""

    def __init__(self, signing_key: bytes | None = None, allow_unsigned: bool = False,
                 rate_window_s: float = 5.0, clock=time.monotonic):
        from .streamer import _dialect

        d = _dialect()
        self._d = d
        self.mav = d.MAVLink(None, srcSystem=255, srcComponent=190)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = False
            self.mav.signing.allow_unsigned_callback = (lambda *_: True) if allow_unsigned else None
        self.stats = LinkStats()
        self._pending = b""
        self._arrivals: dict[str, collections.deque] = collections.defaultdict(
            lambda: collections.deque(maxlen=2000))
        self.rate_window_s = rate_window_s
        self._clock = clock

    # ------------------------------------------------------------------
    def _bad(self, reason: str) -> None:
        self.stats.bad += 1
        self.stats.bad_reasons[reason] += 1

    @staticmethod
    def _candidate_length(buf: bytes, i: int) -> int | None:
        """Total length of the packet starting at buf[i], or None when the
        header itself is incomplete."""
        if buf[i] == MAGIC_V2:
            if len(buf) - i < 10:
                return None
            sig = SIGNATURE_LEN if buf[i + 2] & 0x01 else 0
            return 10 + buf[i + 1] + 2 + sig
        if len(buf) - i < 6:
            return None
        return 6 + buf[i + 1] + 2

    def _try_decode(self, packet: bytes):
        try:
            msg = self.mav.decode(bytearray(packet))
        except Exception as exc:  # pymavlink raises MAVError, struct errors, ...
            text = str(exc)
            reason = ("crc" if "CRC" in text else "signature" if "ignature" in text
                      else "length" if "length" in text else "decode")
            return None, reason
        if msg is None or msg.get_type() in ("UNKNOWN", "BAD_DATA") or type(msg).__name__ == "MAVLink_unknown":
            return None, "unknown-id"
        if packet[0] == MAGIC_V2 and packet[2] & ~0x01:
            return None, "incompat-flags"
        return msg, None

    def feed(self, datagram: bytes) -> list:
        """Decode one datagram; return the good messages, in order."""
        self.stats.datagrams += 1
        self.stats.bytes += len(datagram)
        self.stats.last_rx_wall_s = self._clock()
        out: list = []
        buf = bytes(datagram)
        if self._pending:
            joined = self._pending + buf
            n = self._candidate_length(joined, 0)
            msg = None
            if n is not None and n <= len(joined):
                msg, _ = self._try_decode(joined[:n])
            if msg is not None:
                self._accept(msg, joined[:n], out)
                buf = joined[n:]
            else:
                self._bad("truncated")
            self._pending = b""
        self._scan(buf, out)
        return out

    def flush(self) -> None:
        """End of input: a held-back incomplete packet is bad."""
        if self._pending:
            self._bad("truncated")
            self._pending = b""

    def _scan(self, buf: bytes, out: list) -> None:
        i, n = 0, len(buf)
        in_junk = False          # one bad count per damaged stretch, not per byte
        while i < n:
            b = buf[i]
            if b != MAGIC_V2 and b != MAGIC_V1:
                j = min((k for k in (buf.find(b"\xfd", i), buf.find(b"\xfe", i)) if k >= 0), default=n)
                if not in_junk:
                    self._bad("junk")
                    in_junk = True
                i = j
                continue
            total = self._candidate_length(buf, i)
            if total is None or i + total > n:
                # incomplete: hold it back for the next datagram (a split), unless
                # it is too long to be a packet
                if n - i <= MAX_PACKET:
                    self._pending = buf[i:]
                    return
                if not in_junk:
                    self._bad("length")
                    in_junk = True
                i += 1
                continue
            msg, reason = self._try_decode(buf[i:i + total])
            if msg is None:
                if not in_junk:
                    self._bad(reason)
                    in_junk = True
                i += 1
                continue
            self._accept(msg, buf[i:i + total], out)
            in_junk = False
            i += total

    def _accept(self, msg, packet: bytes, out: list) -> None:
        st = self.stats
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        src = st.sources.get(key)
        if src is None:
            src = st.sources[key] = SourceStats()
        seq = msg.get_seq()
        if src.last_seq is not None:
            gap = (seq - src.last_seq - 1) % 256
            if gap == 255:                   # same seq again
                if packet == src.last_packet:
                    src.duplicates += 1
                    return                   # an exact duplicate is not delivered twice
            elif gap >= 128:                 # behind the newest: a late (reordered) packet
                src.out_of_order += 1
                if src.lost:
                    src.lost -= 1            # it was counted lost when the gap opened
                src.received += 1
                self._deliver(msg, out)
                return
            else:
                src.lost += gap
        src.last_seq = seq
        src.last_packet = packet
        src.received += 1
        self._deliver(msg, out)

    def _deliver(self, msg, out: list) -> None:
        name = msg.get_type()
        self.stats.good += 1
        self.stats.per_message[name] += 1
        self._arrivals[name].append(self._clock())
        out.append(msg)

    def rates_hz(self) -> dict[str, float]:
        """Received rate per message type: arrivals within the last
        ``rate_window_s``, over the span they cover (0 with fewer than two)."""
        now = self._clock()
        out = {}
        for name, q in self._arrivals.items():
            recent = [t for t in q if now - t <= self.rate_window_s]
            span = recent[-1] - recent[0] if len(recent) >= 2 else 0.0
            out[name] = (len(recent) - 1) / span if span > 0 else 0.0
        return out
