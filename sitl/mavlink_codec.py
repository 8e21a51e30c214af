"""The SITL's one adapter around pymavlink: MAVLink 2 frame decoding that survives garbage, and encoding.

pymavlink is used as a codec only (no ``mavutil`` connections): bytes in, messages out, and messages in, bytes
out, so the same endpoint code runs over UDP and over the lockstep's in-memory pipe.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from dataclasses import dataclass  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

MAVLinkMessage = mavlink2.MAVLink_message
MAVLinkFactory = mavlink2.MAVLink
_Unknown = mavlink2.MAVLink_unknown


@dataclass(frozen=True)
class Decoded:
    """What one chunk of received bytes held: good messages (with their raw frames) and how many bad pieces."""

    messages: tuple[MAVLinkMessage, ...]
    bad: int
    bad_reasons: tuple[str, ...]


class FrameDecoder:
    """Feeds bytes to pymavlink's parser in robust mode; no exception leaves :meth:`feed`.

    ``datagram_mode`` (UDP): a datagram is a unit; bytes left over at its end are a truncated frame, counted bad
    and dropped, so a truncated datagram cannot swallow the start of the next good one.
    """

    def __init__(self, *, datagram_mode: bool) -> None:
        self._datagram_mode = datagram_mode
        self._mav = self._new_parser()

    @staticmethod
    def _new_parser() -> mavlink2.MAVLink:
        mav = mavlink2.MAVLink(None)
        mav.robust_parsing = True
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
        return Decoded(tuple(good), len(reasons), tuple(reasons))


class _Collector:
    """File-like sink pymavlink writes packed frames into."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.chunks.append(bytes(data))


class FrameEncoder:
    """Packs messages as one MAVLink 2 system/component, keeping the sequence number like a real autopilot."""

    def __init__(self, sysid: int, compid: int = 1) -> None:
        self._sink = _Collector()
        self.factory = mavlink2.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)

    def pack(self, msg: MAVLinkMessage) -> bytes:
        self.factory.send(msg)
        frame = self._sink.chunks.pop()
        return frame


def raw_frame(msg: MAVLinkMessage) -> bytes:
    """The received bytes of a decoded message (for the .tlog)."""
    return bytes(msg.get_msgbuf())
