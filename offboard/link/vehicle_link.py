"""The MAVLink 2 link from the companion to its autopilot: the only offboard module that imports pymavlink.

What it does (PROTOCOL.md): owns one transport (UDP, TCP or serial), decodes the autopilot's telemetry into typed
ENU/FLU records (telemetry.py), tracks heartbeat / mode / armed / landed state, sends the companion's own
HEARTBEAT, commands (arm, OFFBOARD, Hold, message rates by name) and SET_ATTITUDE_TARGET converted to NED/FRD.
When to send which is the vehicle session's policy (session.py). Nothing here blocks: the constructor only opens
the socket or device, ``poll()`` reads what has arrived, commands are fire-and-forget with their COMMAND_ACKs
picked up by later polls (``last_ack``). Retrying a refused OFFBOARD request is the caller's policy.

Connection strings (pymavlink's forms; the byte transports live in transport.py):
- ``udpin:HOST:PORT`` (alias ``udp:``): bind HOST:PORT and answer whoever the autopilot is. As PX4 does, the
  remote address is latched from the first valid MAVLink frame of ``target_system`` and kept while the link is
  up; junk or frames from another address do not move it (counted in ``rx_other_address``). After a link loss the
  next valid heartbeat may re-latch (an autopilot that restarted on a new port).
- ``udpout:HOST:PORT``: send to HOST:PORT from an ephemeral port, receive the replies there.
- ``tcp:HOST:PORT``: TCP client, reconnecting after a failure.
- ``serial:/dev/ttyX:BAUD`` or ``/dev/ttyX,BAUD``: a raw serial port (a real companion's TELEM link).

Bad input never raises out of ``poll()``: junk datagrams, CRC/signature failures (``rx_junk``), truncated frames,
non-finite values (``rx_dropped_nan``) and impossible values (``rx_dropped_bad``) are dropped and counted.
Outgoing setpoints are checked instead, loudly: ``send_attitude_target`` raises ValueError on NaN/inf, a
non-unit quaternion or a thrust outside [0, 1], so nothing invalid ever reaches the wire.

MAVLink 2 signing: with ``signing_key`` set, outgoing frames are signed and unsigned/badly signed incoming frames
are dropped and counted (``rx_bad_signature``). The key is 64 hex characters (the 32-byte secret) or any other
string, which is hashed with SHA-256 into the secret (MAVProxy's ``signing setup <passphrase>`` convention).

Link liveness (``connected``, ``LinkEvent``): a HEARTBEAT from the autopilot brings the link up; while it is up,
every accepted frame from the autopilot is proof of life, telemetry as much as heartbeats; no accepted frame for
``link_timeout_s`` = link lost, and only a HEARTBEAT brings it back. "Accepted" = counted in ``rx_ok``: a whole
frame with a good CRC (and signature, when signing is on) from ``target_system`` / ``component`` at the latched
address, not refused by ``_decode``. Frames of any other system or component (a GCS, the other vehicle, a docking
latch), junk and CRC failures prove nothing. Why not heartbeats alone (MAVSDK's rule): they come at 1 Hz, so
losing two in a row (p = 0.04 on a 20 %-loss radio) ended a healthy link while 50 Hz telemetry from the same
autopilot kept arriving, and the companion stopped commanding mid-approach. Why a heartbeat to come back: it
says the peer is an autopilot (and its mode), and it is the one frame allowed to move the latched address.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from dockconfig.signing import signing_secret  # noqa: F401 - one rule for both ends (re-exported)

os.environ.setdefault("MAVLINK20", "1")  # if anything imports mavutil after us, it must speak MAVLink 2 too
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from offboard.link.frames import (  # noqa: E402
    UNIT_QUATERNION_TOLERANCE,
    enu_to_ned,
    quat_conjugate,
    quat_rotate,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx_floats,
    quat_ned_frd_to_enu_flu,
    quat_ned_frd_to_enu_flu_floats,
)
from offboard.link.transport import Endpoint, UdpTransport, open_transport, parse_connection  # noqa: E402
from offboard.link.telemetry import (  # noqa: E402  (re-exported: consumers import them from here or telemetry)
    Attitude,
    CommandAck,
    GlobalOrigin,
    GroundTruth,
    LinkEvent,
    LocalPosition,
    RelativeTarget,
    StatusText,
    SystemTime,
    TimesyncReply,
    VehicleRestart,
    VehicleStatus,
)

__all__ = [
    "Attitude", "CommandAck", "Endpoint", "GlobalOrigin", "GroundTruth", "LinkCounters", "LinkEvent", "LocalPosition",
    "RelativeTarget", "StatusText",
    "SystemTime", "TimesyncReply", "VehicleLink", "VehicleRestart", "VehicleStatus", "message_id", "px4_mode_name",
    "parse_connection",
]

log = logging.getLogger(__name__)

AUTOPILOT_COMPONENT = mavlink2.MAV_COMP_ID_AUTOPILOT1
LINK_TIMEOUT_S = 2.0  # no accepted frame from the autopilot for this long = link lost (module docstring)
_MAX_DATAGRAMS_PER_POLL = 2000  # bounds one poll's work even under a flood
_STREAM_BUFFER_LIMIT = 4096  # a stream parser holding more than this without a frame is resynchronised


class _FastMessage:
    """The fields of one telemetry frame decoded without pymavlink (the few 50-100 Hz messages; see
    ``_fast_split``): the attributes ``_decode`` reads, named as pymavlink names them."""

    __slots__ = ("_type", "_src", "_comp", "__dict__")

    def __init__(self, mtype: str, src: int, comp: int, fields: dict[str, object]) -> None:
        self._type, self._src, self._comp = mtype, src, comp
        self.__dict__ = fields

    def get_type(self) -> str:
        return self._type

    def get_srcSystem(self) -> int:
        return self._src

    def get_srcComponent(self) -> int:
        return self._comp


def _fast_spec(cls: type) -> tuple[str, object, int, int, tuple[tuple[str, int], ...]]:
    """(type name, struct unpacker, its size, crc_extra, (field, wire index) of each scalar field) of a pymavlink
    message class: its payload layout, read from pymavlink's own tables (wire order = ``orders``)."""
    lengths, wire = cls.lengths, []
    for i, name in enumerate(cls.fieldnames):
        order = cls.orders[i]
        if lengths[order] == 1:
            wire.append((name, sum(lengths[:order])))
    return cls.msgname, cls.unpacker, cls.unpacker.size, cls.crc_extra, tuple(wire)


