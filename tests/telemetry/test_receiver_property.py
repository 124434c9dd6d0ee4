"""The monitor's receive path under random damage (hypothesis): it never
crashes, every damaged datagram is counted bad, and the intact packets
around the damaged ones still decode."""
import random

from hypothesis import HealthCheck, given, settings, strategies as st

from conex_jsb.telemetry.mavlink.receiver import LinkReceiver, dialect as _dialect


def make_packets(n: int, seed: int = 0) -> list[bytes]:
    d = _dialect()
    mav = d.MAVLink(None, srcSystem=1, srcComponent=1)
    rnd = random.Random(seed)
    out = []
    for i in range(n):
        kind = i % 4
        if kind == 0:
            m = mav.conex_load_state_encode(i * 10, *[rnd.uniform(-50, 50) for _ in range(13)])
        elif kind == 1:
            m = mav.conex_cable_tensions_encode(i * 10, *[rnd.uniform(0, 900) for _ in range(4)], i % 16)
        elif kind == 2:
            m = mav.attitude_encode(i * 10, *[rnd.uniform(-1, 1) for _ in range(6)])
        else:
            m = mav.named_value_float_encode(i * 10, b"phi_deg", rnd.uniform(-10, 10))
        out.append(bytes(m.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return out


PACKETS = make_packets(24)

damage = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 10_000), st.integers(0, 7)),
    st.tuples(st.just("truncate"), st.integers(1, 10_000)),
    st.tuples(st.just("random"), st.binary(min_size=1, max_size=120)),
    st.tuples(st.just("duplicate")),
    st.tuples(st.just("swap")),
    st.tuples(st.just("split"), st.integers(1, 10_000)),
)


def apply(plan):
    """Datagrams to send, the indices of packets that must decode, and how
    many datagrams are damaged (must each be counted)."""
    datagrams, intact, damaged = [], set(), 0
    i = 0
    plan = list(plan)
    for idx, pkt in enumerate(PACKETS):
        op = plan[idx] if idx < len(plan) else None
        if op is None:
            datagrams.append(("ok", idx, pkt))
            intact.add(idx)
        elif op[0] == "flip":
            b = bytearray(pkt)
            pos = op[1] % len(b)
            b[pos] ^= 1 << op[2]
            datagrams.append(("bad", idx, bytes(b)))
            damaged += 1
        elif op[0] == "truncate":
            cut = op[1] % (len(pkt) - 1) + 1          # 1 .. len-1 bytes kept
            datagrams.append(("bad", idx, pkt[:cut]))
            damaged += 1
        elif op[0] == "random":
            datagrams.append(("bad", None, op[1]))
            datagrams.append(("ok", idx, pkt))
            damaged += 1
            intact.add(idx)
        elif op[0] == "duplicate":
            datagrams += [("ok", idx, pkt), ("dup", idx, pkt)]
            intact.add(idx)
        elif op[0] == "swap" and datagrams and datagrams[-1][0] == "ok":
            datagrams.insert(len(datagrams) - 1, ("ok", idx, pkt))   # arrives before its predecessor
            intact.add(idx)
        elif op[0] == "split":
            cut = op[1] % (len(pkt) - 1) + 1
            datagrams += [("split", idx, pkt[:cut]), ("split", idx, pkt[cut:])]
            intact.add(idx)
        else:
            datagrams.append(("ok", idx, pkt))
            intact.add(idx)
    return datagrams, intact, damaged


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(st.none(), damage), max_size=len(PACKETS)))
def test_receive_path_survives_damage(plan):
    datagrams, intact, damaged = apply(plan)
    rx = LinkReceiver()
    decoded = []
    for _, _, data in datagrams:
        decoded += rx.feed(data)                  # never raises
    rx.flush()
    got = [bytes(m.get_msgbuf()) for m in decoded]
    for idx in intact:
        assert PACKETS[idx] in got, f"intact packet {idx} did not decode (plan {plan})"
    for m in got:
        assert m in PACKETS, "a damaged packet decoded as good"
    assert rx.stats.bad >= damaged, f"{damaged} damaged datagrams, {rx.stats.bad} counted bad"
    # exact duplicates are counted, not delivered twice
    assert rx.stats.duplicates == sum(1 for k, _, _ in datagrams if k == "dup")
    assert len(got) == len(set(got))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=300), max_size=20))
def test_random_datagrams_never_crash_and_are_counted(chunks):
    rx = LinkReceiver()
    out = []
    for c in chunks:
        out += rx.feed(c)
    rx.flush()
    assert out == []
    nonempty = sum(1 for c in chunks if c)
    assert rx.stats.bad >= (1 if nonempty else 0)
    assert rx.stats.datagrams == len(chunks)


def test_loss_duplicates_and_reordering_from_sequence_numbers():
    rx = LinkReceiver()
    order = [0, 1, 2, 5, 6, 4, 7, 7, 8]       # 3 lost, 4 late (was counted lost), 7 duplicated
    for i in order:
        rx.feed(PACKETS[i])
    st_ = rx.stats
    assert st_.good == 8
    assert st_.lost == 1                      # 3 is lost; 4 arrived late
    assert st_.out_of_order == 1
    assert st_.duplicates == 1
    assert st_.bad == 0
    assert 0 < st_.loss_fraction < 0.2


def test_several_packets_in_one_datagram_with_a_damaged_one_between():
    bad = bytearray(PACKETS[1])
    bad[12] ^= 0x40
    rx = LinkReceiver()
    got = rx.feed(PACKETS[0] + bytes(bad) + PACKETS[2])
    assert [bytes(m.get_msgbuf()) for m in got] == [PACKETS[0], PACKETS[2]]
    assert rx.stats.bad == 1 and rx.stats.bad_reasons["crc"] == 1


def test_a_truncated_final_datagram_is_counted_at_flush():
    rx = LinkReceiver()
    rx.feed(PACKETS[0])
    rx.feed(PACKETS[1][:9])
    assert rx.stats.bad == 0                  # might still be completed by a split's second half
    rx.flush()
    assert rx.stats.bad == 1 and rx.stats.bad_reasons["truncated"] == 1


def test_a_truncated_datagram_before_a_good_one():
    rx = LinkReceiver()
    got = rx.feed(PACKETS[0][:20]) + rx.feed(PACKETS[1])
    assert [bytes(m.get_msgbuf()) for m in got] == [PACKETS[1]]
    assert rx.stats.bad == 1


def test_a_split_datagram_is_reassembled():
    rx = LinkReceiver()
    got = rx.feed(PACKETS[3][:7]) + rx.feed(PACKETS[3][7:]) + rx.feed(PACKETS[4])
    assert [bytes(m.get_msgbuf()) for m in got] == [PACKETS[3], PACKETS[4]]
    assert rx.stats.bad == 0
