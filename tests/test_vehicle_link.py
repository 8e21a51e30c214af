"""The vehicle link against a small real pymavlink autopilot peer over real UDP on loopback.

The peer below is not a mock of VehicleLink: it is a separate MAVLink 2 endpoint (its own socket and pymavlink
codec) that behaves as PROTOCOL.md says PX4 does for the parts under test: HEARTBEAT with PX4 custom_mode,
LOCAL_POSITION_NED / ATTITUDE_QUATERNION, COMMAND_ACK for every COMMAND_LONG, OFFBOARD accepted only while
setpoints are streaming.
"""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from offboard.link.frames import attitude_from_tilt, euler_zyx_from_quat, quat_enu_flu_to_ned_frd
from offboard.link.vehicle_link import (
    Attitude,
    Endpoint,
    CommandAck,
    LinkEvent,
    LocalPosition,
    StatusText,
    VehicleLink,
    VehicleStatus,
    parse_connection,
    px4_mode_name,
)

OFFBOARD = 0x60000
HOLD = 0x03040000
POSCTL = 0x30000


class _Sink:
    def __init__(self, sock: socket.socket, dest: tuple[str, int]) -> None:
        self.sock, self.dest = sock, dest

    def write(self, buf: bytes) -> None:
        self.sock.sendto(bytes(buf), self.dest)


class MiniAutopilot:
    """A PX4-flavoured MAVLink 2 peer on its own UDP socket (sysid 1, compid 1)."""

    def __init__(self, link_port: int, sysid: int = 1, signing_secret: bytes | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.dest = ("127.0.0.1", link_port)
        self.mav = mavlink2.MAVLink(_Sink(self.sock, self.dest), srcSystem=sysid, srcComponent=1)
        self.mav.robust_parsing = True
        self.parser = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.parser.robust_parsing = True
        if signing_secret is not None:
            for m in (self.mav, self.parser):
                m.signing.secret_key = signing_secret
                m.signing.sign_outgoing = True
                m.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.custom_mode = POSCTL
        self.armed = False
        self.received: list = []
        self.last_setpoint_wall = -math.inf
        self.mode_requests = 0

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self) -> None:
        self.sock.close()

    def heartbeat(self) -> None:
        base = 1 | (128 if self.armed else 0)
        self.mav.send(self.mav.heartbeat_encode(2, 12, base, self.custom_mode, 4 if self.armed else 3))

    def pump(self) -> None:
        """Read what the companion sent and answer commands like PX4."""
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self.parser.parse_buffer(data) or []:
                self.received.append(msg)
                if msg.get_type() == "SET_ATTITUDE_TARGET" and not msg.type_mask & 64:
                    self.last_setpoint_wall = time.monotonic()
                if msg.get_type() == "COMMAND_LONG":
                    self.mav.send(self.mav.command_ack_encode(msg.command, self._answer(msg), 0, 0,
                                                              msg.get_srcSystem(), msg.get_srcComponent()))

    def _answer(self, msg) -> int:
        if msg.command == 400:
            self.armed = msg.param1 == 1.0
            return 0
        if msg.command == 176:
            self.mode_requests += 1
            if not int(msg.param1) & 1:
                return 2
            if msg.param2 == 6:
                if time.monotonic() - self.last_setpoint_wall > 1.0:  # COM_OF_LOSS_T recency rule
                    return 1
                self.custom_mode = OFFBOARD
                return 0
            if msg.param2 == 4 and msg.param3 == 3:
                self.custom_mode = HOLD
                return 0
            return 3
        if msg.command == 511:
            return 0
        return 3

    def of_type(self, mtype: str) -> list:
        return [m for m in self.received if m.get_type() == mtype]


@pytest.fixture
def link():
    lk = VehicleLink("udpin:127.0.0.1:0", source_system=245, source_component=191, target_system=1,
                     link_timeout_s=0.6)
    yield lk
    lk.close()


@pytest.fixture
def autopilot(link):
    ap = MiniAutopilot(link.local_address[1])
    yield ap
    ap.close()


