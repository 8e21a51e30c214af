"""One vehicle's MAVLink face: decode incoming frames, validate, dispatch, and encode its telemetry streams.

A :class:`VehicleEndpoint` serves one vehicle over any number of :class:`MavlinkLink` (the offboard/API link and the
GCS link, or the lockstep's pipe). Everything the vehicle says is stamped with vehicle (simulation) time; every
frame that arrives is counted as ok, bad (CRC/parse/truncated), rejected (valid MAVLink this vehicle refuses:
wrong target, bad quaternion, NaN thrust) or unhandled (valid, not something this autopilot answers).

The endpoint never touches physics directly except through the World calls it is handed: it converts the
NED/FRD setpoint with :mod:`sitl.frames` and passes it on only while the commander is in OFFBOARD and armed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

from sitl import frames
from sitl.commander import Commander, CommandResult, FlightMode, mode_from_px4
from sitl.mavlink_codec import FrameDecoder, FrameEncoder, MAVLinkMessage, mavlink2, raw_frame
from sitl.streams import StreamScheduler
from sitl.tlog import TlogWriter
from sitl.transport import Address, Transport

log = logging.getLogger(__name__)
M = mavlink2

TYPE_MASK_ROLL_RATE_IGNORE = 1
TYPE_MASK_PITCH_RATE_IGNORE = 2
TYPE_MASK_YAW_RATE_IGNORE = 4
TYPE_MASK_THROTTLE_IGNORE = 64
TYPE_MASK_ATTITUDE_IGNORE = 128
FORCE_MAGIC = 21196
EARTH_RADIUS_M = 6_378_137.0
MAV_COMP_ID_AUTOPILOT1 = 1

# Sensors PX4 reports present/enabled/healthy in SYS_STATUS (the subset a simulated quadrotor has).
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_PREARM_CHECK
)

_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as PX4 v1.15.0 release


class WorldPort(Protocol):
    """The World calls an endpoint makes (``sitl.world.World`` provides them)."""

    time_s: float

    def truth(self, name: str) -> Any: ...

    def command_attitude(self, name: str, q_enu_flu: Any, thrust_norm: float) -> None: ...

    def command_rates(self, name: str, rates_flu: Any, thrust_norm: float) -> None: ...

    def record_command(self, name: str, kind: str, payload: Any) -> None: ...


@dataclass(frozen=True)
class VehicleIdentity:
    name: str
    sysid: int
    compid: int = MAV_COMP_ID_AUTOPILOT1


@dataclass(frozen=True)
class EndpointSettings:
    hover_thrust: float
    position_noise_std: float
    velocity_noise_std: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    params: tuple[tuple[str, float], ...]  # PARAM_VALUE list, REAL32
    unix_epoch_us: int  # SYSTEM_TIME's time_unix_usec at vehicle time 0


@dataclass
class LinkCounters:
    rx_chunks: int = 0
    rx_ok: int = 0
    rx_bad: int = 0
    rx_rejected: int = 0
    rx_unhandled: int = 0
    rx_errors: int = 0
    rx_bad_signature: int = 0
    tx_frames: int = 0

    def summary(self) -> str:
        return (
            f"rx_ok={self.rx_ok} rx_bad={self.rx_bad} rx_rejected={self.rx_rejected} "
            f"rx_unhandled={self.rx_unhandled} rx_errors={self.rx_errors} rx_bad_signature={self.rx_bad_signature} "
            f"tx={self.tx_frames}"
        )


@dataclass(frozen=True)
class LinkStats:
    name: str
    transport: str
    rx_chunks: int
    rx_ok: int
    rx_bad: int
    rx_rejected: int
    rx_unhandled: int
    rx_errors: int
    rx_bad_signature: int
    tx_frames: int
    tx_errors: int


class MavlinkLink:
    """One channel: a transport, its own parser and sequence numbers, its own stream rates, counters, .tlog."""

    def __init__(
        self,
        name: str,
        transport: Transport,
        identity: VehicleIdentity,
        streams_hz: dict[int, float],
        *,
        tlog_path: Path | None = None,
        unix_epoch_us: int = 0,
        signing_secret: bytes | None = None,
    ) -> None:
        self.name = name
        self.transport = transport
        self.signed = signing_secret is not None
        self.decoder = FrameDecoder(datagram_mode=transport.datagram_mode, signing_secret=signing_secret)
        self.encoder = FrameEncoder(identity.sysid, identity.compid, signing_secret)
        self.factory = self.encoder.factory
        self.scheduler = StreamScheduler(streams_hz)
        self.counters = LinkCounters()
        self._tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self._epoch_us = unix_epoch_us
        self.now_s = 0.0  # set by the endpoint before sending, for .tlog stamps
        self._bad_logged = 0

    def send(self, msg: MAVLinkMessage) -> None:
        frame = self.encoder.pack(msg)
        self.transport.send(frame)
        self.counters.tx_frames += 1
        if self._tlog is not None:
            self._tlog.write(self._stamp_us(), frame)

    def log_rx(self, msg: MAVLinkMessage) -> None:
        if self._tlog is not None:
            self._tlog.write(self._stamp_us(), raw_frame(msg))

    def note_bad(self, reasons: tuple[str, ...]) -> None:
        self.counters.rx_bad += len(reasons)
        # Log the first few in full, then only every 1000th: a flood must not flood the log too.
        for reason in reasons:
            self._bad_logged += 1
            if self._bad_logged <= 5 or self._bad_logged % 1000 == 0:
                log.info("%s: dropped bad input (%d so far): %s", self.name, self.counters.rx_bad, reason)

    def _stamp_us(self) -> int:
        return self._epoch_us + int(round(self.now_s * 1e6))

    def stats(self) -> LinkStats:
        c = self.counters
        tx_errors = int(getattr(self.transport, "tx_errors", 0))
        return LinkStats(
            self.name, self.transport.describe(), c.rx_chunks, c.rx_ok, c.rx_bad, c.rx_rejected,
            c.rx_unhandled, c.rx_errors, c.rx_bad_signature, c.tx_frames, tx_errors,
        )

    def close(self) -> None:
        if self._tlog is not None:
            self._tlog.close()
        self.transport.close()


@dataclass
class _Setpoint:
    q_ned_frd: np.ndarray
    thrust: float
    type_mask: int
    rates_frd: np.ndarray | None = None  # body rates (rad/s, FRD) when the setpoint is a rate setpoint


@dataclass
class _NoiseBlock:
    """Pre-drawn standard normals (a block at a time: one numpy call per 1024 samples, not per sample)."""

    rng: np.random.Generator
    block: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    index: int = 0

    def next6(self) -> np.ndarray:
        if self.index >= len(self.block):
            self.block = self.rng.standard_normal((1024, 6))
            self.index = 0
        row = self.block[self.index]
        self.index += 1
        return row


class VehicleEndpoint:
    def __init__(
        self,
        identity: VehicleIdentity,
        settings: EndpointSettings,
        commander: Commander,
        world: WorldPort,
        links: list[MavlinkLink],
        noise_seed: tuple[int, ...],
        landed: Callable[[], bool],
    ) -> None:
        self.identity = identity
        self.settings = settings
        self.commander = commander
        self.world = world
        self.links = links
        self._landed = landed
        self._setpoint: _Setpoint | None = None
        self._noise = [_NoiseBlock(np.random.default_rng([*noise_seed, k])) for k in range(len(links))]
        self._param_names = [name for name, _ in settings.params]
        self._params = dict(settings.params)
        self._handlers: dict[str, Callable[[MavlinkLink, MAVLinkMessage, float], None]] = {
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
            "HEARTBEAT": self._on_heartbeat,
        }
        self._builders: dict[int, Callable[[MavlinkLink, int, Any], MAVLinkMessage]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_ned,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position_int,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw_int,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
        }
        self._heartbeat_seen = False

    # ---- receive ------------------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        """Drain every link's transport and act on what arrived. Never raises on bad input."""
        for link in self.links:
            link.now_s = now_s
            for chunk in link.transport.receive():
                link.counters.rx_chunks += 1
                decoded = link.decoder.feed(chunk.data)
                if decoded.bad:
                    link.note_bad(decoded.bad_reasons)
                if decoded.bad_signature:
                    link.counters.rx_bad_signature += decoded.bad_signature
                for msg in decoded.messages:
                    link.counters.rx_ok += 1
                    link.log_rx(msg)
                    self._latch(link, chunk.source)
                    self._dispatch(link, msg, now_s)

    def _latch(self, link: MavlinkLink, source: Address | None) -> None:
        link.transport.latch(source)

    def _dispatch(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            link.counters.rx_unhandled += 1
            return
        try:
            handler(link, msg, now_s)
        except Exception:  # a handler bug must not take the vehicle down; it is counted and logged loudly
            link.counters.rx_errors += 1
            log.exception("%s: error handling %s", link.name, msg.get_type())

    def _for_me(self, target_system: int, target_component: int | None) -> bool:
        if target_system not in (0, self.identity.sysid):
            return False
        return target_component is None or target_component in (0, self.identity.compid)

    # ---- handlers -----------------------------------------------------------------------------------------
    def _on_heartbeat(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if not self._heartbeat_seen:
            self._heartbeat_seen = True
            log.info("%s: first HEARTBEAT from %d/%d", link.name, msg.get_srcSystem(), msg.get_srcComponent())

    def _on_set_attitude_target(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        mask = int(msg.type_mask)
        attitude_given = not mask & TYPE_MASK_ATTITUDE_IGNORE
        # PX4: a rate setpoint needs both roll and pitch rates; the attitude, when given, takes precedence
        rates_given = not attitude_given and not mask & (TYPE_MASK_ROLL_RATE_IGNORE | TYPE_MASK_PITCH_RATE_IGNORE)
        thrust_given = not mask & TYPE_MASK_THROTTLE_IGNORE
        q = None
        rates = None
        if attitude_given:
            if not frames.is_unit_quaternion(msg.q):
                link.counters.rx_rejected += 1
                return
            q = np.asarray(msg.q, dtype=float)
            q = q / np.linalg.norm(q)
        elif rates_given:
            yaw_rate = 0.0 if mask & TYPE_MASK_YAW_RATE_IGNORE else float(msg.body_yaw_rate)
            rates = np.array([float(msg.body_roll_rate), float(msg.body_pitch_rate), yaw_rate])
            if not np.all(np.isfinite(rates)):
                link.counters.rx_rejected += 1
                return
        thrust = float(msg.thrust)
        if thrust_given and not math.isfinite(thrust):
            link.counters.rx_rejected += 1
            return
        prev = self._setpoint
        if q is None:
            q = prev.q_ned_frd if prev is not None else self._current_q_ned()
        if not thrust_given:
            thrust = prev.thrust if prev is not None else self.settings.hover_thrust
        thrust = min(1.0, max(0.0, thrust))  # PX4 clips the normalised thrust
        if attitude_given or rates_given:
            self._setpoint = _Setpoint(q, thrust, mask, rates)
        self.world.record_command(
            self.identity.name, "set_attitude_target", (q[0], q[1], q[2], q[3], thrust, float(mask))
        )
        # PX4 publishes offboard_control_mode only for an attitude or a body-rate setpoint
        if thrust_given and (attitude_given or rates_given):
            self.commander.note_proof_of_life(now_s)
        self.apply_setpoint()

    def apply_setpoint(self) -> None:
        """Fly the latest setpoint if the commander lets offboard fly (called on receipt and on entering OFFBOARD)."""
        sp = self._setpoint
        if sp is None or self.commander.mode is not FlightMode.OFFBOARD or not self.commander.armed:
            return
        if sp.rates_frd is not None:
            self.world.command_rates(self.identity.name, frames.frd_to_flu(sp.rates_frd), sp.thrust)
        else:
            self.world.command_attitude(self.identity.name, frames.q_ned_frd_to_enu_flu(sp.q_ned_frd), sp.thrust)

    def _on_command_long(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(link, msg, now_s, params)

    def _on_command_int(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        self._command(link, msg, now_s, params)

    def _command(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float, raw: list[float]) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        # MAVSDK fills unused params with NaN: they mean "unset".
        p: list[float | None] = [float(v) if math.isfinite(float(v)) else None for v in raw]
        command = int(msg.command)
        follow_up: MAVLinkMessage | None = None
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._cmd_arm(now_s, p)
        elif command == M.MAV_CMD_DO_SET_MODE:
            result = self._cmd_set_mode(now_s, p)
        elif command == M.MAV_CMD_NAV_LAND:
            result = self.commander.request_mode(now_s, FlightMode.LAND)
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._cmd_message_interval(link, now_s, p)
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            result, follow_up = self._cmd_request_message(link, now_s, p)
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, follow_up = CommandResult.ACCEPTED, self._autopilot_version(link, 0, None)
        else:
            result = CommandResult.UNSUPPORTED
        self.world.record_command(
            self.identity.name,
            "command_long",
            (float(command), float(result), *(math.nan if v is None else v for v in p[:6])),
        )
        ack = link.factory.command_ack_encode(
            command, int(result), 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        link.send(ack)
        if follow_up is not None:
            link.send(follow_up)
        log.debug("%s: command %d -> %s", link.name, command, result.name)

    def _cmd_arm(self, now_s: float, p: list[float | None]) -> CommandResult:
        if p[0] not in (0.0, 1.0):
            return CommandResult.DENIED
        force = p[1] is not None and int(round(p[1])) == FORCE_MAGIC
        return self.commander.request_arming(now_s, p[0] == 1.0, force=force, landed=self._landed())

    def _cmd_set_mode(self, now_s: float, p: list[float | None]) -> CommandResult:
        base = p[0]
        # Test the custom-mode bit, not equality: MAVSDK sends 129 (armed flag included) while armed.
        if base is None or not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or p[1] is None:
            return CommandResult.DENIED
        mode = mode_from_px4(int(p[1]), int(p[2]) if p[2] is not None else 0)
        if mode is None:
            return CommandResult.DENIED
        return self.commander.request_mode(now_s, mode)

    def _cmd_message_interval(self, link: MavlinkLink, now_s: float, p: list[float | None]) -> CommandResult:
        if p[0] is None or p[1] is None:
            return CommandResult.DENIED
        msg_id = int(p[0])
        if msg_id not in self._builders or msg_id in (
            M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        ):
            return CommandResult.UNSUPPORTED
        link.scheduler.set_interval_us(msg_id, p[1], now_s)
        return CommandResult.ACCEPTED

    def _cmd_request_message(
        self, link: MavlinkLink, now_s: float, p: list[float | None]
    ) -> tuple[CommandResult, MAVLinkMessage | None]:
        if p[0] is None:
            return CommandResult.DENIED, None
        builder = self._builders.get(int(p[0]))
        if builder is None:
            return CommandResult.UNSUPPORTED, None
        return CommandResult.ACCEPTED, builder(link, self._time_boot_ms(now_s), self.world.truth(self.identity.name))

    def _on_param_request_list(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        for index in range(len(self._param_names)):
            link.send(self._param_value(link, index))

    def _on_param_request_read(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        index = int(msg.param_index)
        if index < 0:
            name = _param_id_text(msg.param_id)
            if name not in self._params:
                link.counters.rx_unhandled += 1
                return
            index = self._param_names.index(name)
        if index >= len(self._param_names):
            link.counters.rx_unhandled += 1
            return
        link.send(self._param_value(link, index))

    def _on_param_set(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        # The parameters are configuration (the TOML file is their one home): a set is answered with the
        # unchanged value, which a ground station shows as "not accepted".
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        name = _param_id_text(msg.param_id)
        if name in self._params:
            link.send(self._param_value(link, self._param_names.index(name)))
        else:
            link.counters.rx_unhandled += 1

    def _param_value(self, link: MavlinkLink, index: int) -> MAVLinkMessage:
        name = self._param_names[index]
        return link.factory.param_value_encode(
            name.encode("ascii"), float(self._params[name]), M.MAV_PARAM_TYPE_REAL32, len(self._param_names), index
        )

    def _on_mission_request_list(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        link.send(
            link.factory.mission_count_encode(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, getattr(msg, "mission_type", 0)
            )
        )

    def _on_timesync(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if msg.tc1 != 0:
            return  # a reply to someone else's request
        link.send(
            link.factory.timesync_encode(int(round(now_s * 1e9)), msg.ts1)
        )

    def _on_ping(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if msg.target_system != 0:
            return  # a response, not a request
        link.send(link.factory.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    # ---- send ---------------------------------------------------------------------------------------------
    def emit(self, now_s: float) -> None:
        """Send every stream that is due on every link, from one truth sample."""
        truth = None
        boot_ms = self._time_boot_ms(now_s)
        for link in self.links:
            due = link.scheduler.due(now_s)
            if not due:
                continue
            link.now_s = now_s
            if truth is None:
                truth = self.world.truth(self.identity.name)
            for msg_id in due:
                link.send(self._builders[msg_id](link, boot_ms, truth))

    def announce(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT on every link (PX4 prefixes nothing; 50 characters is the field's size)."""
        log.info("%s: %s", self.identity.name, text)
        for link in self.links:
            link.send(link.factory.statustext_encode(severity, text[:50].encode("ascii", "replace")))

    @staticmethod
    def _time_boot_ms(now_s: float) -> int:
        return int(now_s * 1000.0) & 0xFFFFFFFF

    # ---- message builders (truth in world ENU/FLU -> wire NED/FRD) ----------------------------------------
    def _current_q_ned(self) -> np.ndarray:
        return frames.q_enu_flu_to_ned_frd(np.asarray(self.world.truth(self.identity.name).quaternion, dtype=float))

    def _heartbeat(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        c = self.commander
        # As PX4's HEARTBEAT stream: custom mode always, stabilize while attitude control runs (every mode
        # flown here), auto in the AUTO.* modes (PX4's flag_control_auto_enabled), armed when armed.
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if c.mode is not FlightMode.OFFBOARD:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if c.failsafe:
            status = M.MAV_STATE_CRITICAL
        elif c.armed:
            status = M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY
        return link.factory.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, c.mode.custom_mode, status, 3
        )

    def _sys_status(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        errors = sum(l.counters.rx_bad for l in self.links)
        drop = min(10000, int(10000 * errors / max(1, errors + sum(l.counters.rx_ok for l in self.links))))
        return link.factory.sys_status_encode(
            _SENSORS, _SENSORS, _SENSORS, 100, 16200, -1, 100, drop, min(errors, 65535), 0, 0, 0, 0
        )

    def _attitude(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
        roll, pitch, yaw = frames.euler_from_q_ned_frd(q)
        rates = frames.flu_to_frd(np.asarray(truth.body_rates, dtype=float))
        return link.factory.attitude_encode(boot_ms, roll, pitch, yaw, rates[0], rates[1], rates[2])

    def _attitude_quaternion(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
        rates = frames.flu_to_frd(np.asarray(truth.body_rates, dtype=float))
        return link.factory.attitude_quaternion_encode(
            boot_ms, q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2], [0.0, 0.0, 0.0, 0.0]
        )

    def _local_position_ned(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        s = self.settings
        pos = frames.enu_to_ned(np.asarray(truth.position, dtype=float))
        vel = frames.enu_to_ned(np.asarray(truth.velocity, dtype=float))
        if s.position_noise_std > 0 or s.velocity_noise_std > 0:
            n = self._noise[self.links.index(link)].next6()
            pos = pos + s.position_noise_std * n[:3]
            vel = vel + s.velocity_noise_std * n[3:]
        return link.factory.local_position_ned_encode(boot_ms, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2])

    def _attitude_target(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        sp = self._setpoint
        if sp is not None and self.commander.mode is FlightMode.OFFBOARD:
            q, thrust, mask = sp.q_ned_frd, sp.thrust, sp.type_mask
            if sp.rates_frd is not None:  # a rate setpoint has no attitude: report the one flown now
                r = sp.rates_frd
                q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
                return link.factory.attitude_target_encode(boot_ms, mask, [float(v) for v in q], float(r[0]),
                                                           float(r[1]), float(r[2]), thrust)
        else:
            # Not flying an offboard setpoint: report the attitude being held and the hover thrust.
            q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
            thrust = float(getattr(truth, "thrust_norm", self.settings.hover_thrust))
            mask = 7
        return link.factory.attitude_target_encode(boot_ms, mask, [float(v) for v in q], 0.0, 0.0, 0.0, thrust)

    def _extended_sys_state(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        if bool(truth.landed):
            landed = M.MAV_LANDED_STATE_ON_GROUND
        elif self.commander.mode is FlightMode.LAND:
            landed = M.MAV_LANDED_STATE_LANDING
        else:
            landed = M.MAV_LANDED_STATE_IN_AIR
        return link.factory.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def _system_time(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        unix_us = self.settings.unix_epoch_us + boot_ms * 1000
        return link.factory.system_time_encode(unix_us, boot_ms)

    def _lat_lon_alt(self, pos_ned: np.ndarray) -> tuple[int, int, int]:
        s = self.settings
        lat0 = math.radians(s.home_lat_deg)
        lat = s.home_lat_deg + math.degrees(pos_ned[0] / EARTH_RADIUS_M)
        lon = s.home_lon_deg + math.degrees(pos_ned[1] / (EARTH_RADIUS_M * math.cos(lat0)))
        alt_mm = int(round((s.home_alt_m - pos_ned[2]) * 1000.0))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm

    def _global_position_int(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        pos = frames.enu_to_ned(np.asarray(truth.position, dtype=float))
        vel = frames.enu_to_ned(np.asarray(truth.velocity, dtype=float))
        lat, lon, alt = self._lat_lon_alt(pos)
        _, _, yaw = frames.euler_from_q_ned_frd(frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, float)))
        hdg = int(round(math.degrees(yaw) * 100)) % 36000
        cm = [int(max(-32767, min(32767, round(v * 100)))) for v in vel]
        return link.factory.global_position_int_encode(
            boot_ms, lat, lon, alt, int(round(-pos[2] * 1000)), cm[0], cm[1], cm[2], hdg
        )

    def _gps_raw_int(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        pos = frames.enu_to_ned(np.asarray(truth.position, dtype=float))
        vel = frames.enu_to_ned(np.asarray(truth.velocity, dtype=float))
        lat, lon, alt = self._lat_lon_alt(pos)
        ground = math.hypot(vel[0], vel[1])
        cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) * 100)) % 36000 if ground > 0.2 else 65535
        return link.factory.gps_raw_int_encode(
            boot_ms * 1000, M.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 80, 120, int(round(ground * 100)), cog, 12
        )

    def _home_position(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        lat, lon, alt = self._lat_lon_alt(np.zeros(3))
        return link.factory.home_position_encode(
            lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, boot_ms * 1000
        )

    def _autopilot_version(self, link: MavlinkLink, boot_ms: int, truth: Any) -> MAVLinkMessage:
        zeros8 = [0] * 8
        return link.factory.autopilot_version_encode(
            _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, self.identity.sysid
        )

    def stats(self) -> list[LinkStats]:
        return [link.stats() for link in self.links]

    def close(self) -> None:
        for link in self.links:
            link.close()


def _param_id_text(param_id: Any) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return str(param_id).rstrip("\x00")
