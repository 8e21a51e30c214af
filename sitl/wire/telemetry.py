"""What one emulated vehicle says on MAVLink: its telemetry messages, built from ground truth and its flight
controller's state (world ENU/FLU in, wire NED/FRD out, through :mod:`sitl.wire.frames` only).

:class:`Telemetry` owns the builders, keyed by MAVLink message id (the stream scheduler and REQUEST_MESSAGE use
the ids; names come from pymavlink's dialect), and the per-link position/velocity noise streams. It reads the
flight controller, never commands it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from sitl.flight.emulated.commander import FlightMode
from sitl.physics.truth import VehicleTruth
from sitl.wire import frames
from sitl.wire.channel import MavlinkLink, VehicleIdentity
from sitl.wire.codec import MAVLinkMessage, mavlink2
from sitl.wire.sensor_errors import SensorErrors, rotate_body
from sitl.wire.time_place import GeodeticPoint, VehicleTimePlace

if TYPE_CHECKING:  # the wire loads without MuJoCo; the flight controller's module imports the physics
    from sitl.config_realism import SensorsConfig
    from sitl.flight.emulated.flight_controller import EmulatedFlightController

__all__ = ["Telemetry", "TelemetrySettings"]

M = mavlink2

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
# Messages answered on request only (REQUEST_MESSAGE), never streamed.
ON_REQUEST_ONLY = frozenset({M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                             M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN})

Builder = Callable[[MavlinkLink, int, VehicleTruth], MAVLinkMessage]


@dataclass(frozen=True)
class TelemetrySettings:
    position_noise_std: float
    velocity_noise_std: float
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    unix_epoch_us: int  # SYSTEM_TIME's time_unix_usec at vehicle time 0
    sensors: "SensorsConfig | None" = None  # [sitl.sensors]: bias drift, attitude errors, latency (None = off)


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


class Telemetry:
    """The telemetry builders of one vehicle over its links (message id -> builder)."""

    def __init__(self, identity: VehicleIdentity, settings: TelemetrySettings, fc: "EmulatedFlightController",
                 links: list[MavlinkLink], noise_seed: tuple[int, ...],
                 time_place: VehicleTimePlace | None = None) -> None:
        self.identity = identity
        self.settings = settings
        # the vehicle's own clock and origin (default: booted at simulation time 0 at the mission origin)
        self.time_place = time_place or VehicleTimePlace(
            GeodeticPoint(settings.home_lat_deg, settings.home_lon_deg, settings.home_alt_m),
            utc_epoch_us=settings.unix_epoch_us)
        self.fc = fc
        self.links = links
        # the last position's WGS84 encoding: GLOBAL_POSITION_INT and GPS_RAW_INT of one tick share it, and pymap3d's
        # ecef2geodetic costs ~0.1 ms a call (a pure function of the position: the cached value is the same)
        self._last_geodetic: tuple[bytes, tuple[int, int, int]] | None = None
        self._noise = [_NoiseBlock(np.random.default_rng([*noise_seed, k])) for k in range(len(links))]
        sensors = settings.sensors
        # its own stream (the per-link white-noise streams above are unchanged by it)
        self.errors: SensorErrors | None = (
            SensorErrors(sensors, np.random.default_rng([*noise_seed, 0xB1A5]))
            if sensors is not None and SensorErrors.active(sensors) else None)
        self.builders: dict[int, Builder] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self.gps_global_origin,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def streamable(self, msg_id: int) -> bool:
        return msg_id in self.builders and msg_id not in ON_REQUEST_ONLY

    def heartbeat(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        fc = self.fc
        # As PX4's HEARTBEAT stream: custom mode always, stabilize while attitude control runs (every mode
        # flown here), auto in the AUTO.* modes (PX4's flag_control_auto_enabled), armed when armed.
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if fc.mode is not FlightMode.OFFBOARD:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED
        if fc.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if fc.failsafe:
            status = M.MAV_STATE_CRITICAL
        elif fc.armed:
            status = M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY
        return link.factory.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, fc.mode.custom_mode, status, 3
        )

    def sys_status(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        errors = sum(l.counters.rx_bad for l in self.links)
        drop = min(10000, int(10000 * errors / max(1, errors + sum(l.counters.rx_ok for l in self.links))))
        return link.factory.sys_status_encode(
            _SENSORS, _SENSORS, _SENSORS, 100, 16200, -1, 100, drop, min(errors, 65535), 0, 0, 0, 0
        )

    def _estimated_q(self, truth: VehicleTruth) -> np.ndarray:
        q = np.asarray(truth.quaternion, dtype=float)
        if self.errors is not None:
            q = rotate_body(q, self.errors.attitude_error())
        return q

    def attitude(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        q = frames.q_enu_flu_to_ned_frd(self._estimated_q(truth))
        roll, pitch, yaw = frames.euler_from_q_ned_frd(q)
        rates = frames.flu_to_frd(np.asarray(truth.body_rates, dtype=float))
        return link.factory.attitude_encode(boot_ms, roll, pitch, yaw, rates[0], rates[1], rates[2])

    def attitude_quaternion(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        q = frames.q_enu_flu_to_ned_frd(self._estimated_q(truth))
        rates = frames.flu_to_frd(np.asarray(truth.body_rates, dtype=float))
        return link.factory.attitude_quaternion_encode(
            boot_ms, q[0], q[1], q[2], q[3], rates[0], rates[1], rates[2], [0.0, 0.0, 0.0, 0.0]
        )

    def local_position_ned(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        s = self.settings
        p = np.asarray(truth.position, dtype=float)
        v = np.asarray(truth.velocity, dtype=float)
        if self.errors is not None:
            p = p + self.errors.position_error()
            v = v + self.errors.velocity_error()
        # relative to this vehicle's own estimator origin, not the world's
        pos, vel = self.time_place.local_ned(p, v)
        if s.position_noise_std > 0 or s.velocity_noise_std > 0:
            n = self._noise[self.links.index(link)].next6()
            pos = pos + s.position_noise_std * n[:3]
            vel = vel + s.velocity_noise_std * n[3:]
        return link.factory.local_position_ned_encode(boot_ms, pos[0], pos[1], pos[2], vel[0], vel[1], vel[2])

    def attitude_target(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        sp = self.fc.setpoint
        rates = (0.0, 0.0, 0.0)
        if sp is not None and self.fc.mode is FlightMode.OFFBOARD:
            thrust, mask = sp.thrust, sp.type_mask
            if sp.rates_flu is not None:  # a rate setpoint has no attitude: report the one flown now
                q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
                rates = tuple(float(v) for v in frames.flu_to_frd(np.asarray(sp.rates_flu, dtype=float)))
            else:
                q = frames.q_enu_flu_to_ned_frd(np.asarray(sp.q_enu_flu, dtype=float))
        else:
            # Not flying an offboard setpoint: report the attitude being held and the thrust now.
            q = frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, dtype=float))
            thrust = float(truth.thrust_norm)
            mask = 7
        return link.factory.attitude_target_encode(boot_ms, mask, [float(v) for v in q], *rates, thrust)

    def extended_sys_state(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        if bool(truth.landed):
            landed = M.MAV_LANDED_STATE_ON_GROUND
        elif self.fc.mode is FlightMode.LAND:
            landed = M.MAV_LANDED_STATE_LANDING
        else:
            landed = M.MAV_LANDED_STATE_IN_AIR
        return link.factory.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def system_time(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        # simulated UTC: an epoch plus simulation time (0 without GPS time), beside this vehicle's boot clock
        return link.factory.system_time_encode(self.time_place.unix_us(link.now_s), boot_ms)

    @staticmethod
    def _encode_point(point: GeodeticPoint) -> tuple[int, int, int]:
        return int(round(point.lat_deg * 1e7)), int(round(point.lon_deg * 1e7)), int(round(point.alt_m * 1000.0))

    def _lat_lon_alt(self, position_world: np.ndarray) -> tuple[int, int, int]:
        key = np.asarray(position_world, dtype=float).tobytes()   # bitwise: -0.0 and NaN never alias
        last = self._last_geodetic
        if last is not None and last[0] == key:
            return last[1]
        encoded = self._encode_point(self.time_place.geodetic(position_world))
        self._last_geodetic = (key, encoded)
        return encoded

    def global_position_int(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        pos, vel = self.time_place.local_ned(truth.position, truth.velocity)
        lat, lon, alt = self._lat_lon_alt(truth.position)
        _, _, yaw = frames.euler_from_q_ned_frd(frames.q_enu_flu_to_ned_frd(np.asarray(truth.quaternion, float)))
        hdg = int(round(math.degrees(yaw) * 100)) % 36000
        cm = [int(max(-32767, min(32767, round(v * 100)))) for v in vel]
        return link.factory.global_position_int_encode(
            boot_ms, lat, lon, alt, int(round(-pos[2] * 1000)), cm[0], cm[1], cm[2], hdg
        )

    def gps_raw_int(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        vel = frames.enu_to_ned(np.asarray(truth.velocity, dtype=float))
        lat, lon, alt = self._lat_lon_alt(truth.position)
        ground = math.hypot(vel[0], vel[1])
        cog = int(round(math.degrees(math.atan2(vel[1], vel[0])) * 100)) % 36000 if ground > 0.2 else 65535
        return link.factory.gps_raw_int_encode(
            boot_ms * 1000, M.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 80, 120, int(round(ground * 100)), cog, 12
        )

    def home_position(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        lat, lon, alt = self._encode_point(self.time_place.origin)  # home = the estimator origin
        return link.factory.home_position_encode(
            lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, boot_ms * 1000
        )

    def gps_global_origin(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth) -> MAVLinkMessage:
        """The estimator's local origin: LOCAL_POSITION_NED is relative to it (PX4 sends it on request and on
        change)."""
        lat, lon, alt = self._encode_point(self.time_place.origin)
        return link.factory.gps_global_origin_encode(lat, lon, alt, int(self.time_place.unix_us(link.now_s)))

    def autopilot_version(self, link: MavlinkLink, boot_ms: int, truth: VehicleTruth | None) -> MAVLinkMessage:
        zeros8 = [0] * 8
        return link.factory.autopilot_version_encode(
            _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, self.identity.sysid
        )
