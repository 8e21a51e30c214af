"""Configuration of the simulator: the tables of the shared TOML file that the SITL reads, validated on load.

The SITL reads the same file as the offboard processes (``configs/paper.toml`` and scenario files that name it
in ``extends``). It cannot import ``offboard/``, so the small loader is written again here with the same
behaviour: tables merge key by key along the ``extends`` chain, unknown keys are errors, and every error reads
``<file>: <dotted.key>: <message>``. The offboard-only tables (``planner``, ``estimator``, ``link``, ``zenoh``)
are accepted without being interpreted.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
NonNegVec3 = Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=3, max_length=3)]
PosVec3 = Annotated[list[Annotated[float, Field(gt=0)]], Field(min_length=3, max_length=3)]


class SitlConfigError(ValueError):
    """A config file the simulator cannot use; the message names the file and the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="after")
    @classmethod
    def _finite(cls, value: Any) -> Any:
        values = value if isinstance(value, list) else [value]
        for item in values:
            if isinstance(item, float) and not math.isfinite(item):
                raise ValueError("must be finite")
        return value


# --- tables shared with the offboard side (same fields, validated independently) -------------------------


class Obstacle(_Strict):
    kind: Literal["sphere"] = "sphere"
    center: Vec3
    radius: float = Field(gt=0)


class WorldConfig(_Strict):
    frame: Literal["ENU"] = "ENU"
    origin: str = Field(min_length=1)
    gravity: float = Field(gt=0)
    home_lat_deg: float = Field(ge=-90, le=90)
    home_lon_deg: float = Field(ge=-180, le=180)
    home_alt_m: float
    obstacles: list[Obstacle] = Field(default_factory=list)


class ScenarioConfig(_Strict):
    chaser_start: Vec3
    target_start: Vec3
    yaw_deg: float = Field(ge=-180, le=180)
    target_motion: Literal["stationary", "constant_velocity"]
    target_velocity: Vec3
    target_disturbance_std: float = Field(ge=0)
    duration_s: float = Field(gt=0)


class DockingConfig(_Strict):
    axis: Vec3
    cone_half_angle_deg: float = Field(gt=0, lt=90)
    eps_p: float = Field(gt=0)
    eps_v: float = Field(gt=0)
    chaser_interface: Vec3
    target_interface: Vec3


class VehicleConfig(_Strict):
    sysid: int = Field(ge=1, le=255)
    mass_kg: float = Field(gt=0)
    arm_length_m: float = Field(gt=0)
    max_thrust_per_mass: float = Field(gt=0)
    hover_thrust: float = Field(gt=0, lt=1)


class VehiclesConfig(_Strict):
    chaser: VehicleConfig
    target: VehicleConfig


# --- the simulator's own tables ---------------------------------------------------------------------------


class WindConfig(_Strict):
    sigma: float = Field(ge=0)            # random-walk intensity: dw ~ N(0, sigma^2 I) per second
    max_speed: float = Field(ge=0)        # |w| is clipped to this
    drag_per_mass: float = Field(ge=0)    # linear drag a = k (w - v), 1/s (PX4 SIH KDV / mass)
    initial: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # wind at boot, m/s (sigma 0: constant wind)


class AirframeConfig(_Strict):
    """Collision primitives of both quadrotors (body FLU), and the rotor constants. Shapes are defined once here
    and exposed by ``sitl.mjcf.vehicle_collision_shapes`` for the planner's signed distance."""

    # Sizes scale with each vehicle's ``arm_length_m``; the same layout as offboard/collision.py's copy.
    body_half_xy_per_arm: float = Field(default=0.45, gt=0)     # central box half width / arm length
    body_half_z: float = Field(default=0.025, gt=0)             # central box half height, m
    rotor_radius_per_arm: float = Field(default=0.38, gt=0)     # rotor disc radius / arm length
    rotor_half_height: float = Field(default=0.005, gt=0)
    rotor_height: float = Field(default=0.02)                   # rotor plane above the centre of mass, m
    body_mass_fraction: float = Field(default=0.6, gt=0, lt=1)  # rest of the mass sits in the 4 motors
    yaw_torque_per_thrust: float = Field(default=0.016, gt=0)   # rotor drag torque / thrust, m
    motor_tau_s: float = Field(default=0.02, ge=0, le=0.1)      # first-order motor lag; 0 = none


class AttitudeGains(_Strict):
    """PX4-like cascade: quaternion error -> body-rate setpoint (P) -> torque (PID on rate, times inertia)."""

    angle_p: PosVec3 = [12.0, 12.0, 4.0]          # rad/s per rad (MC_ROLL_P, MC_PITCH_P, MC_YAW_P)
    max_rate_deg_s: PosVec3 = [220.0, 220.0, 200.0]
    rate_p: PosVec3 = [28.0, 28.0, 12.0]           # angular acceleration per rate error, 1/s
    rate_i: NonNegVec3 = [5.0, 5.0, 2.0]
    rate_d: NonNegVec3 = [0.0, 0.0, 0.0]
    rate_i_limit: PosVec3 = [2.0, 2.0, 1.0]        # limit on the integrator's angular-acceleration term