# The telemetry that arrives at 50-100 Hz per vehicle: decoded by hand (pymavlink's byte-wise parser costs ~13 us
# a frame); every other id, and anything not a clean unsigned frame, goes through pymavlink
_FAST_SPECS = {cls.id: _fast_spec(cls) for cls in (mavlink2.MAVLink_local_position_ned_message,
                                                   mavlink2.MAVLink_attitude_quaternion_message,
                                                   mavlink2.MAVLink_attitude_message)}
_V2_MARKER = mavlink2.PROTOCOL_MARKER_V2
_x25crc = mavlink2.x25crc

# MAVLink enums used here: the names of pymavlink's dialect (common.xml), not copies of their numbers
MAV_TYPE_ONBOARD_CONTROLLER = mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_INVALID = mavlink2.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_PX4 = mavlink2.MAV_AUTOPILOT_PX4
MAV_STATE_ACTIVE = mavlink2.MAV_STATE_ACTIVE
MAV_MODE_FLAG_SAFETY_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_LANDED_STATE_IN_AIR = mavlink2.MAV_LANDED_STATE_IN_AIR
MAV_RESULT_ACCEPTED = mavlink2.MAV_RESULT_ACCEPTED
MAV_CMD_COMPONENT_ARM_DISARM = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_DO_SET_MODE = mavlink2.MAV_CMD_DO_SET_MODE
MAV_CMD_NAV_LAND = mavlink2.MAV_CMD_NAV_LAND
MAV_CMD_NAV_TAKEOFF = mavlink2.MAV_CMD_NAV_TAKEOFF
MAV_FRAME_LOCAL_NED = mavlink2.MAV_FRAME_LOCAL_NED
MAV_FRAME_BODY_FRD = mavlink2.MAV_FRAME_BODY_FRD
# ODOMETRY from an external pose source: PX4's mavlink receiver publishes VISION/VIO (and UNKNOWN) estimates as
# vehicle_visual_odometry, which EKF2 fuses (EKF2_EV_CTRL); MOCAP goes to vehicle_mocap_odometry, which EKF2 does not
# read (v1.17). A motion-capture system feeding EKF2 is therefore sent as VISION, as PX4's docs advise.
MAV_ESTIMATOR_TYPE_VISION = mavlink2.MAV_ESTIMATOR_TYPE_VISION
# A docking latch on the vehicle's MAVLink network: a component of the vehicle's system (not the autopilot).
DOCKING_LATCH_COMPONENT = mavlink2.MAV_COMP_ID_USER1
# A docking camera as its own device (PX4 vehicles: on the latch's link, sitl/docking_camera_device.py).
DOCKING_CAMERA_COMPONENT = mavlink2.MAV_COMP_ID_CAMERA
# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK): what PX4 is told to ignore.
_PT_IGNORE_VELOCITY = (mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
                       | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_PT_IGNORE_ACCEL = (mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
                    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
# position + yaw (PX4 flies it with its own position controller), and position + velocity feed-forward + yaw
POSITION_TARGET_POSITION_MASK = (_PT_IGNORE_VELOCITY | _PT_IGNORE_ACCEL
                                 | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
POSITION_TARGET_POS_VEL_MASK = _PT_IGNORE_ACCEL | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
MAV_CMD_SET_MESSAGE_INTERVAL = mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = mavlink2.MAV_CMD_REQUEST_MESSAGE
# attitude + thrust: ignore the body roll/pitch/yaw rates
ATTITUDE_TARGET_TYPE_MASK = (mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                             | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                             | mavlink2.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
ARM_FORCE_MAGIC = 21196.0  # PX4's param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces it (not in common.xml)

# PX4 custom_mode: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h)
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
                  8: "RATTITUDE"}
PX4_AUTO_SUB_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
                      9: "PRECLAND"}
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_AUTO = 4
PX4_AUTO_LOITER = 3


def px4_mode_name(custom_mode: int) -> str:
    """PX4 custom_mode -> "OFFBOARD", "AUTO.LOITER", ...; unknown numbers are named, not guessed."""
    main = (custom_mode >> 16) & 0xFF
    sub = (custom_mode >> 24) & 0xFF
    name = PX4_MAIN_MODES.get(main)
    if name is None:
        return f"UNKNOWN(0x{custom_mode:08x})"
    if main == PX4_MAIN_AUTO:
        return f"AUTO.{PX4_AUTO_SUB_MODES.get(sub, f'SUB{sub}')}"
    return name


def message_id(name: str) -> int:
    """The MAVLink message id of a message name ("LOCAL_POSITION_NED" -> 32), from pymavlink's dialect."""
    msg_id = getattr(mavlink2, f"MAVLINK_MSG_ID_{str(name).upper()}", None)
    if not isinstance(msg_id, int):
        raise ValueError(f"unknown MAVLink message {name!r}")
    return msg_id


@dataclass
class LinkCounters:
    """What the link received, dropped and sent; ``dataclasses.asdict(link.counters)`` is its log record."""

    rx_datagrams: int = 0
    rx_ok: int = 0  # decoded frames from the target autopilot
    rx_junk: int = 0  # bytes that are not MAVLink, bad CRC, unknown/invalid frames
    rx_bad_signature: int = 0
    rx_truncated: int = 0  # a datagram that ended inside a frame
    rx_dropped_nan: int = 0
    rx_dropped_bad: int = 0  # valid frame, unusable content (non-unit quaternion, ...)
    rx_other_source: int = 0  # another system or component
    rx_other_address: int = 0  # the target's frames from an address other than the latched one
    tx_frames: int = 0
    tx_no_peer: int = 0  # nothing to send to yet (udpin before the autopilot spoke)
    tx_errors: int = 0
    link_losses: int = 0
    peer_latches: int = 0


class _Writer:
    """pymavlink's MAVLink.send writes packed frames to ``file``; this one sends them to the latched peer."""

    def __init__(self, link: "VehicleLink") -> None:
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link._sendto(bytes(buf))


class VehicleLink:
    """Owns one MAVLink 2 channel to one autopilot: the transport, pymavlink's parser and encoder, the signing
    state, the latched peer address, the link counters, the last heartbeat's status and the link's liveness.

    Translates, it does not decide: which streams to ask for and when, and when to ask for a mode, belong to the
    ``VehicleSession``; estimation and planning never see a MAVLink message, only the typed ENU/FLU records."""

    def __init__(
        self,
        connection: str,
        source_system: int,
        source_component: int,
        target_system: int,
        signing_key: str | None = None,
        link_timeout_s: float = LINK_TIMEOUT_S,
        wall_clock: Callable[[], float] = time.monotonic,
        transport: object | None = None,
        component: int = AUTOPILOT_COMPONENT,
        hand_decode: bool = True,
        also_components: tuple[int, ...] = (),
    ) -> None:
        """Opens (binds) the socket or device only; no waits. ``connection`` as ``udpin:127.0.0.1:14540``.

        ``transport`` replaces the one the connection string would open: any stream transport with ``recv()``,
        ``send()``, ``close()`` and ``stream = True`` (the lockstep runner's in-memory pipe); ``connection`` then
        only names the link in logs. ``component``: the peer component whose frames are taken (the autopilot, 1;
        a docking-latch listener passes :data:`DOCKING_LATCH_COMPONENT`); ``also_components``: further components of
        the same system taken on this link (the vehicle's devices: :data:`DOCKING_CAMERA_COMPONENT`). ``hand_decode``: the hot telemetry frames
        are decoded here rather than by pymavlink's parser (``_fast_split``; False: every frame through pymavlink)."""
        for name, value in (("source_system", source_system), ("source_component", source_component),
                            ("target_system", target_system)):
            if not 1 <= int(value) <= 255:
                raise ValueError(f"VehicleLink: {name} must be in 1..255 (got {value})")
        self.connection = connection
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.target_system = int(target_system)
        self.component = int(component)
        self._components = frozenset((self.component, *(int(c) for c in also_components)))
        self.link_timeout_s = float(link_timeout_s)
        self._wall = wall_clock
        if transport is None:
            self.endpoint = parse_connection(connection)
            self._kind = self.endpoint.kind
            self._transport = open_transport(self.endpoint)
        else:
            self.endpoint = None
            self._kind = "stream"
            self._transport = transport
        self._stream = self._transport.stream
        # UDP: where frames go (None until latched for udpin); streams have one fixed peer
        self._peer: tuple[str, int] | None = (
            self._transport.fixed_peer if isinstance(self._transport, UdpTransport) else None
        )
        self._mav = mavlink2.MAVLink(_Writer(self), srcSystem=self.source_system, srcComponent=self.source_component)
        self._mav.robust_parsing = True  # junk becomes BAD_DATA records (counted), never an exception
        if signing_key:
            self._mav.signing.secret_key = signing_secret(signing_key)
            self._mav.signing.sign_outgoing = True
            self._mav.signing.allow_unsigned_callback = None  # unsigned in = dropped
            self._mav.signing.link_id = 0
            self._mav.signing.timestamp = int(max(0.0, time.time() - 1420070400) * 100_000)  # 10 us since 2015
        self.counters = LinkCounters()
        # accepted frames from the autopilot by message name: what it streams (experiments/autopilot_compare.py)
        self.message_counts: Counter[str] = Counter()
        self.status: VehicleStatus | None = None
        self.vehicle_time_s: float | None = None
        self._last_alive_wall = -math.inf  # the autopilot's last proof of life (module docstring: liveness)
        self._was_connected = False
        self._landed_state = 0
        self._acks: dict[int, CommandAck] = {}
        self._ack_counts: dict[int, int] = {}
        self._sent_counts: dict[int, int] = {}
        self._closed = False
        self._hand_decode = bool(hand_decode)
        self.hand_decoded: Counter[str] = Counter()   # frames decoded by ``_fast_split``, by message name

    # ---- lifecycle -------------------------------------------------------------------------------------------
    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._transport.close()

    def __enter__(self) -> "VehicleLink":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def local_address(self) -> tuple[str, int]:
        """UDP only: the bound (host, port); with ``udpin:127.0.0.1:0`` this tells a peer where to send."""
        if not isinstance(self._transport, UdpTransport):
            raise AttributeError(f"{self._kind} links have no local UDP address")
        return self._transport.local_address

    @property
    def peer_address(self) -> tuple[str, int] | None:
        """UDP: the autopilot's latched (or configured) address; None for stream links."""
        return self._peer

    @property
    def connected(self) -> bool:
        """The link is up: a heartbeat from the autopilot started it and some accepted frame from it (any message,
        telemetry included) arrived within the link timeout (module docstring: link liveness)."""
        return self._wall() - self._last_alive_wall <= self.link_timeout_s

    # ---- receiving ------------------------------------------------------------------------------------------
    def poll(self) -> list[object]:
        """Read every datagram that has arrived; decoded telemetry in arrival order (never blocks, never raises
        on bad input). Also reports link transitions as LinkEvent."""
        out: list[object] = []
        if self._closed:
            return out
        for _ in range(_MAX_DATAGRAMS_PER_POLL):
            try:
                got = self._transport.recv()
            except OSError as exc:
                log.warning("MAVLink receive failed: %s", exc)
                break
            if got is None:
                break
            data, addr = got
            self.counters.rx_datagrams += 1
            self._handle_datagram(data, addr, out)
        connected = self.connected
        if connected != self._was_connected:
            self._was_connected = connected
            if connected:
                log.info("autopilot sysid %d connected from %s", self.target_system, self._peer)
            else:
                self.counters.link_losses += 1
                log.warning("autopilot sysid %d: nothing from it for %.1f s, link lost", self.target_system,
                            self.link_timeout_s)
            out.append(LinkEvent(connected, self._wall()))
        return out

    def _parse(self, data: bytes | bytearray) -> list:
        try:
            return self._mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raising on something robust parsing missed: still only junk
            log.debug("MAVLink parse error: %s", exc)
            self.counters.rx_junk += 1
            return []

    def _fast_split(self, data: bytes) -> list:
        """The messages of ``data`` in order: whole unsigned MAVLink 2 frames of the hot telemetry ids decoded
        here (length and CRC checked as pymavlink checks them, the payload zero-extended as it does), every other
        whole frame through pymavlink one by one; from the first byte that is not the start of a good whole frame
        (junk, bad CRC, signed, truncated) the rest goes to pymavlink as before, so it keeps its robust parsing."""
        msgs: list = []
        i, n = 0, len(data)
        while n - i >= 12 and data[i] == _V2_MARKER and data[i + 2] == 0:
            plen = data[i + 1]
            end = i + 12 + plen
            if end > n:
                break
            spec = _FAST_SPECS.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
            if spec is None:
                msgs.extend(self._parse(data[i:end]))
                i = end
                continue
            mtype, unpacker, size, crc_extra, wire = spec
            if plen > size:
                break
            crc = _x25crc(data[i + 1:end - 2])
            crc.accumulate(bytes((crc_extra,)))
            if crc.crc != data[end - 2] | (data[end - 1] << 8):
                break
            payload = data[i + 10:end - 2]
            if plen < size:
                payload += bytes(size - plen)
            t = unpacker.unpack(payload)
            msgs.append(_FastMessage(mtype, data[i + 5], data[i + 6], {name: t[k] for name, k in wire}))
            self.hand_decoded[mtype] += 1
            i = end
        if i < n:
            msgs.extend(self._parse(data[i:] if i else data))
        return msgs

    def _handle_datagram(self, data: bytes, addr: tuple[str, int], out: list[object]) -> None:
        if self._hand_decode and self._mav.signing.secret_key is None and self._mav.buf_len() == 0:
            msgs = self._fast_split(bytes(data))
        else:
            msgs = self._parse(data)
        if self._mav.buf_len() > (_STREAM_BUFFER_LIMIT if self._stream else 0):
            # A UDP datagram carries whole frames; leftover bytes are a truncated frame. Drop them so they
            # cannot be glued to the next datagram. (A stream keeps a partial frame for the next read.)
            self.counters.rx_truncated += 1
            self._mav.buf = bytearray()
            self._mav.buf_index = 0
            self._mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        now = self._wall()  # the arrival time of every frame in this datagram
        for msg in msgs:
            mtype = msg.get_type()
            if mtype.startswith("UNKNOWN"):
                # pymavlink hands back ids it has no definition for without a CRC check: junk, not a frame.
                self.counters.rx_junk += 1
                continue
            if mtype == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.counters.rx_bad_signature += 1
                else:
                    self.counters.rx_junk += 1
                continue
            if msg.get_srcSystem() != self.target_system or msg.get_srcComponent() not in self._components:
                self.counters.rx_other_source += 1
                continue
            if not self._accept_address(addr, mtype):
                self.counters.rx_other_address += 1
                continue
            try:
                item = self._decode(msg, mtype, now)
            except (ValueError, TypeError, AttributeError) as exc:
                self.counters.rx_dropped_bad += 1
                log.debug("dropped %s: %s", mtype, exc)
                continue
            self.counters.rx_ok += 1
            self.message_counts[mtype] += 1
            # Liveness (module docstring): any accepted frame keeps an up link up; only a heartbeat brings it up.
            if now - self._last_alive_wall <= self.link_timeout_s or mtype == "HEARTBEAT":
                self._last_alive_wall = now
            if item is not None:
                out.append(item)

    def _accept_address(self, addr: object, mtype: str) -> bool:
        if self._kind != "udpin":
            return True
        if self._peer == addr:
            return True
        # Latch on the first valid frame; re-latch only on a heartbeat after the link was lost.
        if self._peer is None or (mtype == "HEARTBEAT" and not self.connected):
            if self._peer is not None:
                log.warning("autopilot moved from %s to %s", self._peer, addr)
            self._peer = addr
            self.counters.peer_latches += 1
            return True
        return False

    def _decode(self, msg: object, mtype: str, now: float) -> object | None:
        # The 50-100 Hz records on Python floats: ned_to_enu is (y, x, -z) and frd_to_flu (x, -y, -z) (their
        # products by +-1 are exact), the same numbers without numpy's per-call cost
        isfinite = math.isfinite
        if mtype == "LOCAL_POSITION_NED":
            x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
            if not (isfinite(x) and isfinite(y) and isfinite(z) and isfinite(vx) and isfinite(vy) and isfinite(vz)):
                self.counters.rx_dropped_nan += 1
                return None
            t = self._vehicle_time(msg.time_boot_ms)
            return LocalPosition.of_floats(t, (y, x, -z), (vy, vx, -vz))
        if mtype == "ATTITUDE_QUATERNION":
            q = (msg.q1, msg.q2, msg.q3, msg.q4)
            p, r, yw = msg.rollspeed, msg.pitchspeed, msg.yawspeed
            if not (all(isfinite(v) for v in q) and isfinite(p) and isfinite(r) and isfinite(yw)):
                self.counters.rx_dropped_nan += 1
                return None
            qa = np.array(q, dtype=float)
            if abs(math.sqrt(qa.dot(qa)) - 1.0) > UNIT_QUATERNION_TOLERANCE:   # np.linalg.norm(q), undispatched
                raise ValueError(f"quaternion norm {np.linalg.norm(qa):.4f}")
            t = self._vehicle_time(msg.time_boot_ms)
            return Attitude.of_floats(t, quat_ned_frd_to_enu_flu_floats(q), (p, -r, -yw))
        if mtype == "ATTITUDE":
            vals = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
            if not all(isfinite(v) for v in vals):
                self.counters.rx_dropped_nan += 1
                return None
            t = self._vehicle_time(msg.time_boot_ms)
            q_ned = quat_from_euler_zyx_floats(msg.roll, msg.pitch, msg.yaw)
            return Attitude.of_floats(t, quat_ned_frd_to_enu_flu_floats(q_ned), (vals[3], -vals[4], -vals[5]))
        if mtype == "HEARTBEAT":
            if msg.type == MAV_TYPE_ONBOARD_CONTROLLER:  # another companion using the autopilot's ids: not it
                raise ValueError("heartbeat from an onboard controller")
            self.status = self._status(msg.base_mode, msg.custom_mode, msg.system_status, msg.autopilot, now)
            return self.status
        if mtype == "EXTENDED_SYS_STATE":
            changed = msg.landed_state != self._landed_state
            self._landed_state = int(msg.landed_state)
            if self.status is not None and changed:
                s = self.status
                self.status = self._status(s.base_mode, s.custom_mode, s.system_status, s.autopilot,
                                           s.last_heartbeat_wall)
                return self.status
            return None
        if mtype == "COMMAND_ACK":
            addressed = getattr(msg, "target_system", 0)
            if addressed not in (0, self.source_system):
                raise ValueError(f"ack addressed to system {addressed}")
            count = self._ack_counts.get(msg.command, 0) + 1
            self._ack_counts[msg.command] = count
            ack = CommandAck(int(msg.command), int(msg.result), now, count,
                             accepted=msg.result == MAV_RESULT_ACCEPTED)
            self._acks[ack.command] = ack
            if not ack.accepted:
                log.info("command %d answered with result %d", ack.command, ack.result)
            return ack
        if mtype == "LANDING_TARGET":
            # only a relative position in the body frame is used (a docking camera); angles-only reports are not
            if not msg.position_valid or msg.frame != mavlink2.MAV_FRAME_BODY_FRD:
                raise ValueError(f"LANDING_TARGET without a body-FRD position (frame {msg.frame})")
            pos = (msg.x, msg.y, msg.z)
            if not all(math.isfinite(v) for v in pos):
                self.counters.rx_dropped_nan += 1
                return None
            return RelativeTarget(msg.time_usec / 1e6, frd_to_flu(np.array(pos, dtype=float)))
        if mtype == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            return StatusText(int(msg.severity), text.rstrip("\x00"), now)
        if mtype == "SYSTEM_TIME":
            return SystemTime(int(msg.time_unix_usec), self._vehicle_time(msg.time_boot_ms))
        if mtype == "TIMESYNC":
            if msg.tc1 == 0 or msg.ts1 <= 0:
                return None  # a request from the autopilot (PX4 sends them), not an answer to ours
            return TimesyncReply(int(msg.tc1), int(msg.ts1), int(round(self._wall() * 1e9)))
        if mtype == "GPS_GLOBAL_ORIGIN":
            lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
            if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and abs(alt) < 1.0e5) or (lat == 0 and lon == 0):
                raise ValueError(f"GPS_GLOBAL_ORIGIN out of range ({lat}, {lon}, {alt})")
            return GlobalOrigin(lat, lon, alt)
        if mtype == "HIL_STATE_QUATERNION":
            q = np.array(msg.attitude_quaternion, dtype=float)
            rates = np.array([msg.rollspeed, msg.pitchspeed, msg.yawspeed], dtype=float)
            if not (np.isfinite(q).all() and np.isfinite(rates).all()):
                self.counters.rx_dropped_nan += 1
                return None
            if abs(math.sqrt(q.dot(q)) - 1.0) > UNIT_QUATERNION_TOLERANCE:
                raise ValueError(f"HIL_STATE_QUATERNION quaternion norm {math.sqrt(q.dot(q)):.4f}")
            v_ned = np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 0.01          # cm/s -> m/s
            return GroundTruth(now, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, ned_to_enu(v_ned),
                               quat_ned_frd_to_enu_flu(q), frd_to_flu(rates))
        if mtype == "ATTITUDE_TARGET":
            self._vehicle_time(msg.time_boot_ms)
        return None

    def _status(self, base_mode: int, custom_mode: int, system_status: int, autopilot: int,
                hb_wall: float) -> VehicleStatus:
        px4 = autopilot == MAV_AUTOPILOT_PX4
        name = px4_mode_name(custom_mode) if px4 else f"CUSTOM({custom_mode})"
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return VehicleStatus(
            armed=bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
            custom_mode=int(custom_mode),
            mode_name=name,
            landed_state=self._landed_state,
            system_status=int(system_status),
            last_heartbeat_wall=hb_wall,
            base_mode=int(base_mode),
            autopilot=int(autopilot),
            offboard=px4 and main == PX4_MAIN_OFFBOARD,
            hold=px4 and main == PX4_MAIN_AUTO and sub == PX4_AUTO_LOITER,
            in_air=self._landed_state == MAV_LANDED_STATE_IN_AIR,
        )

    def _vehicle_time(self, time_boot_ms: int) -> float:
        t = time_boot_ms / 1000.0
        self.vehicle_time_s = t
        return t

    def wall_time(self) -> float:
        """The link's own clock (the one its arrival times, acks and heartbeats are stamped with)."""
        return self._wall()

    # ---- acks -------------------------------------------------------------------------------------------------
    def last_ack(self, command: int) -> int | None:
        """MAV_RESULT of the latest COMMAND_ACK for ``command`` (None if none arrived yet)."""
        ack = self._acks.get(command)
        return None if ack is None else ack.result

    def ack(self, command: int) -> CommandAck | None:
        """The latest ack with its arrival time and count (tell a fresh ack from an old one)."""
        return self._acks.get(command)

    def commands_sent(self, command: int) -> int:
        return self._sent_counts.get(command, 0)

    # ---- sending ----------------------------------------------------------------------------------------------
    def _sendto(self, buf: bytes) -> None:
        if isinstance(self._transport, UdpTransport):
            if self._peer is None:
                self.counters.tx_no_peer += 1
                raise _NoPeer()
            ok = self._transport.sendto(buf, self._peer)
        else:
            ok = self._transport.send(buf)
        if not ok:
            self.counters.tx_errors += 1
            raise _NoPeer()
        self.counters.tx_frames += 1

    def _send(self, msg: object) -> bool:
        if self._closed:
            return False
        try:
            self._mav.send(msg)
        except _NoPeer:
            return False
        return True

    def send_heartbeat(self) -> bool:
        """The companion's HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER); call at 1 Hz. False if not on the wire."""
        return self._send(self._mav.heartbeat_encode(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0,
                                                     MAV_STATE_ACTIVE))

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> bool:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise ValueError("COMMAND_LONG takes at most 7 parameters")
        self._sent_counts[command] = self._sent_counts.get(command, 0) + 1
        return self._send(self._mav.command_long_encode(self.target_system, AUTOPILOT_COMPONENT, command,
                                                        confirmation, *p))

    def request_rates(self, rates_hz: Mapping[str, float]) -> None:
        """SET_MESSAGE_INTERVAL per message, named as in the MAVLink dialect (``{"LOCAL_POSITION_NED": 50.0}``), in
        the mapping's order; a rate <= 0 disables the stream. Raises ValueError on an unknown name or a non-finite
        rate before anything is sent."""
        requests = []
        for name, hz in rates_hz.items():
            hz = float(hz)
            if not math.isfinite(hz):
                raise ValueError(f"request_rates: rate for message {name} is not finite")
            requests.append((message_id(name), -1.0 if hz <= 0 else 1e6 / hz))
        for msg_id, interval_us in requests:
            self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), interval_us)

    def send_timesync_request(self, ts1_ns: int) -> bool:
        """TIMESYNC with tc1 = 0 and ts1 = the companion's clock (ns): the autopilot answers with its boot clock."""
        return self._send(self._mav.timesync_encode(0, int(ts1_ns)))

    def request_message(self, name: str) -> bool:
        """MAV_CMD_REQUEST_MESSAGE for one message, named as in the dialect (``"AUTOPILOT_VERSION"``)."""
        return self.command_long(MAV_CMD_REQUEST_MESSAGE, float(message_id(name)))

    def send_gps_global_origin(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN (WGS84 deg, m AMSL): the estimator origin of a vehicle without GNSS fusion (a lab's
        motion capture). Raises ValueError on a value out of range."""
        lat, lon, alt = float(lat_deg), float(lon_deg), float(alt_m)
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and abs(alt) < 1.0e5):
            raise ValueError(f"send_gps_global_origin: out of range ({lat}, {lon}, {alt})")
        return self._send(self._mav.set_gps_global_origin_encode(
            self.target_system, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3)),
            int(self._wall() * 1e6)))

    def send_odometry(self, time_usec: int, position_enu: np.ndarray, q_enu_flu: np.ndarray,
                      velocity_enu: np.ndarray | None, position_var_m2: float, attitude_var_rad2: float,
                      velocity_var: float = math.nan, reset_counter: int = 0) -> bool:
        """ODOMETRY from an external pose source (motion capture) converted to NED/FRD: pose in MAV_FRAME_LOCAL_NED
        (the autopilot's local frame), velocity (if given) rotated into MAV_FRAME_BODY_FRD, diagonal covariances,
        estimator MAV_ESTIMATOR_TYPE_VISION (see the constant). Raises ValueError on non-finite pose or a non-unit
        quaternion."""
        p = np.asarray(position_enu, dtype=float).reshape(3)
        q = np.asarray(q_enu_flu, dtype=float).reshape(4)
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            raise ValueError("send_odometry: non-finite pose")
        norm = math.sqrt(q.dot(q))
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise ValueError(f"send_odometry: quaternion is not unit length (norm {norm:.6f})")
        q_ned = quat_enu_flu_to_ned_frd(q / norm)
        nan = math.nan
        if velocity_enu is None:
            v_frd, vel_cov = [nan, nan, nan], [nan] + [0.0] * 20
        else:
            v_frd = list(quat_rotate(quat_conjugate(q_ned), enu_to_ned(np.asarray(velocity_enu, float).reshape(3))))
            vel_cov = _diagonal_covariance(velocity_var, velocity_var)
        msg = self._mav.odometry_encode(
            int(time_usec), MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD, *(float(x) for x in enu_to_ned(p)),
            [float(x) for x in q_ned], *(float(x) for x in v_frd), nan, nan, nan,
            _diagonal_covariance(position_var_m2, attitude_var_rad2), vel_cov, int(reset_counter) & 0xFF,
            MAV_ESTIMATOR_TYPE_VISION, 100)
        return self._send(msg)

    def _base_mode(self) -> float:
        armed = self.status is not None and self.status.armed
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0))

    def arm(self, force: bool = False) -> bool:
        return self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, ARM_FORCE_MAGIC if force else 0.0)

    def disarm(self, force: bool = False) -> bool:
        return self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, ARM_FORCE_MAGIC if force else 0.0)

    def set_offboard(self) -> bool:
        """DO_SET_MODE OFFBOARD. PX4 accepts it only while setpoints are streaming: send some first."""
        return self.command_long(MAV_CMD_DO_SET_MODE, self._base_mode(), float(PX4_MAIN_OFFBOARD), 0.0)

    def set_hold(self) -> bool:
        """DO_SET_MODE AUTO.LOITER (Hold), as MAVSDK's offboard.stop asks for it."""
        return self.command_long(MAV_CMD_DO_SET_MODE, self._base_mode(), float(PX4_MAIN_AUTO), float(PX4_AUTO_LOITER))

    def land(self) -> bool:
        return self.command_long(MAV_CMD_NAV_LAND)

    def takeoff(self) -> bool:
        """MAV_CMD_NAV_TAKEOFF with every parameter unset (NaN): PX4 climbs to MIS_TAKEOFF_ALT above where it is, then
        holds (AUTO.TAKEOFF -> AUTO.LOITER). Altitude is AMSL in this command, so none is given."""
        nan = math.nan
        return self.command_long(MAV_CMD_NAV_TAKEOFF, nan, 0.0, 0.0, nan, nan, nan, nan)

    def send_position_target(self, position_enu: np.ndarray, yaw_enu: float, time_boot_ms: int,
                             velocity_enu: np.ndarray | None = None) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED in the autopilot's local frame (given here in ENU, yaw from +x east,
        counter-clockwise): position + yaw, or with ``velocity_enu`` position + velocity feed-forward + yaw. PX4 flies
        it with its own position controller in OFFBOARD. Raises ValueError on non-finite input; nothing invalid is
        sent."""
        p = np.asarray(position_enu, dtype=float).reshape(3)
        v = None if velocity_enu is None else np.asarray(velocity_enu, dtype=float).reshape(3)
        values = list(p) + ([] if v is None else list(v)) + [float(yaw_enu)]
        if not all(math.isfinite(x) for x in values):
            raise ValueError(f"send_position_target: non-finite setpoint {values}")
        t_ms = int(time_boot_ms)
        if not 0 <= t_ms <= 0xFFFFFFFF:
            raise ValueError(f"send_position_target: time_boot_ms out of uint32 range ({t_ms})")
        p_ned = enu_to_ned(p)
        v_ned = np.zeros(3) if v is None else enu_to_ned(v)
        yaw_ned = math.remainder(math.pi / 2.0 - float(yaw_enu), 2.0 * math.pi)
        mask = POSITION_TARGET_POSITION_MASK if v is None else POSITION_TARGET_POS_VEL_MASK
        msg = self._mav.set_position_target_local_ned_encode(
            t_ms, self.target_system, AUTOPILOT_COMPONENT, MAV_FRAME_LOCAL_NED, mask,
            *(float(x) for x in p_ned), *(float(x) for x in v_ned), 0.0, 0.0, 0.0, yaw_ned, 0.0)
        return self._send(msg)

    def send_attitude_target(self, q_enu_flu: np.ndarray, thrust_norm: float, time_boot_ms: int) -> bool:
        """SET_ATTITUDE_TARGET (type_mask 7: attitude + thrust) converted to NED/FRD.

        Raises ValueError on a non-finite or non-unit quaternion, a non-finite thrust or one outside [0, 1], or a
        time outside uint32: nothing invalid is sent. Returns False if there is no peer to send to yet.
        """
        q = np.asarray(q_enu_flu, dtype=float)
        if q.shape != (4,) or not np.isfinite(q).all():
            raise ValueError(f"send_attitude_target: quaternion must be 4 finite numbers (got {q})")
        norm = math.sqrt(q.dot(q))   # np.linalg.norm(q), undispatched
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise ValueError(f"send_attitude_target: quaternion is not unit length (norm {norm:.6f})")
        thrust = float(thrust_norm)
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            raise ValueError(f"send_attitude_target: normalised thrust must be in [0, 1] (got {thrust})")
        t_ms = int(time_boot_ms)
        if not 0 <= t_ms <= 0xFFFFFFFF:
            raise ValueError(f"send_attitude_target: time_boot_ms out of uint32 range ({t_ms})")
        q_ned = quat_enu_flu_to_ned_frd(q / norm)
        msg = self._mav.set_attitude_target_encode(t_ms, self.target_system, AUTOPILOT_COMPONENT,
                                                   ATTITUDE_TARGET_TYPE_MASK, [float(x) for x in q_ned],
                                                   0.0, 0.0, 0.0, thrust)
        return self._send(msg)


def _diagonal_covariance(first: float, second: float) -> list[float]:
    """A MAVLink 6x6 upper-triangle covariance (21 values, row-major) with ``first`` on the first three diagonal
    entries and ``second`` on the last three."""
    cov = [0.0] * 21
    for k, i in enumerate((0, 6, 11, 15, 18, 20)):
        cov[i] = float(first if k < 3 else second)
    return cov


class _NoPeer(Exception):
    """Internal: the frame could not go on the wire (no peer yet, or the socket refused it)."""
