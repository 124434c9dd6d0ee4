"""The monitor's receive path: datagrams in, decoded MAVLink messages out, with link statistics. Pure (no
socket): the monitor feeds it what mavutil's socket returns, the property tests random and damaged bytes.

Framing is done here, per datagram, so that one damaged packet never swallows the good ones around it
(pymavlink's parser, given a damaged length, consumes the bytes of the packets after it): a candidate
packet that fails pymavlink's decoder (bad CRC, length, signature, unknown id) is counted once per damaged
stretch and scanning resumes one byte later. A packet whose tail is missing is held back and completed from
the next datagram when the two together decode (a split datagram); otherwise it is counted bad.
"""
from __future__ import annotations

import collections
import time
from dataclasses import dataclass, field

MAX_PACKET = 10 + 255 + 2 + 13        # MAVLink 2 header, payload, CRC, signature
SIGNING_EPOCH_UNIX_S = 1420070400     # 2015-01-01 UTC, MAVLink 2 signing's time origin


def signing_timestamp() -> int:
    """Now as a MAVLink 2 signing timestamp: 10 us units since 2015-01-01 UTC (the protocol's epoch)."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def packet_length(buf: bytes, i: int) -> int | None:
    """Length of the packet starting at ``buf[i]`` by its header; None when the header is incomplete."""
    if buf[i] == 0xFD:
        return 12 + buf[i + 1] + (13 if buf[i + 2] & 0x01 else 0) if len(buf) - i >= 10 else None
    return 8 + buf[i + 1] if len(buf) - i >= 6 else None


@dataclass
class LinkStats:
    datagrams: int = 0
    bytes: int = 0
    good: int = 0
    bad: int = 0
    bad_reasons: collections.Counter = field(default_factory=collections.Counter)
    per_message: collections.Counter = field(default_factory=collections.Counter)
    received: int = 0              # by sequence number, over every source: received, lost, ...
    lost: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    last_rx_wall_s: float | None = None

    @property
    def loss_fraction(self) -> float:
        return self.lost / (self.received + self.lost) if self.received + self.lost else 0.0

    def summary(self) -> str:
        return (f"received {self.good} good, {self.bad} bad, {self.lost} lost ({100 * self.loss_fraction:.2f} %), "
                f"{self.duplicates} duplicate, {self.out_of_order} late")


def dialect():
    """The generated conex dialect module (conex.xml on pymavlink's common set), imported on first use: it is
    large, and `config show` or a tunnel run without telemetry never needs it."""
    from . import conex_dialect

    return conex_dialect


class LinkReceiver:
    """Decode MAVLink datagrams with the conex dialect (pymavlink's generated decoder, including MAVLink 2
    signature checks when a key is given)."""

    def __init__(self, signing_key: bytes | None = None, allow_unsigned=False,
                 rate_window_s: float = 5.0, clock=time.monotonic):
        """``allow_unsigned`` (with a key): True, unsigned or wrongly signed messages are delivered too; a
        callable ``(mav, msg_id) -> bool`` decides per message (pymavlink's ``allow_unsigned_callback``). A
        signed stream must start within a minute of the wall clock now (an old recording replayed is refused)."""

        self.mav = dialect().MAVLink(None, srcSystem=255, srcComponent=190)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = False
            self.mav.signing.timestamp = signing_timestamp()
            self.mav.signing.allow_unsigned_callback = allow_unsigned if callable(allow_unsigned) else \
                (lambda *_: True) if allow_unsigned else None
        self.stats = LinkStats()
        self._pending = b""
        self._last: dict[tuple[int, int], tuple[int, bytes]] = {}     # source -> (sequence, packet)
        self._arrivals = collections.defaultdict(lambda: collections.deque(maxlen=2000))
        self.rate_window_s = rate_window_s
        self._clock = clock

    def _bad(self, reason: str) -> None:
        self.stats.bad += 1
        self.stats.bad_reasons[reason] += 1

    def _decode(self, packet: bytes):
        """(message, None) or (None, why not)."""
        try:
            msg = self.mav.decode(bytearray(packet))
        except Exception as exc:  # pymavlink raises MAVError, struct errors, ...
            text = str(exc)
            return None, ("crc" if "CRC" in text else "signature" if "ignature" in text
                          else "length" if "length" in text else "decode")
        if msg is None or msg.get_type() in ("UNKNOWN", "BAD_DATA") or type(msg).__name__ == "MAVLink_unknown":
            return None, "unknown-id"
        return (None, "incompat-flags") if packet[0] == 0xFD and packet[2] & ~0x01 else (msg, None)

    def feed(self, datagram: bytes) -> list:
        """Decode one datagram; return the good messages, in order."""
        st, out, buf = self.stats, [], bytes(datagram)
        st.datagrams += 1
        st.bytes += len(buf)
        st.last_rx_wall_s = self._clock()
        if self._pending:
            joined, self._pending = self._pending + buf, b""
            n = packet_length(joined, 0)
            msg = self._decode(joined[:n])[0] if n is not None and n <= len(joined) else None
            if msg is not None:
                self._accept(msg, joined[:n], out)
                buf = joined[n:]
            else:
                self._bad("truncated")
        i, in_junk = 0, False          # one bad count per damaged stretch, not per byte
        while i < len(buf):
            if buf[i] not in (0xFD, 0xFE):
                reason, step = "junk", min([k for k in (buf.find(b"\xfd", i), buf.find(b"\xfe", i)) if k >= 0]
                                           or [len(buf)]) - i
            else:
                n = packet_length(buf, i)
                if n is None or i + n > len(buf):
                    if len(buf) - i <= MAX_PACKET:       # incomplete: perhaps a split, held for the next datagram
                        self._pending = buf[i:]
                        return out
                    msg, reason = None, "length"
                else:
                    msg, reason = self._decode(buf[i:i + n])
                if msg is not None:
                    self._accept(msg, buf[i:i + n], out)
                    i, in_junk = i + n, False
                    continue
                step = 1
            if not in_junk:
                self._bad(reason)
                in_junk = True
            i += step
        return out

    def flush(self) -> None:
        """End of input: a held-back incomplete packet is bad."""
        if self._pending:
            self._bad("truncated")
            self._pending = b""

    def _accept(self, msg, packet: bytes, out: list) -> None:
        st, key, seq = self.stats, (msg.get_srcSystem(), msg.get_srcComponent()), msg.get_seq()
        last = self._last.get(key)
        gap = None if last is None else (seq - last[0] - 1) % 256
        if gap == 255 and packet == last[1]:
            st.duplicates += 1               # an exact duplicate is not delivered twice
            return
        if gap is not None and 128 <= gap < 255:        # behind the newest: a late (reordered) packet
            st.out_of_order += 1
            st.lost -= 1 if st.lost else 0   # it was counted lost when the gap opened
        else:
            st.lost += gap if gap is not None and gap < 128 else 0
            self._last[key] = (seq, packet)
        st.received += 1
        st.good += 1
        st.per_message[msg.get_type()] += 1
        self._arrivals[msg.get_type()].append(self._clock())
        out.append(msg)

    def rates_hz(self) -> dict[str, float]:
        """Received rate per message type: arrivals within the last ``rate_window_s``, over the span they
        cover (0 with fewer than two)."""
        now, out = self._clock(), {}
        for name, q in self._arrivals.items():
            recent = [t for t in q if now - t <= self.rate_window_s]
            span = recent[-1] - recent[0] if len(recent) >= 2 else 0.0
            out[name] = (len(recent) - 1) / span if span > 0 else 0.0
        return out