class PositionGains(_Strict):
    """Hold/Land position controller: position P -> velocity PID -> acceleration -> attitude + thrust."""

    pos_p: PosVec3 = [2.0, 2.0, 2.5]
    vel_p: PosVec3 = [4.0, 4.0, 5.0]
    vel_i: NonNegVec3 = [2.0, 2.0, 2.0]
    vel_i_limit: float = Field(default=2.0, gt=0)      # m/s^2
    max_speed_xy: float = Field(default=2.0, gt=0)
    max_speed_z: float = Field(default=1.0, gt=0)
    max_tilt_deg: float = Field(default=35.0, gt=0, lt=90)
    land_speed: float = Field(default=0.7, gt=0)       # PX4 MPC_LAND_SPEED
    landed_speed: float = Field(default=0.1, gt=0)     # |v| below this while touching the ground ...
    landed_time_s: float = Field(default=0.3, gt=0)    # ... for this long -> landed


class SitlParams(_Strict):
    physics_dt: float = Field(gt=0, le=0.002)          # 500 Hz is the floor (DESIGN.md)
    speed_factor: float = Field(gt=0)
    position_noise_std: float = Field(ge=0)
    velocity_noise_std: float = Field(ge=0)
    com_of_loss_t: float = Field(gt=0)
    hold_land_after_s: float = Field(gt=0)
    com_disarm_prflt: float = Field(gt=0)
    bind_address: str = Field(min_length=1)
    truth_log_rate_hz: float = Field(default=100.0, gt=0, le=1000)
    # per-axis (ENU) scale of the drag drift of the kinematic target: 1 = drifts like a passive body in the wind
    target_wind_coupling: NonNegVec3 = [1.0, 1.0, 1.0]
    airframe: AirframeConfig = Field(default_factory=AirframeConfig)
    attitude: AttitudeGains = Field(default_factory=AttitudeGains)
    position: PositionGains = Field(default_factory=PositionGains)
    # ports, remotes and stream rates of the MAVLink side: validated by sitl.runtime_config.SitlWireConfig
    wire: dict[str, Any] = Field(default_factory=dict)


class SitlConfig(_Strict):
    """Everything the simulator reads. The offboard-only tables stay opaque."""

    schema_: int = Field(alias="schema", ge=1, le=1)
    name: str
    world: WorldConfig
    scenario: ScenarioConfig
    docking: DockingConfig
    vehicles: VehiclesConfig
    wind: WindConfig
    sitl: SitlParams
    planner: dict[str, Any] = Field(default_factory=dict)
    estimator: dict[str, Any] = Field(default_factory=dict)
    link: dict[str, Any] = Field(default_factory=dict)
    zenoh: dict[str, Any] = Field(default_factory=dict)
    # Tables other processes own (the companion's mission phases, campaign runner, metrics): opaque here so
    # they can grow without the simulator changing; any other unknown top-level key is still an error.
    mission: dict[str, Any] = Field(default_factory=dict)
    campaign: dict[str, Any] = Field(default_factory=dict)
    metrics: dict[str, Any] = Field(default_factory=dict)
    extends: str | None = None
    source_path: str | None = None     # set by the loader: the file this came from (for run folders)

    def vehicle(self, name: str) -> VehicleConfig:
        if name not in ("chaser", "target"):
            raise KeyError(f"no vehicle named {name!r}")
        return getattr(self.vehicles, name)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_tree(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    path = Path(path).resolve()
    if path in seen:
        raise SitlConfigError(f"{path}: extends: cycle through {' -> '.join(str(p) for p in seen)}")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise SitlConfigError(f"{path}: file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SitlConfigError(f"{path}: not valid TOML: {exc}") from exc
    parent = data.get("extends")
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise SitlConfigError(f"{path}: extends: must be a file name")
    merged = _merge(_read_tree(path.parent / parent, seen + (path,)), data)
    merged.pop("extends", None)
    return merged


def load_sitl_config(path: str | Path, overrides: dict[str, Any] | None = None) -> SitlConfig:
    """Load and validate ``path`` (following ``extends``); ``overrides`` is a nested dict merged over it."""
    path = Path(path)
    data = _read_tree(path)
    if overrides:
        data = _merge(data, overrides)
    data.pop("source_path", None)
    try:
        cfg = SitlConfig.model_validate({**data, "source_path": str(path.resolve())})
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            key = ".".join(str(part) for part in err["loc"]) or "<top>"
            lines.append(f"{path}: {key}: {err['msg']}")
        raise SitlConfigError("\n".join(lines)) from None
    for name in ("chaser", "target"):
        v = cfg.vehicle(name)
        if abs(v.hover_thrust * v.max_thrust_per_mass - cfg.world.gravity) > 0.05 * cfg.world.gravity:
            raise SitlConfigError(
                f"{path}: vehicles.{name}.hover_thrust: hover_thrust * max_thrust_per_mass must equal gravity "
                f"within 5 % (got {v.hover_thrust * v.max_thrust_per_mass:.3f} m/s^2)"
            )
    min_z = cfg.sitl.airframe.body_half_z + 0.05
    for key in ("chaser_start", "target_start"):
        if getattr(cfg.scenario, key)[2] < min_z:
            raise SitlConfigError(f"{path}: scenario.{key}: vehicles boot airborne: z must be >= {min_z:.3f} m")
    if cfg.wind.max_speed == 0 and cfg.wind.sigma > 0:
        raise SitlConfigError(f"{path}: wind.max_speed: must be > 0 when wind.sigma > 0")
    return cfg
