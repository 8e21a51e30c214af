"""Typed telemetry the vehicle link decodes, already in the project's frames (world ENU, body FLU).

Kept apart from vehicle_link.py so that consumers (the loop, the target companion, logs) never import pymavlink.
Times: ``time_boot_s`` is the vehicle clock (MAVLink time_boot_ms / 1000, simulation time in the SITL);
``*_wall`` fields are the companion's ``time.monotonic()`` at receipt (monotonic wall-rate clock).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _frozen_array(obj: object, name: str, size: int) -> None:
    arr = np.array(getattr(obj, name), dtype=float).reshape(size)
    arr.setflags(write=False)
    object.__setattr__(obj, name, arr)


def _frozen(values: tuple[float, ...]) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr


def _of_floats(cls: type, time_boot_s: float, a: tuple[float, ...], b: tuple[float, ...]):  # noqa: ANN202
    """An instance of the frozen telemetry record ``cls`` from Python floats: the read-only arrays its
    ``__post_init__`` would make of them, without the dataclass machinery (the link's 50-100 Hz decode)."""
    obj = object.__new__(cls)
    names = cls.__dataclass_fields__
    first, second, third = names
    obj.__dict__.update({first: time_boot_s, second: _frozen(a), third: _frozen(b)})
    return obj


@dataclass(frozen=True, eq=False)
class LocalPosition:
    """LOCAL_POSITION_NED converted to ENU."""

    time_boot_s: float
    position_enu: np.ndarray
    velocity_enu: np.ndarray

    def __post_init__(self) -> None:
        _frozen_array(self, "position_enu", 3)
        _frozen_array(self, "velocity_enu", 3)

    @classmethod
    def of_floats(cls, time_boot_s: float, position: tuple[float, float, float],
                  velocity: tuple[float, float, float]) -> "LocalPosition":
        return _of_floats(cls, time_boot_s, position, velocity)


@dataclass(frozen=True, eq=False)
class Attitude:
    """ATTITUDE_QUATERNION (or ATTITUDE) converted to q_enu_flu and FLU body rates (rad/s)."""

    time_boot_s: float
    quaternion_enu_flu: np.ndarray
    body_rates_flu: np.ndarray

    def __post_init__(self) -> None:
        _frozen_array(self, "quaternion_enu_flu", 4)
        _frozen_array(self, "body_rates_flu", 3)

    @classmethod
    def of_floats(cls, time_boot_s: float, quaternion: tuple[float, float, float, float],
                  body_rates: tuple[float, float, float]) -> "Attitude":
        return _of_floats(cls, time_boot_s, quaternion, body_rates)


@dataclass(frozen=True)
class VehicleStatus:
    """HEARTBEAT (+ EXTENDED_SYS_STATE's landed state) of the autopilot."""

    armed: bool
    custom_mode: int
    mode_name: str  # PX4 names: "OFFBOARD", "AUTO.LOITER", "POSCTL", ...
    landed_state: int  # MAV_LANDED_STATE: 0 undefined, 1 on ground, 2 in air, 3 takeoff, 4 landing
    system_status: int  # MAV_STATE: 3 standby, 4 active, 5 critical
    last_heartbeat_wall: float
    base_mode: int = 0
    autopilot: int = 0
    # Decided by the link from the numbers (PX4 custom_mode, MAV_LANDED_STATE), not from the names above.
    offboard: bool = False  # PX4 OFFBOARD
    hold: bool = False  # PX4 AUTO.LOITER (Hold)
    in_air: bool = False  # MAV_LANDED_STATE_IN_AIR


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK from the autopilot; ``count`` numbers the acks of this command id since the link opened."""

    command: int
    result: int  # MAV_RESULT: 0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported, 4 failed
    wall_time: float
    count: int
    accepted: bool = False  # result is MAV_RESULT_ACCEPTED (decided by the link)


@dataclass(frozen=True, eq=False)
class RelativeTarget:
    """LANDING_TARGET in MAV_FRAME_BODY_FRD with a valid position (a docking camera's detection), converted to
    body FLU: the seen vehicle's centre relative to this vehicle's, at ``time_boot_s`` (the exposure)."""

    time_boot_s: float
    position_flu: np.ndarray

    def __post_init__(self) -> None:
        _frozen_array(self, "position_flu", 3)


@dataclass(frozen=True)
class StatusText:
    severity: int
    text: str
    wall_time: float


@dataclass(frozen=True)
class LinkEvent:
    """The link came up on the autopilot's heartbeat (connected=True), or nothing accepted from the autopilot, heartbeat
    or telemetry, arrived for the link timeout (False). The rule: ``offboard.link.vehicle_link``'s docstring."""

    connected: bool
    wall_time: float


@dataclass(frozen=True)
class VehicleRestart:
    """The autopilot's clock went backwards: it rebooted (or its simulator restarted). Everything stamped on the
    old clock is void. Reported by the vehicle session just before the first sample on the new clock."""

    time_boot_s: float  # the first sample's time on the new clock
    previous_time_boot_s: float  # the last one on the old clock


@dataclass(frozen=True)
class SystemTime:
    """SYSTEM_TIME: the autopilot's UTC (``time_unix_us``; 0 = it has none, e.g. no GPS time) at its boot clock."""

    time_unix_us: int
    time_boot_s: float


@dataclass(frozen=True)
class TimesyncReply:
    """A TIMESYNC answer to this companion's request: ``tc1_ns`` the autopilot's boot clock, ``ts1_ns`` the
    companion's clock when it asked (mirrored), ``rx_ns`` the companion's clock on arrival."""

    tc1_ns: int
    ts1_ns: int
    rx_ns: int


@dataclass(frozen=True)
class GlobalOrigin:
    """GPS_GLOBAL_ORIGIN: the autopilot estimator's local origin (WGS84 deg, m AMSL); its LOCAL_POSITION_NED is
    relative to it."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """HIL_STATE_QUATERNION as PX4 streams it from its *_groundtruth topics (its "GROUND_TRUTH" stream; PX4 SIH's
    physics state): WGS84 position (deg, m AMSL), velocity converted to ENU (m/s), attitude to q_enu_flu and FLU
    body rates (rad/s). ``wall_time`` is the receiver's clock at receipt (PX4's two streams of this id differ in
    whether they set ``time_usec``, so it is not used)."""

    wall_time: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    velocity_enu: np.ndarray
    quaternion_enu_flu: np.ndarray
    body_rates_flu: np.ndarray

    def __post_init__(self) -> None:
        _frozen_array(self, "velocity_enu", 3)
        _frozen_array(self, "quaternion_enu_flu", 4)
        _frozen_array(self, "body_rates_flu", 3)
