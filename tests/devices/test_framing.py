"""Frame encode/decode round trips, CRC and resynchronisation on a noisy byte stream."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrlab.devices import framing
from mrlab.devices.framing import FrameError, FrameType, StreamDecoder
from mrlab.devices.port import DeviceCommand

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(st.lists(finite, min_size=21, max_size=21), st.integers(0, 2**32 - 1), st.integers(0, 2**64 - 1),
       st.integers(0, 0xFFFF))  # fmt: skip
def test_sample_frame_round_trip(values, seq, stamp, flags):
    sample = dict(zip(framing.SAMPLE_FIELDS, values))
    data = framing.encode(FrameType.SAMPLE, seq, stamp, framing.sample_payload(sample), flags)
    fr = framing.decode(data)
    assert (fr.type, fr.seq, fr.stamp_us, fr.flags) == (FrameType.SAMPLE, seq, stamp, flags)
    assert framing.parse_sample(fr.payload) == sample  # float64 bytes: exact


@given(st.lists(finite, min_size=6, max_size=6), st.integers(0, 7), st.booleans())
def test_command_frame_round_trip(values, loop, estop):
    cmd = DeviceCommand(*values, pressure_loop=loop, estop=estop)
    data = framing.encode(FrameType.COMMAND, 7, 0, framing.command_payload(cmd), framing.command_flags(cmd))
    back = framing.parse_command(framing.decode(data))
    assert (back.q1_m, back.q2_m, back.z_m, back.line1_pa, back.line2_pa, back.line3_pa) == tuple(values)
    assert back.pressure_loop == loop and back.estop == estop
    assert math.isnan(back.human_q1_m)  # human inputs never travel over the link


def test_decode_rejects_each_corruption_with_a_reason():
    good = framing.encode(FrameType.HELLO_ACK, 1, 2, framing.rate_payload(500.0))
    assert framing.parse_rate(framing.decode(good).payload) == 500.0
    with pytest.raises(FrameError, match="magic"):
        framing.decode(b"\x00\x00" + good[2:])
    with pytest.raises(FrameError, match="CRC"):
        framing.decode(good[:-5] + bytes([good[-5] ^ 1]) + good[-4:])
    with pytest.raises(FrameError, match="length"):
        framing.decode(good + b"\x00")
    with pytest.raises(FrameError, match="shorter"):
        framing.decode(good[:10])
    wrong_size = framing.encode(FrameType.SAMPLE, 1, 2, b"\x00" * 8)
    with pytest.raises(FrameError, match="payload"):
        framing.decode(wrong_size)


@given(
    st.lists(st.tuples(st.binary(max_size=40), st.integers(0, 2**32 - 1)), min_size=1, max_size=12),
    st.integers(1, 64),
)
def test_stream_decoder_recovers_every_frame_between_garbage(chunks, split):
    """Garbage between frames (even containing a magic byte pair) never loses a good frame
    that follows it, in any chunking of the stream. Garbage cannot fake a frame: a false
    magic + header would also need a matching CRC-32 (odds 2^-32 per attempt)."""
    stream = b""
    seqs = []
    for garbage, seq in chunks:
        stream += garbage + framing.encode(FrameType.HELLO, seq, 0)
        seqs.append(seq)
    dec = StreamDecoder()
    got = []
    for i in range(0, len(stream), split):
        got += [f.seq for f in dec.feed(stream[i : i + split]) if f.type is FrameType.HELLO]
    assert got[-len(seqs):] == seqs


def test_stream_decoder_drops_a_corrupted_frame_and_keeps_the_next():
    a = framing.encode(FrameType.HELLO, 1, 0)
    b = bytearray(framing.encode(FrameType.HELLO, 2, 0))
    b[10] ^= 0xFF
    c = framing.encode(FrameType.HELLO, 3, 0)
    dec = StreamDecoder()
    assert [f.seq for f in dec.feed(a + bytes(b) + c)] == [1, 3]
    assert dec.crc_errors == 1


def test_seq_tracker_counts_gaps_and_drops_stale_across_wrap():
    t = framing.SeqTracker()
    assert t.accept(2**32 - 2) and t.accept(2**32 - 1) and t.accept(2)  # wrap, 0 and 1 lost
    assert t.gaps == 2
    assert not t.accept(1) and t.stale == 1