def until(cond, link: VehicleLink, ap: MiniAutopilot | None = None, timeout: float = 2.0, heartbeat: bool = True):
    """Run both ends until cond(items) is true; returns everything the link decoded meanwhile."""
    items: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if ap is not None:
            if heartbeat:
                ap.heartbeat()
            ap.pump()
        items.extend(link.poll())
        if cond(items):
            return items
        time.sleep(0.005)
    raise AssertionError(f"condition not met within {timeout} s; got {[type(i).__name__ for i in items]}")


def connect(link, ap):
    until(lambda items: link.connected, link, ap)


def test_constructor_only_binds_and_nothing_is_connected(link):
    assert not link.connected and link.status is None and link.vehicle_time_s is None
    assert link.poll() == []
    assert link.send_heartbeat() is False  # udpin: no peer until the autopilot speaks
    assert link.counters.tx_no_peer == 1


def test_connection_strings_in_pymavlink_form():
    assert parse_connection("udpin:127.0.0.1:14540") == Endpoint("udpin", "127.0.0.1", 14540)
    assert parse_connection("udp:0.0.0.0:14540") == Endpoint("udpin", "0.0.0.0", 14540)
    assert parse_connection("udpout:127.0.0.1:14580") == Endpoint("udpout", "127.0.0.1", 14580)
    assert parse_connection("tcp:127.0.0.1:5760") == Endpoint("tcp", "127.0.0.1", 5760)
    assert parse_connection("/dev/ttyTHS1,921600") == Endpoint("serial", "/dev/ttyTHS1", 921600)
    assert parse_connection("serial:/dev/ttyACM0:115200") == Endpoint("serial", "/dev/ttyACM0", 115200)
    assert parse_connection("/dev/ttyUSB0") == Endpoint("serial", "/dev/ttyUSB0", 57600)
    for bad in ("udpin:127.0.0.1", "udpin:127.0.0.1:port", "udpin:1.2.3.4:70000", "sctp:1.2.3.4:5",
                "/dev/ttyUSB0,12345", "/dev/ttyUSB0,fast"):
        with pytest.raises(ValueError):
            parse_connection(bad)


def test_px4_mode_decoding():
    assert px4_mode_name(OFFBOARD) == "OFFBOARD"
    assert px4_mode_name(HOLD) == "AUTO.LOITER"
    assert px4_mode_name(0x06040000) == "AUTO.LAND"
    assert px4_mode_name(POSCTL) == "POSCTL"
    assert px4_mode_name(0x00FF0000).startswith("UNKNOWN")


def test_heartbeat_tracking_and_mode_decoding(link, autopilot):
    items = until(lambda items: any(isinstance(i, VehicleStatus) for i in items), link, autopilot)
    assert link.connected
    assert any(isinstance(i, LinkEvent) and i.connected for i in items)
    assert link.status.mode_name == "POSCTL" and not link.status.armed and link.status.system_status == 3
    autopilot.armed, autopilot.custom_mode = True, HOLD
    until(lambda items: link.status.hold and link.status.armed, link, autopilot)
    assert link.status.custom_mode == HOLD and link.status.system_status == 4
    assert link.peer_address == ("127.0.0.1", autopilot.port)


def test_companion_heartbeat_goes_out_as_onboard_controller(link, autopilot):
    connect(link, autopilot)
    assert link.send_heartbeat()
    until(lambda _: autopilot.pump() or autopilot.of_type("HEARTBEAT"), link, autopilot)
    hb = autopilot.of_type("HEARTBEAT")[0]
    assert hb.type == 18 and hb.get_srcSystem() == 245 and hb.get_srcComponent() == 191


def test_telemetry_is_decoded_into_enu_flu_with_the_vehicle_clock(link, autopilot):
    connect(link, autopilot)
    q_enu = attitude_from_tilt(0.1, -0.2, 0.3)
    q_ned = quat_enu_flu_to_ned_frd(q_enu)
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(12345, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3))
    autopilot.mav.send(autopilot.mav.attitude_quaternion_encode(12350, *q_ned, 0.01, 0.02, 0.03))
    items = until(lambda items: any(isinstance(i, Attitude) for i in items), link, autopilot)
    pos = next(i for i in items if isinstance(i, LocalPosition))
    att = next(i for i in items if isinstance(i, Attitude))
    assert pos.time_boot_s == pytest.approx(12.345)
    np.testing.assert_allclose(pos.position_enu, [2.0, 1.0, 3.0])  # NED z -3 = 3 m up
    np.testing.assert_allclose(pos.velocity_enu, [0.2, 0.1, 0.3], atol=1e-6)
    np.testing.assert_allclose(att.quaternion_enu_flu, q_enu, atol=1e-6)
    np.testing.assert_allclose(att.body_rates_flu, [0.01, -0.02, -0.03], atol=1e-7)
    assert link.vehicle_time_s == pytest.approx(12.350)


