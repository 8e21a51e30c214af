"""One emulated vehicle's MAVLink face: decode incoming frames, validate, dispatch to its flight controller, and
send its telemetry streams (built by :mod:`sitl.wire.telemetry`).

A :class:`VehicleEndpoint` serves one vehicle over any number of :class:`~sitl.wire.channel.MavlinkLink` (the
offboard/API link and the GCS link, or the lockstep's pipe). Everything the vehicle says is stamped with vehicle
(simulation) time; every frame that arrives is counted as ok, bad (CRC/parse/truncated), rejected (valid MAVLink
this vehicle refuses: wrong target, bad quaternion, NaN thrust) or unhandled (valid, not something this autopilot
answers).

A setpoint crosses this file once: SET_ATTITUDE_TARGET is decoded, converted NED/FRD -> ENU/FLU with
:mod:`sitl.wire.frames` and handed to the flight controller, which stores it and decides whether it flies.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from sitl.flight.base import OffboardSetpoint, PositionSetpoint
from sitl.flight.emulated.commander import CommandResult, FlightMode, mode_from_px4
from sitl.physics.truth import VehicleTruth
from sitl.wire import frames
from sitl.wire.channel import LinkStats, MavlinkLink, VehicleIdentity
from sitl.wire.codec import MAVLinkMessage, mavlink2
from sitl.wire.docking_camera import CAMERA_NOISE_STREAM, DockingCamera, landing_target
from sitl.wire.sensor_errors import DelayLine
from sitl.wire.telemetry import Telemetry, TelemetrySettings
from sitl.wire.time_place import VehicleTimePlace
from sitl.wire.transport import Address

if TYPE_CHECKING:  # the wire loads without MuJoCo; the flight controller's module imports the physics
    from sitl.config_realism import DockingCameraConfig
    from sitl.flight.emulated.flight_controller import EmulatedFlightController

__all__ = ["EndpointSettings", "VehicleEndpoint", "WorldPort"]

log = logging.getLogger(__name__)
M = mavlink2

TYPE_MASK_ROLL_RATE_IGNORE = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
TYPE_MASK_PITCH_RATE_IGNORE = M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
TYPE_MASK_YAW_RATE_IGNORE = M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
TYPE_MASK_THROTTLE_IGNORE = M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
TYPE_MASK_ATTITUDE_IGNORE = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
POS_MASK_POSITION_IGNORE = (M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
                            | M.POSITION_TARGET_TYPEMASK_Z_IGNORE)
POS_MASK_VELOCITY_IGNORE = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
                            | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
POS_MASK_YAW_IGNORE = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
FORCE_MAGIC = 21196  # PX4's "force" value for MAV_CMD_COMPONENT_ARM_DISARM param2 (not in the dialect)


class WorldPort(Protocol):
    """What an endpoint reads of the world (``sitl.physics.world.World`` provides it): truth and the truth log."""

    def truth(self, name: str) -> VehicleTruth: ...

    def record_command(self, name: str, kind: str, payload: Any) -> None: ...


@dataclass(frozen=True)
class EndpointSettings:
    telemetry: TelemetrySettings
    params: tuple[tuple[str, float], ...]  # PARAM_VALUE list, REAL32
    time_place: VehicleTimePlace | None = None  # its own boot clock, UTC and origin (default: the world's)
    camera: "DockingCameraConfig | None" = None  # a docking camera this vehicle carries (its LANDING_TARGET)


class VehicleEndpoint:
    """Receives, validates and dispatches one vehicle's MAVLink, answers commands and parameters, and sends its
    streams. Owns the links and their counters; must not keep flight state (the flight controller's) nor touch
    physics (it reads truth for telemetry only)."""

    def __init__(
        self,
        identity: VehicleIdentity,
        settings: EndpointSettings,
        fc: "EmulatedFlightController",
        world: WorldPort,
        links: list[MavlinkLink],
        noise_seed: tuple[int, ...],
    ) -> None:
        self.identity = identity
        self.settings = settings
        self.fc = fc
        self.world = world
        self.links = links
        self.telemetry = Telemetry(identity, settings.telemetry, fc, links, noise_seed, settings.time_place)
        self.time_place = self.telemetry.time_place
        sensors = settings.telemetry.sensors
        self._delay = DelayLine(sensors.latency_s) if sensors is not None and sensors.latency_s > 0 else None
        self.camera = (None if settings.camera is None
                       else DockingCamera(settings.camera, np.random.default_rng([*noise_seed, CAMERA_NOISE_STREAM])))
        self._builders = self.telemetry.builders
        self._param_names = [name for name, _ in settings.params]
        self._params = dict(settings.params)
        self._handlers: dict[str, Callable[[MavlinkLink, MAVLinkMessage, float], None]] = {
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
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
            q = q / math.sqrt(q.dot(q))   # np.linalg.norm(q), the same sqrt of the dot
        elif rates_given:
            yaw_rate = 0.0 if mask & TYPE_MASK_YAW_RATE_IGNORE else float(msg.body_yaw_rate)
            rates = np.array([float(msg.body_roll_rate), float(msg.body_pitch_rate), yaw_rate])
            if not np.isfinite(rates).all():
                link.counters.rx_rejected += 1
                return
        thrust = float(msg.thrust)
        if thrust_given and not math.isfinite(thrust):
            link.counters.rx_rejected += 1
            return
        prev = self.fc.setpoint
        if q is not None:
            q_enu = tuple(float(v) for v in frames.q_ned_frd_to_enu_flu(q))
        else:  # attitude not given: keep the previous setpoint's (or the vehicle's own) attitude
            q_enu = prev.q_enu_flu if prev is not None else tuple(float(v) for v in
                                                                  self.world.truth(self.identity.name).quaternion)
            q = frames.q_enu_flu_to_ned_frd(np.asarray(q_enu, dtype=float))
        if not thrust_given:
            thrust = prev.thrust if prev is not None else self.fc.hover_thrust
        thrust = min(1.0, max(0.0, thrust))  # PX4 clips the normalised thrust
        sp = None
        if attitude_given or rates_given:
            rates_flu = None if rates is None else tuple(float(v) for v in frames.frd_to_flu(rates))
            sp = OffboardSetpoint(q_enu, thrust, mask, rates_flu)
        self.world.record_command(
            self.identity.name, "set_attitude_target", (q[0], q[1], q[2], q[3], thrust, float(mask))
        )
        # PX4 publishes offboard_control_mode only for an attitude or a body-rate setpoint
        self.fc.offboard_setpoint(now_s, sp, proof_of_life=thrust_given and (attitude_given or rates_given))

    def _on_set_position_target_local_ned(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        """PX4's offboard position control, the part a companion flying a path uses: a position in MAV_FRAME_LOCAL_NED
        about the vehicle's own origin, an optional velocity feed-forward and heading. Other frames and
        velocity- or acceleration-only setpoints are not emulated: rejected and counted."""
        if not self._for_me(msg.target_system, msg.target_component):
            link.counters.rx_rejected += 1
            return
        mask = int(msg.type_mask)
        if msg.coordinate_frame != M.MAV_FRAME_LOCAL_NED or mask & POS_MASK_POSITION_IGNORE:
            log.debug("%s: SET_POSITION_TARGET_LOCAL_NED frame %d mask %#x not emulated", self.identity.name,
                      msg.coordinate_frame, mask)
            link.counters.rx_rejected += 1
            return
        pos_ned = (float(msg.x), float(msg.y), float(msg.z))
        vel_ned = (0.0, 0.0, 0.0) if mask & POS_MASK_VELOCITY_IGNORE else (float(msg.vx), float(msg.vy), float(msg.vz))
        yaw_ned = None if mask & POS_MASK_YAW_IGNORE else float(msg.yaw)
        if not all(math.isfinite(v) for v in (*pos_ned, *vel_ned)) or (yaw_ned is not None
                                                                       and not math.isfinite(yaw_ned)):
            link.counters.rx_rejected += 1
            return
        p_enu, v_enu = self.time_place.world_from_local_ned(pos_ned, vel_ned)
        yaw_enu = None if yaw_ned is None else math.pi / 2.0 - yaw_ned
        self.world.record_command(self.identity.name, "set_position_target",
                                  (*pos_ned, *vel_ned, math.nan if yaw_ned is None else yaw_ned, float(mask)))
        self.fc.offboard_position(now_s, PositionSetpoint(tuple(p_enu), tuple(v_enu), yaw_enu, mask))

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
            result = self.fc.request_mode(now_s, FlightMode.LAND)
        elif command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._cmd_message_interval(link, now_s, p)
        elif command == M.MAV_CMD_REQUEST_MESSAGE:
            result, follow_up = self._cmd_request_message(link, now_s, p)
        elif command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, follow_up = CommandResult.ACCEPTED, self.telemetry.autopilot_version(link, 0, None)
        else:
            result = CommandResult.UNSUPPORTED
        self.world.record_command(
            self.identity.name,
            "command_long",
            (float(command), float(result), *(math.nan if v is None else v for v in p[:6])),
        )
        if command == M.MAV_CMD_DO_SET_MODE and result is CommandResult.TEMPORARILY_REJECTED:
            # PX4 (measured, experiments/autopilot_compare.py): its MAVLink receiver ACKs the mode command ACCEPTED,
            # then the commander refuses it with TEMPORARILY_REJECTED: a client must read the last ACK (or the mode)
            link.send(link.factory.command_ack_encode(command, int(CommandResult.ACCEPTED), 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))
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
        return self.fc.request_arming(now_s, p[0] == 1.0, force=force)

    def _cmd_set_mode(self, now_s: float, p: list[float | None]) -> CommandResult:
        base = p[0]
        # Test the custom-mode bit, not equality: MAVSDK sends 129 (armed flag included) while armed.
        if base is None or not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or p[1] is None:
            return CommandResult.DENIED
        mode = mode_from_px4(int(p[1]), int(p[2]) if p[2] is not None else 0)
        if mode is None:
            return CommandResult.DENIED
        return self.fc.request_mode(now_s, mode)

    def _cmd_message_interval(self, link: MavlinkLink, now_s: float, p: list[float | None]) -> CommandResult:
        if p[0] is None or p[1] is None:
            return CommandResult.DENIED
        msg_id = int(p[0])
        if not self.telemetry.streamable(msg_id):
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
        # tc1 in this vehicle's own boot clock (PX4: its hrt time), ts1 mirrored
        link.send(link.factory.timesync_encode(self.time_place.time_boot_ns(now_s), msg.ts1))

    def _on_ping(self, link: MavlinkLink, msg: MAVLinkMessage, now_s: float) -> None:
        if msg.target_system != 0:
            return  # a response, not a request
        link.send(link.factory.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))

    # ---- send ---------------------------------------------------------------------------------------------
    def emit(self, now_s: float) -> None:
        """Send every stream that is due on every link, from one truth sample."""
        truth = None
        boot_ms = self._time_boot_ms(now_s)
        if self.time_place.update(now_s):
            # an estimator reset: the new origin goes out before any position relative to it (as PX4 does)
            truth = self.world.truth(self.identity.name)
            log.info("%s: estimator origin reset to %s", self.identity.name, self.time_place.origin)
            for link in self.links:
                link.now_s = now_s
                link.send(self.telemetry.gps_global_origin(link, boot_ms, truth))
        if self.telemetry.errors is not None:
            self.telemetry.errors.advance(now_s)
        if self._delay is not None:   # the estimate of latency_s ago: sample truth every tick
            self._delay.push(now_s, self.world.truth(self.identity.name))
            truth = self._delay.get(now_s)
        for link in self.links:
            due = link.scheduler.due(now_s)
            if not due:
                continue
            link.now_s = now_s
            if truth is None:
                truth = self.world.truth(self.identity.name)
            for msg_id in due:
                link.send(self._builders[msg_id](link, boot_ms, truth))
        if self.camera is not None:
            self._emit_camera(now_s)

    def _emit_camera(self, now_s: float) -> None:
        """The docking camera's frame, if one is due (from truth now), and the detections whose latency passed."""
        camera = self.camera
        assert camera is not None
        for det in camera.advance(now_s, self.world.truth):
            usec = self.time_place.time_boot_ns(det.exposure_s) // 1000
            for link in self.links:
                link.now_s = now_s
                link.send(landing_target(link.factory, det, usec))

    def announce(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT on every link (PX4 prefixes nothing; 50 characters is the field's size)."""
        log.info("%s: %s", self.identity.name, text)
        for link in self.links:
            link.send(link.factory.statustext_encode(severity, text[:50].encode("ascii", "replace")))

    def _time_boot_ms(self, now_s: float) -> int:
        return self.time_place.time_boot_ms(now_s)

    def stats(self) -> list[LinkStats]:
        return [link.stats() for link in self.links]

    def close(self) -> None:
        for link in self.links:
            link.close()


def _param_id_text(param_id: Any) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return str(param_id).rstrip("\x00")
