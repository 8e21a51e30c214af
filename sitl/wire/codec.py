"""The SITL's one adapter around pymavlink: MAVLink 2 frame decoding that survives garbage, and encoding.

pymavlink is used as a codec only (no ``mavutil`` connections): bytes in, messages out, and messages in, bytes
out, so the same endpoint code runs over UDP and over the lockstep's in-memory pipe.
"""

from __future__ import annotations

import operator
import os
import struct
import time

os.environ.setdefault("MAVLINK20", "1")

from dataclasses import dataclass  # noqa: E402

from dockconfig.signing import signing_secret  # noqa: F401 - one rule for both ends (re-exported)
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

MAVLinkMessage = mavlink2.MAVLink_message
_mcrf4xx = mavlink2.mcrf4xx    # fastcrc's CRC-16/MCRF4XX, the function pymavlink's own x25crc calls (None without)
MAVLinkFactory = mavlink2.MAVLink
_Unknown = mavlink2.MAVLink_unknown
_SIGNATURE_REASON = "Invalid signature"
_SIGNING_EPOCH_S = 1420070400  # MAVLink 2 signing timestamps count 10 us units since 2015-01-01


@dataclass(frozen=True)
class Decoded:
    """What one chunk of received bytes held: good messages (with their raw frames) and how many bad pieces."""

    messages: tuple[MAVLinkMessage, ...]
    bad: int
    bad_reasons: tuple[str, ...]
    bad_signature: int = 0  # well-formed frames dropped because signing is on and they are unsigned/badly signed


class FrameDecoder:
    """Feeds bytes to pymavlink's parser in robust mode; no exception leaves :meth:`feed`.

    ``datagram_mode`` (UDP): a datagram is a unit; bytes left over at its end are a truncated frame, counted bad
    and dropped, so a truncated datagram cannot swallow the start of the next good one.
    """

    def __init__(self, *, datagram_mode: bool, signing_secret: bytes | None = None) -> None:
        self._datagram_mode = datagram_mode
        # One signing state for the link's life (replay protection keeps per-stream timestamps), shared by
        # every parser instance this decoder makes after a reset.
        self._signing = mavlink2.MAVLinkSigning()
        if signing_secret is not None:
            self._signing.secret_key = signing_secret
            self._signing.allow_unsigned_callback = None  # unsigned in = dropped
        self._mav = self._new_parser()

    def _new_parser(self) -> mavlink2.MAVLink:
        mav = mavlink2.MAVLink(None)
        mav.robust_parsing = True
        mav.signing = self._signing
        return mav

    def feed(self, data: bytes) -> Decoded:
        good: list[MAVLinkMessage] = []
        reasons: list[str] = []
        try:
            msgs = self._mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink may raise on inputs robust mode does not cover; never let it out
            msgs = []
            reasons.append(f"parser exception: {type(exc).__name__}: {exc}")
            self._mav = self._new_parser()
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                reasons.append(str(getattr(msg, "reason", "bad data")))
            elif isinstance(msg, _Unknown):
                # An id outside the dialect: pymavlink cannot check its CRC (no crc_extra), so it is not
                # evidence of a valid sender and must not latch a remote address.
                reasons.append(f"unknown message id {msg.get_msgId()}")
            else:
                good.append(msg)
        if self._datagram_mode and self._mav.buf_len() > 0:
            reasons.append("truncated frame at end of datagram")
            self._mav = self._new_parser()
        unsigned = sum(1 for r in reasons if r == _SIGNATURE_REASON)
        bad = tuple(r for r in reasons if r != _SIGNATURE_REASON) if unsigned else tuple(reasons)
        return Decoded(tuple(good), len(bad), bad, unsigned)


class _Collector:
    """File-like sink pymavlink writes packed frames into."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.chunks.append(bytes(data))


def _fields(*names: str):
    return operator.attrgetter(*names)


def _attitude_quaternion_fields(msg: MAVLinkMessage) -> tuple:
    o = msg.repr_offset_q
    return (msg.time_boot_ms, msg.q1, msg.q2, msg.q3, msg.q4, msg.rollspeed, msg.pitchspeed, msg.yawspeed,
            o[0], o[1], o[2], o[3])


# The 100 Hz telemetry (three quarters of the frames a lockstep trial sends): their payload fields in the order
# each class's pymavlink ``pack`` hands them to its ``unpacker`` (tests/test_sitl_wire_codec.py checks the
# frames byte for byte against pymavlink's).
_HAND_PACKED = {
    mavlink2.MAVLink_attitude_message: _fields("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed",
                                               "yawspeed"),
    mavlink2.MAVLink_attitude_quaternion_message: _attitude_quaternion_fields,
    mavlink2.MAVLink_local_position_ned_message: _fields("time_boot_ms", "x", "y", "z", "vx", "vy", "vz"),
}
_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


class FrameEncoder:
    """Packs messages as one MAVLink 2 system/component, keeping the sequence number like a real autopilot.

    Unsigned frames of the hot telemetry messages (``_HAND_PACKED``) are built here with pymavlink's own steps
    (its payload struct, trailing zeros stripped down to one byte, the v2 header, CRC-16/MCRF4XX over header and
    payload and the message's CRC extra): the same bytes without its per-message header object, CRC object and
    byte-array copies (the SITL sends some 400 of them per simulated second). Everything else goes through
    pymavlink."""

    def __init__(self, sysid: int, compid: int = 1, signing_secret: bytes | None = None) -> None:
        self._sink = _Collector()
        self.factory = mavlink2.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)
        if signing_secret is not None:
            sg = self.factory.signing
            sg.secret_key = signing_secret
            sg.sign_outgoing = True
            sg.link_id = 0
            # Wall clock on purpose: a receiver rejects a new stream whose timestamps are far in its past.
            sg.timestamp = int(max(0.0, time.time() - _SIGNING_EPOCH_S) * 100_000)

    def pack(self, msg: MAVLinkMessage) -> bytes:
        fields = _HAND_PACKED.get(type(msg))
        factory = self.factory
        if fields is None or factory.signing.sign_outgoing or factory.send_callback is not None or _mcrf4xx is None:
            factory.send(msg)
            return self._sink.chunks.pop()
        payload = msg.unpacker.pack(*fields(msg))
        payload = payload.rstrip(b"\0") or payload[:1]    # MAVLink 2 drops trailing zeros, keeps one byte
        msg_id = msg.id
        head = _V2_HEADER.pack(253, len(payload), 0, 0, factory.seq, factory.srcSystem, factory.srcComponent,
                               msg_id & 0xFFFF, msg_id >> 16)
        body = head + payload
        crc = _mcrf4xx(bytes((msg.crc_extra,)), _mcrf4xx(body[1:], 0xFFFF))
        frame = body + _CRC.pack(crc)
        # what MAVLink.send does after packing
        factory.seq = (factory.seq + 1) % 256
        factory.total_packets_sent += 1
        factory.total_bytes_sent += len(frame)
        return frame


def raw_frame(msg: MAVLinkMessage) -> bytes:
    """The received bytes of a decoded message (for the .tlog)."""
    return bytes(msg.get_msgbuf())
