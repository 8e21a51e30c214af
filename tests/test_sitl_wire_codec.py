"""The pymavlink adapter: garbage never raises, is counted, and cannot swallow the next good datagram."""

from __future__ import annotations

import os

from hypothesis import given, settings
from hypothesis import strategies as st

os.environ["MAVLINK20"] = "1"
from sitl.wire.codec import FrameDecoder, FrameEncoder, mavlink2  # noqa: E402

M = mavlink2


def _frame(seq_enc: FrameEncoder | None = None) -> bytes:
    enc = seq_enc or FrameEncoder(245, 191)
    return enc.pack(enc.factory.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))


def test_encoder_increments_sequence_and_uses_its_ids():
    enc = FrameEncoder(1, 1)
    a, b = _frame(enc), _frame(enc)
    dec = FrameDecoder(datagram_mode=False)
    msgs = dec.feed(a + b).messages
    assert [m.get_seq() for m in msgs] == [0, 1]
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in msgs)
    assert a[0] == 0xFD  # MAVLink 2


def test_truncated_datagram_does_not_swallow_the_next_good_one():
    dec = FrameDecoder(datagram_mode=True)
    good = _frame()
    r1 = dec.feed(good[:7])
    assert r1.bad == 1 and not r1.messages
    r2 = dec.feed(good)
    assert len(r2.messages) == 1 and r2.bad == 0


def test_stream_mode_reassembles_a_frame_split_across_reads():
    dec = FrameDecoder(datagram_mode=False)
    good = _frame()
    assert dec.feed(good[:5]).messages == ()
    assert len(dec.feed(good[5:]).messages) == 1


def test_bit_flipped_frame_is_bad():
    good = bytearray(_frame())
    good[12] ^= 0x10
    r = FrameDecoder(datagram_mode=True).feed(bytes(good))
    assert not r.messages and r.bad >= 1


def test_unknown_message_id_is_bad_not_a_message():
    frame = bytearray(_frame())
    frame[7:10] = (0x3F, 0x3F, 0x00)  # message id 16191: not in the dialect
    r = FrameDecoder(datagram_mode=True).feed(bytes(frame))
    assert not r.messages and r.bad >= 1


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=300), min_size=1, max_size=5), st.booleans())
def test_random_bytes_never_raise_and_a_good_frame_still_decodes_after(chunks, datagram_mode):
    dec = FrameDecoder(datagram_mode=datagram_mode)
    for chunk in chunks:
        dec.feed(chunk)
    if datagram_mode:
        assert len(dec.feed(_frame()).messages) == 1


_F32 = st.floats(width=32, allow_nan=False) | st.sampled_from([0.0, -0.0, float("inf"), float("nan")])


@settings(max_examples=300, deadline=None)
@given(ms=st.integers(0, 2**32 - 1), f=st.lists(_F32, min_size=11, max_size=11), seq=st.integers(0, 255),
       sysid=st.integers(1, 255), compid=st.integers(0, 255))
def test_hand_packed_telemetry_frames_are_pymavlinks_bytes(ms, f, seq, sysid, compid):
    """The hand encoder of the 100 Hz telemetry (codec._HAND_PACKED): byte for byte pymavlink's frames, with the
    same sequence number and counters after, zero fields (trailing-zero stripping) included."""
    def messages(factory):
        return [factory.attitude_encode(ms, *f[:6]),
                factory.attitude_quaternion_encode(ms, *f[:7], f[7:11]),
                factory.attitude_quaternion_encode(ms, *f[:7]),
                factory.local_position_ned_encode(ms, *f[:6]),
                factory.local_position_ned_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]

    hand, ref = FrameEncoder(sysid, compid), FrameEncoder(sysid, compid)
    hand.factory.seq = ref.factory.seq = seq
    for msg_hand, msg_ref in zip(messages(hand.factory), messages(ref.factory)):
        ref.factory.send(msg_ref)
        assert hand.pack(msg_hand) == ref._sink.chunks.pop()
    assert (hand.factory.seq, hand.factory.total_packets_sent, hand.factory.total_bytes_sent) == (
        ref.factory.seq, ref.factory.total_packets_sent, ref.factory.total_bytes_sent)


def test_signed_telemetry_goes_through_pymavlink():
    signed, plain = FrameEncoder(1, 1, signing_secret=b"k" * 32), FrameEncoder(1, 1)
    frame = signed.pack(signed.factory.attitude_encode(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    unsigned = plain.pack(plain.factory.attitude_encode(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0))
    assert frame[2] & M.MAVLINK_IFLAG_SIGNED and len(frame) == len(unsigned) + 13   # the 13-byte signature
    assert len(FrameDecoder(datagram_mode=True, signing_secret=b"k" * 32).feed(frame).messages) == 1