def test_arm_and_offboard_with_acks_and_refusal_until_setpoints_stream(link, autopilot):
    connect(link, autopilot)
    assert link.last_ack(400) is None
    link.arm()
    until(lambda items: link.last_ack(400) is not None, link, autopilot)
    assert link.last_ack(400) == 0
    until(lambda items: link.status.armed, link, autopilot)
    # OFFBOARD before any setpoint: PX4 says TEMPORARILY_REJECTED
    link.set_offboard()
    until(lambda items: link.last_ack(176) is not None, link, autopilot)
    assert link.last_ack(176) == 1 and link.ack(176).count == 1
    # stream a setpoint, ask again: accepted, and the heartbeat reports OFFBOARD
    link.send_attitude_target(attitude_from_tilt(0.0, 0.0, 0.0), 0.5, 1000)
    until(lambda items: autopilot.last_setpoint_wall > 0, link, autopilot)
    link.set_offboard()
    items = until(lambda items: link.ack(176).count == 2, link, autopilot)
    assert link.last_ack(176) == 0
    assert any(isinstance(i, CommandAck) and i.command == 176 and i.accepted for i in items)
    until(lambda items: link.status.offboard, link, autopilot)
    cmd = [m for m in autopilot.of_type("COMMAND_LONG") if m.command == 176][-1]
    assert int(cmd.param1) & 1 and int(cmd.param1) & 128 and cmd.param2 == 6  # custom mode, armed, OFFBOARD
    assert cmd.target_system == 1 and cmd.target_component == 1
    link.set_hold()
    until(lambda items: link.status.hold, link, autopilot)
    assert link.commands_sent(176) == 3


def test_set_attitude_target_content_is_ned_frd(link, autopilot):
    connect(link, autopilot)
    q_enu = attitude_from_tilt(0.0, 0.2, 0.0)  # pitch to accelerate east while facing east
    assert link.send_attitude_target(q_enu, 0.55, 4321)
    until(lambda _: autopilot.of_type("SET_ATTITUDE_TARGET"), link, autopilot)
    sp = autopilot.of_type("SET_ATTITUDE_TARGET")[0]
    assert sp.type_mask == 7 and sp.target_system == 1 and sp.target_component == 1
    assert sp.time_boot_ms == 4321
    assert sp.thrust == pytest.approx(0.55)
    roll, pitch, yaw = euler_zyx_from_quat(np.array(sp.q))
    assert roll == pytest.approx(0.0, abs=1e-6)
    assert pitch == pytest.approx(-0.2, abs=1e-6)  # nose down in FRD
    assert yaw == pytest.approx(math.pi / 2, abs=1e-6)  # facing east = NED yaw +90 deg
    assert (sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "q, thrust",
    [
        ([np.nan, 0.0, 0.0, 1.0], 0.5),
        ([1.0, 0.0, 0.0, np.inf], 0.5),
        ([1.0, 0.1, 0.0, 0.0], 0.5),
        ([1.0, 0.0, 0.0], 0.5),
        ([1.0, 0.0, 0.0, 0.0], float("nan")),
        ([1.0, 0.0, 0.0, 0.0], 1.2),
        ([1.0, 0.0, 0.0, 0.0], -0.1),
    ],
)
def test_send_attitude_target_refuses_invalid_setpoints(link, autopilot, q, thrust):
    connect(link, autopilot)
    sent = link.counters.tx_frames
    with pytest.raises(ValueError):
        link.send_attitude_target(np.array(q), thrust, 100)
    assert link.counters.tx_frames == sent
    time.sleep(0.02)
    autopilot.pump()
    assert not autopilot.of_type("SET_ATTITUDE_TARGET")


