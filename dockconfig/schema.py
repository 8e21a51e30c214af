"""The config tables both sides read, validated the same way (frozen, no unknown keys, finite numbers)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
NonNegVec3 = Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]
PosVec3 = Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]


class Strict(BaseModel):
    """Base of every config table: immutable, unknown keys rejected, NaN/inf rejected."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="after")
    @classmethod
    def _finite(cls, value: Any) -> Any:
        values = value if isinstance(value, list) else [value]
        for item in values:
            if isinstance(item, float) and not math.isfinite(item):
                raise ValueError("must be finite")
        return value


class Obstacle(Strict):
    kind: Literal["sphere"] = "sphere"
    center: Vec3
    radius: float = Field(gt=0)


class WorldConfig(Strict):
    """``[world]``: the shared frame. ``home_*`` is the mission's ENU origin (WGS84 latitude, longitude in degrees,
    altitude in metres, AMSL as MAVLink's GPS_GLOBAL_ORIGIN): both companions convert their vehicle's position
    through the global frame into it, and Zenoh samples carry positions in it."""

    frame: Literal["ENU"] = "ENU"
    origin: str = Field(min_length=1)
    gravity: float = Field(gt=0)
    home_lat_deg: float = Field(ge=-90, le=90)
    home_lon_deg: float = Field(ge=-180, le=180)
    home_alt_m: float
    obstacles: list[Obstacle] = Field(default_factory=list)


class ScenarioConfig(Strict):
    chaser_start: Vec3
    target_start: Vec3
    yaw_deg: float = Field(ge=-180, le=180)
    target_motion: Literal["stationary", "constant_velocity", "circle"]
    target_velocity: Vec3
    target_disturbance_std: float = Field(ge=0)
    duration_s: float = Field(gt=0)
    # "circle": a manoeuvring target turning at constant speed in the horizontal plane, starting at target_start
    # heading along +x (counter-clockwise seen from above for a positive radius)
    target_circle_radius_m: float = Field(default=1.0, gt=0)
    target_circle_speed_mps: float = Field(default=0.3, ge=0)


class DockingConfig(Strict):
    axis: Vec3
    cone_half_angle_deg: float = Field(gt=0, lt=90)
    eps_p: float = Field(gt=0)
    eps_v: float = Field(gt=0)
    # The latch closes once the rule (|dp| <= eps_p, |dv| <= eps_v) has held this long without a break. 0 is the
    # paper's instantaneous rule, which a chaser crossing the capture ball just under eps_v meets in passing; a
    # dwell asks for a held docking point (issue 13: "a fly-through capture does not count").
    capture_dwell_s: float = Field(default=0.0, ge=0, le=5.0)
    chaser_interface: Vec3
    target_interface: Vec3


class HullConfig(Strict):
    """``[airframe]``: the collision hull of both quadrotors (central box + 4 rotor discs, body FLU), read by the
    simulator and the planner alike (``dockconfig.hull``). Sizes scale with each vehicle's ``arm_length_m``."""

    body_half_xy_per_arm: float = Field(default=0.45, gt=0)     # central box half width / arm length
    body_half_z: float = Field(default=0.025, gt=0)             # central box half height, m
    rotor_radius_per_arm: float = Field(default=0.38, gt=0)     # rotor disc radius / arm length
    rotor_half_height: float = Field(default=0.005, gt=0)       # m
    rotor_height: float = Field(default=0.02)                   # rotor plane above the centre of mass, m


class VehicleConfig(Strict):
    """One vehicle: its identity, mass properties, how the simulator moves it and which flight controller flies it."""

    sysid: int = Field(ge=1, le=255)
    mass_kg: float = Field(gt=0)
    arm_length_m: float = Field(gt=0)
    max_thrust_per_mass: float = Field(gt=0)
    hover_thrust: float = Field(gt=0, lt=1)
    # "rigid": a MuJoCo rigid body flown through its 4 rotors by its flight controller; "kinematic": a motion
    # source of the physics layer (the paper's target: scenario.target_motion) that no controller can steer
    dynamics: Literal["rigid", "kinematic"] = "rigid"
    # the flight controller above the body: "emulated" = this project's PX4-like one (sitl/flight/emulated/),
    # "px4" = a real PX4 SITL process using the simulator as its external simulator (sitl/flight/px4/; the
    # vehicle must be "rigid" and boots on the ground, disarmed)
    autopilot: Literal["emulated", "px4"] = "emulated"
    # Time and place of the simulated autopilot (DESIGN.md "Clocks and rates", "Frames"); the companions never read
    # these, they learn both from the autopilot (SYSTEM_TIME, TIMESYNC, GPS_GLOBAL_ORIGIN):
    # the vehicle's boot clock (time_boot_ms) at simulation time 0: each vehicle boots at its own instant
    boot_offset_s: float = Field(default=0.0, ge=0, le=1.0e6)
    # its estimator's local origin (GPS_GLOBAL_ORIGIN; LOCAL_POSITION_NED is relative to it), ENU metres from the
    # mission origin ([world] home); a real vehicle's is where its estimator initialised
    origin_offset_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    # SYSTEM_TIME.time_unix_usec: "gps" = the simulated UTC, "none" = 0 (no GPS time, as PX4 without a fix)
    utc: Literal["gps", "none"] = "gps"


class VehiclesConfig(Strict):
    chaser: VehicleConfig
    target: VehicleConfig


def hover_thrust_problem(path: Path, vehicles: VehiclesConfig, gravity: float) -> str | None:
    """The error message if a vehicle's hover thrust and maximum thrust disagree with gravity (> 5 %), else None."""
    for name in ("chaser", "target"):
        v = getattr(vehicles, name)
        if abs(v.hover_thrust * v.max_thrust_per_mass - gravity) > 0.05 * gravity:
            return (f"{path}: vehicles.{name}.hover_thrust: hover_thrust * max_thrust_per_mass must equal gravity "
                    f"within 5 % (got {v.hover_thrust * v.max_thrust_per_mass:.3f} m/s^2)")
    return None