def test_request_rates_sends_set_message_interval(link, autopilot):
    connect(link, autopilot)
    link.request_rates({"LOCAL_POSITION_NED": 50.0, "ATTITUDE_QUATERNION": 25.0, "EXTENDED_SYS_STATE": 0.0})
    until(lambda _: len([m for m in autopilot.of_type("COMMAND_LONG") if m.command == 511]) == 3, link, autopilot)
    got = {int(m.param1): m.param2 for m in autopilot.of_type("COMMAND_LONG") if m.command == 511}
    assert got == {32: pytest.approx(20000.0), 31: pytest.approx(40000.0), 245: -1.0}


def test_request_rates_refuses_an_unknown_message_name_before_sending(link, autopilot):
    connect(link, autopilot)
    sent = link.commands_sent(511)
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        link.request_rates({"LOCAL_POSITION_NED": 50.0, "NOT_A_MESSAGE": 10.0})
    assert link.commands_sent(511) == sent


def test_nan_telemetry_is_dropped_and_counted(link, autopilot):
    connect(link, autopilot)
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(100, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(110, 0.0, 0.0, 0.0, float("inf"), 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.attitude_quaternion_encode(120, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.attitude_encode(125, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.attitude_quaternion_encode(130, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(140, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    items = until(lambda items: any(isinstance(i, LocalPosition) for i in items), link, autopilot)
    positions = [i for i in items if isinstance(i, LocalPosition)]
    assert len(positions) == 1 and positions[0].time_boot_s == pytest.approx(0.14)
    assert not any(isinstance(i, Attitude) for i in items)
    assert link.counters.rx_dropped_nan == 4
    assert link.counters.rx_dropped_bad == 1  # the non-unit quaternion


def test_junk_datagrams_are_survived_and_counted(link, autopilot):
    connect(link, autopilot)
    good = autopilot.mav.local_position_ned_encode(500, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0).pack(autopilot.mav)
    corrupted = bytearray(good)
    corrupted[12] ^= 0xFF  # payload byte: CRC fails
    junk_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for payload in (b"\x00\x01garbage", b"\xfd", bytes(corrupted), good[:10], b"\xfe" * 300, bytes(range(256))):
            autopilot.sock.sendto(payload, autopilot.dest)
            junk_sock.sendto(payload, autopilot.dest)  # junk from another port, too
        # a valid frame from another port must not steal the latched peer
        junk_sock.sendto(good, autopilot.dest)
        autopilot.mav.send(autopilot.mav.local_position_ned_encode(600, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
        items = until(lambda items: any(isinstance(i, LocalPosition) for i in items), link, autopilot)
    finally:
        junk_sock.close()
    positions = [i for i in items if isinstance(i, LocalPosition)]
    assert [p.time_boot_s for p in positions] == [pytest.approx(0.6)]
    c = link.counters
    assert c.rx_junk >= 6 and c.rx_truncated >= 2 and c.rx_other_address == 1
    assert link.peer_address == ("127.0.0.1", autopilot.port)
    assert link.connected


def test_frames_from_other_systems_are_ignored(link, autopilot):
    connect(link, autopilot)
    other = MiniAutopilot(link.local_address[1], sysid=7)
    try:
        other.mav.send(other.mav.local_position_ned_encode(700, 9.0, 9.0, 9.0, 0.0, 0.0, 0.0))
        other.custom_mode = OFFBOARD
        other.heartbeat()
        time.sleep(0.05)
        items = link.poll()
    finally:
        other.close()
    assert not any(isinstance(i, (LocalPosition, VehicleStatus)) for i in items)
    assert link.counters.rx_other_source == 2 and link.status.mode_name == "POSCTL"


def test_statustext_is_decoded(link, autopilot):
    connect(link, autopilot)
    autopilot.mav.send(autopilot.mav.statustext_encode(6, b"docking: captured"))
    items = until(lambda items: any(isinstance(i, StatusText) for i in items), link, autopilot)
    st = next(i for i in items if isinstance(i, StatusText))
    assert st.text == "docking: captured" and st.severity == 6


def test_link_loss_is_noticed_and_reconnect_too(link, autopilot):
    connect(link, autopilot)
    lost_at = time.monotonic()
    items = until(lambda items: any(isinstance(i, LinkEvent) and not i.connected for i in items), link, autopilot,
                  heartbeat=False)
    assert time.monotonic() - lost_at == pytest.approx(link.link_timeout_s, abs=0.2)
    assert not link.connected and link.counters.link_losses == 1
    until(lambda items: any(isinstance(i, LinkEvent) and i.connected for i in items), link, autopilot)
    assert link.connected


# ---- liveness: any accepted frame of the autopilot keeps the link up, only a heartbeat brings it up --------------
def _telemetry_messages(ap: MiniAutopilot, t_ms: int) -> list:
    """One 50 Hz telemetry cycle of the autopilot, no heartbeat: a hand-decoded and a pymavlink-decoded message."""
    return [ap.mav.local_position_ned_encode(t_ms, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0),
            ap.mav.sys_status_encode(0, 0, 0, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0)]


def _telemetry(ap: MiniAutopilot, t_ms: int) -> None:
    for msg in _telemetry_messages(ap, t_ms):
        ap.mav.send(msg)


def _stream(link: VehicleLink, duration_s: float, send: Callable[[int], None]) -> list:
    """``send`` every 20 ms for ``duration_s`` while polling the link; everything it decoded meanwhile."""
    items: list = []
    start = time.monotonic()
    t_ms = 1000
    while time.monotonic() - start < duration_s:
        send(t_ms)
        time.sleep(0.02)
        t_ms += 20
        items.extend(link.poll())
    return items


def _lost(items) -> bool:
    return any(isinstance(i, LinkEvent) and not i.connected for i in items)


@pytest.mark.parametrize("hand_decode", [True, False], ids=["hand-decoded", "pymavlink"])
def test_link_stays_alive_on_telemetry_when_heartbeats_are_dropped(hand_decode):
    lk = VehicleLink("udpin:127.0.0.1:0", 245, 191, 1, link_timeout_s=0.6, hand_decode=hand_decode)
    ap = MiniAutopilot(lk.local_address[1])
    try:
        connect(lk, ap)
        items = _stream(lk, 3 * lk.link_timeout_s, lambda t_ms: _telemetry(ap, t_ms))  # heartbeats all lost
        assert not _lost(items) and lk.connected and lk.counters.link_losses == 0
        assert any(isinstance(i, LocalPosition) for i in items) and lk.message_counts["SYS_STATUS"] > 0
        assert lk.message_counts["HEARTBEAT"] == 1 and lk.status is not None
    finally:
        lk.close()
        ap.close()


def test_link_is_lost_when_telemetry_and_heartbeats_both_stop(link, autopilot):
    connect(link, autopilot)
    _stream(link, 2 * link.link_timeout_s, lambda t_ms: _telemetry(autopilot, t_ms))
    last_frame = time.monotonic()
    items = until(_lost, link, autopilot, heartbeat=False)
    # counted from the last telemetry frame, not from the heartbeat 1.2 s earlier
    assert time.monotonic() - last_frame == pytest.approx(link.link_timeout_s, abs=0.2)
    assert not link.connected and link.counters.link_losses == 1
    assert not any(isinstance(i, LinkEvent) and i.connected for i in items)


def test_after_a_loss_telemetry_alone_does_not_bring_the_link_back_a_heartbeat_does(link, autopilot):
    connect(link, autopilot)
    until(_lost, link, autopilot, heartbeat=False)
    items = _stream(link, 0.3, lambda t_ms: _telemetry(autopilot, t_ms))
    assert not link.connected and any(isinstance(i, LocalPosition) for i in items)  # decoded, yet no proof of life
    until(lambda items: any(isinstance(i, LinkEvent) and i.connected for i in items), link, autopilot)
    assert link.connected and link.counters.link_losses == 1


def test_frames_of_other_sources_and_bad_frames_are_not_the_autopilots_proof_of_life(link, autopilot):
    """While the autopilot is silent, neither another system (the other vehicle), a GCS (255/190), another
    component of its own system (a docking latch), its own ids from another address, a CRC-failed frame, nor a
    companion's heartbeat with the autopilot's ids keeps the link up."""
    connect(link, autopilot)
    port = link.local_address[1]
    others = [MiniAutopilot(port, sysid=2), MiniAutopilot(port, sysid=255), MiniAutopilot(port),
              MiniAutopilot(port)]
    gcs, latch = others[1], others[2]
    gcs.mav = mavlink2.MAVLink(_Sink(gcs.sock, gcs.dest), srcSystem=255, srcComponent=190)
    latch.mav = mavlink2.MAVLink(_Sink(latch.sock, latch.dest), srcSystem=1, srcComponent=25)
    elsewhere = others[3]  # sysid 1 / compid 1, but not the latched address (its heartbeat would re-latch it
    # once the link is lost: an autopilot restarted on a new port)

    def send(t_ms: int) -> None:
        for peer in others:
            if peer is not elsewhere:
                peer.heartbeat()
            _telemetry(peer, t_ms)
        for msg in [*_telemetry_messages(autopilot, t_ms), autopilot.mav.heartbeat_encode(2, 12, 1, POSCTL, 3)]:
            frame = bytearray(msg.pack(autopilot.mav))
            frame[-1] ^= 0x5A  # CRC broken
            autopilot.sock.sendto(bytes(frame), autopilot.dest)
        autopilot.mav.send(autopilot.mav.heartbeat_encode(18, 8, 0, 0, 4))  # an onboard controller posing as it

    try:
        sent_from = time.monotonic()
        items = _stream(link, 2 * link.link_timeout_s, send)
    finally:
        for peer in others:
            peer.close()
    assert _lost(items) and not link.connected
    lost_at = next(i.wall_time for i in items if isinstance(i, LinkEvent) and not i.connected)
    assert lost_at - sent_from == pytest.approx(link.link_timeout_s, abs=0.2)
    c = link.counters
    assert c.rx_other_source > 0 and c.rx_other_address > 0 and c.rx_junk > 0 and c.rx_dropped_bad > 0
    assert not any(isinstance(i, (LocalPosition, VehicleStatus)) for i in items)
    assert link.peer_address == ("127.0.0.1", autopilot.port)


def test_udpout_link_talks_to_a_bound_autopilot():
    ap_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap_sock.bind(("127.0.0.1", 0))
    ap_sock.setblocking(False)
    port = ap_sock.getsockname()[1]
    ap_sock.close()
    lk = VehicleLink(f"udpout:127.0.0.1:{port}", 245, 191, 1)
    ap = None
    try:
        assert lk.send_heartbeat()  # udpout: the peer is known from the start
        ap = MiniAutopilot(lk.local_address[1])
        ap.sock.close()
        ap.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        ap.sock.bind(("127.0.0.1", port))
        ap.sock.setblocking(False)
        ap.mav.file = _Sink(ap.sock, lk.local_address)
        lk.arm()
        until(lambda items: lk.last_ack(400) == 0, lk, ap)
        assert lk.connected
    finally:
        lk.close()
        if ap is not None:
            ap.close()


def test_signed_link_drops_unsigned_frames_and_talks_signed():
    secret_key = "dock-test-passphrase"
    lk = VehicleLink("udpin:127.0.0.1:0", 245, 191, 1, signing_key=secret_key)
    import hashlib

    signed = MiniAutopilot(lk.local_address[1], signing_secret=hashlib.sha256(secret_key.encode()).digest())
    unsigned = MiniAutopilot(lk.local_address[1])
    try:
        unsigned.heartbeat()
        unsigned.mav.send(unsigned.mav.local_position_ned_encode(10, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        time.sleep(0.05)
        assert lk.poll() == [] and lk.counters.rx_bad_signature == 2 and not lk.connected
        until(lambda items: lk.connected, lk, signed)
        lk.arm()
        until(lambda items: lk.last_ack(400) == 0, lk, signed)
        assert signed.of_type("COMMAND_LONG")[0].get_signed()
    finally:
        lk.close()
        signed.close()
        unsigned.close()


def test_close_is_idempotent_and_poll_after_close_is_empty():
    lk = VehicleLink("udpin:127.0.0.1:0", 245, 191, 1)
    lk.close()
    lk.close()
    assert lk.poll() == []
    assert lk.send_heartbeat() is False


def test_euler_attitude_and_landed_state_are_decoded(link, autopilot):
    connect(link, autopilot)
    # ATTITUDE in NED/FRD: level, yaw +90 deg = facing east = identity in ENU/FLU
    autopilot.mav.send(autopilot.mav.attitude_encode(2000, 0.0, 0.0, math.pi / 2, 0.1, 0.0, 0.0))
    autopilot.mav.send(autopilot.mav.extended_sys_state_encode(0, 2))  # MAV_LANDED_STATE_IN_AIR
    items = until(lambda items: any(isinstance(i, Attitude) for i in items) and link.status.in_air, link, autopilot)
    att = next(i for i in items if isinstance(i, Attitude))
    np.testing.assert_allclose(att.quaternion_enu_flu, [1.0, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(att.body_rates_flu, [0.1, 0.0, 0.0], atol=1e-7)
    assert link.status.landed_state == 2


def test_random_datagrams_never_break_the_link(link, autopilot):
    connect(link, autopilot)
    rng = np.random.default_rng(1234)
    good = autopilot.mav.local_position_ned_encode(900, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0).pack(autopilot.mav)
    for _ in range(500):
        kind = rng.integers(3)
        if kind == 0:
            payload = rng.bytes(int(rng.integers(1, 300)))
        elif kind == 1:  # a real frame with a few flipped bytes
            payload = bytearray(good)
            for i in rng.integers(0, len(payload), size=int(rng.integers(1, 4))):
                payload[i] ^= int(rng.integers(1, 256))
            payload = bytes(payload)
        else:  # a MAVLink 2 header followed by noise
            payload = b"\xfd" + rng.bytes(int(rng.integers(1, 280)))
        autopilot.sock.sendto(payload, autopilot.dest)
        if rng.random() < 0.05:
            link.poll()
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(950, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
    items = until(lambda items: any(isinstance(i, LocalPosition) and i.time_boot_s == 0.95 for i in items),
                  link, autopilot)
    assert link.connected
    assert link.counters.rx_junk + link.counters.rx_truncated + link.counters.rx_other_source > 300
    for item in items:
        if isinstance(item, LocalPosition):
            assert np.all(np.isfinite(item.position_enu)) and np.all(np.isfinite(item.velocity_enu))


class _ChunkStream:
    """A stream transport handing out pre-cut byte chunks (a frame may straddle two)."""

    stream = True

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks, self.fixed_peer = list(chunks), None

    def recv(self):
        return (self.chunks.pop(0), "pipe") if self.chunks else None

    def send(self, buf: bytes) -> bool:
        return True

    def close(self) -> None:
        pass


def _decoded(items) -> list:
    out = []
    for it in items:
        if isinstance(it, LocalPosition):
            out.append(("pos", it.time_boot_s, it.position_enu.tobytes(), it.velocity_enu.tobytes()))
        elif isinstance(it, Attitude):
            out.append(("att", it.time_boot_s, it.quaternion_enu_flu.tobytes(), it.body_rates_flu.tobytes()))
        elif isinstance(it, VehicleStatus):
            out.append(("status", it.custom_mode, it.armed))
    return out


def test_hand_decoded_telemetry_equals_pymavlink_on_good_bad_and_split_frames():
    """The link decodes its 50-100 Hz telemetry without pymavlink's parser; the result (values, order, counters)
    must be what pymavlink gives, also for corrupt, truncated, foreign and zero-trimmed frames in a stream."""
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    other = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)
    q = quat_enu_flu_to_ned_frd(attitude_from_tilt(0.1, -0.2, 0.3))
    frames = [
        ap.heartbeat_encode(2, 12, 129, OFFBOARD, 4).pack(ap),
        ap.local_position_ned_encode(1000, 1.5, -2.25, -3.0, 0.1, 0.2, 0.0).pack(ap),        # zero-trimmed payload
        ap.attitude_quaternion_encode(1010, *q, 0.01, -0.02, 0.03, [0.0] * 4).pack(ap),
        ap.attitude_encode(1020, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0).pack(ap),
        other.local_position_ned_encode(1030, 9.0, 9.0, 9.0, 0.0, 0.0, 0.0).pack(other),
        ap.local_position_ned_encode(1040, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(ap),           # all-zero payload
    ]
    bad_crc = bytearray(ap.local_position_ned_encode(1050, 4.0, 5.0, 6.0, 0.0, 0.0, 0.0).pack(ap))
    bad_crc[-1] ^= 0x5A
    whole = b"".join(frames)
    split = [whole[:7], whole[7:40], whole[40:41], whole[41:]]          # a stream cut inside frames
    chunks = [whole, frames[1] + b"\x00junk" + bytes(bad_crc) + whole, bytes(bad_crc) + whole, *split, whole,
              whole[:-3], whole]
    def run(hand_decode: bool):
        link = VehicleLink("pipe:test", 255, 190, 1, wall_clock=lambda: 0.0, transport=_ChunkStream(chunks),
                           hand_decode=hand_decode)
        items = []
        for _ in chunks:
            items += link.poll()
        return (_decoded(items), vars(link.counters).copy(), dict(link.message_counts)), link.hand_decoded

    fast, made = run(True)
    slow, none = run(False)
    assert fast == slow and not none
    assert sum(made.values()) >= 6 and {"LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ATTITUDE"} <= set(made)
    assert sum(1 for it in fast[0] if it[0] == "pos") >= 3 and fast[1]["rx_junk"] > 0


def test_decoded_records_are_the_numpy_conversions_bit_for_bit_and_read_only():
    """The link builds its 50-100 Hz records on Python floats; they must equal the frames module's numpy
    conversions to the bit (signed zeros included) and stay read-only like records built the usual way."""
    from offboard.link.frames import frd_to_flu, ned_to_enu, quat_from_euler_zyx, quat_ned_frd_to_enu_flu

    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    q = quat_enu_flu_to_ned_frd(attitude_from_tilt(0.3, -0.1, 2.0))
    frames = [ap.local_position_ned_encode(1000, 1.25, -0.0, 3.5, 0.0, -0.2, -0.0).pack(ap),
              ap.attitude_quaternion_encode(1010, *q, 0.0, -0.02, 0.3, [0.0] * 4).pack(ap),
              ap.attitude_encode(1020, 0.1, -0.2, 3.0, -0.0, 0.5, 0.0).pack(ap)]
    link = VehicleLink("pipe:test", 255, 190, 1, wall_clock=lambda: 0.0, transport=_ChunkStream([b"".join(frames)]))
    pos, att_q, att_e = link.poll()
    parser = mavlink2.MAVLink(None)
    lp, aq, ae = parser.parse_buffer(b"".join(frames))
    f32 = lambda *v: np.array(v, dtype=np.float32).astype(float)  # noqa: E731 - the wire's float32 values
    assert pos.position_enu.tobytes() == ned_to_enu(f32(lp.x, lp.y, lp.z)).tobytes()
    assert pos.velocity_enu.tobytes() == ned_to_enu(f32(lp.vx, lp.vy, lp.vz)).tobytes()
    assert att_q.quaternion_enu_flu.tobytes() == quat_ned_frd_to_enu_flu(f32(aq.q1, aq.q2, aq.q3, aq.q4)).tobytes()
    assert att_q.body_rates_flu.tobytes() == frd_to_flu(f32(aq.rollspeed, aq.pitchspeed, aq.yawspeed)).tobytes()
    q_ned = quat_from_euler_zyx(ae.roll, ae.pitch, ae.yaw)
    assert att_e.quaternion_enu_flu.tobytes() == quat_ned_frd_to_enu_flu(q_ned).tobytes()
    assert att_e.body_rates_flu.tobytes() == frd_to_flu(f32(ae.rollspeed, ae.pitchspeed, ae.yawspeed)).tobytes()
    for arr in (pos.position_enu, pos.velocity_enu, att_q.quaternion_enu_flu, att_e.body_rates_flu):
        assert arr.dtype == float and not arr.flags.writeable
    with pytest.raises(Exception):
        pos.time_boot_s = 0.0
