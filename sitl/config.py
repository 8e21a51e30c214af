"""Configuration of the simulator: the tables of the shared TOML file that the SITL reads, validated on load.

The SITL reads the same file as the offboard processes (``configs/paper.toml`` and scenario files that name it
in ``extends``). The shared tables and the loader rules come from ``dockconfig/`` (this package may not import
``offboard/``, nor it this one): tables merge key by key along the ``extends`` chain, unknown keys are errors,
and every error reads ``<file>: <dotted.key>: <message>``. The offboard-only tables (``planner``, ``estimator``,
``link``, ``zenoh``) are accepted without being interpreted.
"""

from __future__ import annotations

import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator

from dockconfig.loader import ConfigFileError, describe_validation_error, read_config_data
from dockconfig.schema import (DockingConfig, HullConfig, NonNegVec3, Obstacle, PosVec3, ScenarioConfig, Vec3,
                               VehicleConfig, VehiclesConfig, WorldConfig, hover_thrust_problem)
from dockconfig.schema import Strict as _Strict
from sitl.config_realism import (DockingCameraConfig, DrydenConfig, GroundEffectConfig, SensorsConfig,
                                 TargetHoldConfig, WakeConfig)

__all__ = ["VEHICLE_NAMES", "DockingConfig", "Obstacle", "Px4Config", "Px4NoiseConfig",
           "ScenarioConfig", "SitlConfig", "SitlConfigError", "VehicleConfig",
           "VehiclesConfig", "WorldConfig", "load_sitl_config"]


# The vehicles of the docking pair, in config order (the order of bodies, links and ports).
VEHICLE_NAMES: tuple[str, ...] = ("chaser", "target")


class SitlConfigError(ConfigFileError):
    """A config file the simulator cannot use; the message names the file and the key."""


# --- the simulator's own tables ---------------------------------------------------------------------------


class WindConfig(_Strict):
    sigma: float = Field(ge=0)            # random-walk intensity: dw ~ N(0, sigma^2 I) per second
    max_speed: float = Field(ge=0)        # |w| is clipped to this
    drag_per_mass: float = Field(ge=0)    # linear drag a = k (w - v), 1/s (PX4 SIH KDV / mass)
    initial: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])  # wind at boot, m/s (sigma 0: constant wind)
    # "random_walk": the paper's (sigma, max_speed, initial); "dryden": turbulence + mean wind + gusts ([wind.dryden])
    model: Literal["random_walk", "dryden"] = "random_walk"
    dryden: DrydenConfig = Field(default_factory=DrydenConfig)


class AirframeConfig(_Strict):
    """``[sitl.airframe]``: what only the simulated plant has (mass distribution, rotor drag torque, motor lag).
    The collision hull is the shared ``[airframe]`` table (``dockconfig.schema.HullConfig``)."""

    body_mass_fraction: float = Field(default=0.6, gt=0, lt=1)  # rest of the mass sits in the 4 motors
    yaw_torque_per_thrust: float = Field(default=0.016, gt=0)   # rotor drag torque / thrust, m
    motor_tau_s: float = Field(default=0.02, ge=0, le=0.1)      # first-order motor lag; 0 = none
    # "com_linear": k m (w - v) at the centre of mass (k = wind.drag_per_mass); "rotor": per-rotor drag in the
    # rotor plane, proportional to thrust (sitl/physics/rotor_drag.py), plus the linear drag along the thrust axis
    drag_model: Literal["com_linear", "rotor"] = "com_linear"
    rotor_drag_per_thrust: float = Field(default=0.0255, ge=0, le=1)   # s/m: F = -k_d T v_air_perp


class AttitudeGains(_Strict):
    """PX4-like cascade: quaternion error -> body-rate setpoint (P) -> torque (PID on rate, times inertia)."""

    angle_p: PosVec3 = [12.0, 12.0, 4.0]          # rad/s per rad (MC_ROLL_P, MC_PITCH_P, MC_YAW_P)
    max_rate_deg_s: PosVec3 = [220.0, 220.0, 200.0]
    rate_p: PosVec3 = [28.0, 28.0, 12.0]           # angular acceleration per rate error, 1/s
    rate_i: NonNegVec3 = [5.0, 5.0, 2.0]
    rate_d: NonNegVec3 = [0.0, 0.0, 0.0]
    rate_i_limit: PosVec3 = [2.0, 2.0, 1.0]        # limit on the integrator's angular-acceleration term
    # A plant-only detuning (the mismatch campaign, issue 13): the loop's response this many times slower than the
    # gains above give, as a softer-tuned or heavier-inertia airframe would be. Every closed-loop pole is divided by
    # it (angle_p and rate_p / s, rate_i / s^2, rate_d unchanged), so the step response is the same shape, s times
    # longer. Never below 1: it can only make the vehicle harder to fly than the planner believes.
    time_scale: float = Field(default=1.0, ge=1.0, le=10.0)
    # How often the attitude and rate loops (and the mixer) run, Hz; 0: every physics step. Between runs the motors
    # keep the last command, as ESCs hold the last output. PX4 runs them on each gyro sample: 250 Hz in our PX4
    # SITL (sensor_period_s 4 ms). The period must be a whole number of physics steps.
    loop_rate_hz: float = Field(default=0.0, ge=0.0)


class PositionGains(_Strict):
    """Hold/Land position controller: position P -> velocity PID -> acceleration -> attitude + thrust."""

    pos_p: PosVec3 = [2.0, 2.0, 2.5]
    vel_p: PosVec3 = [4.0, 4.0, 5.0]
    vel_i: NonNegVec3 = [2.0, 2.0, 2.0]
    # D on the measured velocity's derivative, low-passed (PX4 MPC_XY_VEL_D_ACC / MPC_Z_VEL_D_ACC, MPC_VELD_LP)
    vel_d: NonNegVec3 = [0.0, 0.0, 0.0]
    vel_d_lp_hz: float = Field(default=5.0, gt=0)
    vel_i_limit: float = Field(default=2.0, gt=0)      # m/s^2
    max_speed_xy: float = Field(default=2.0, gt=0)
    max_speed_z: float = Field(default=1.0, gt=0)
    max_tilt_deg: float = Field(default=35.0, gt=0, lt=90)
    land_speed: float = Field(default=0.7, gt=0)       # PX4 MPC_LAND_SPEED
    landed_speed: float = Field(default=0.1, gt=0)     # |v| below this while touching the ground ...
    landed_time_s: float = Field(default=0.3, gt=0)    # ... for this long -> landed
    # How often the position loop runs, Hz; 0: with every attitude-loop run. PX4 runs it on each
    # vehicle_local_position, which our PX4 SITL's ULog holds at 125 Hz. A whole number of attitude-loop periods.
    loop_rate_hz: float = Field(default=0.0, ge=0.0)


class Px4NoiseConfig(_Strict):
    """``[sitl.px4.noise]``: errors of the simulated sensors PX4's EKF2 reads (white noise per sample and bias
    random walks). PX4 needs some: with exact readings EKF2 never reports a stable heading (px4/README.md)."""

    accel_std: float = Field(default=0.05, ge=0)          # m/s^2 white, per sample
    accel_bias_rw: float = Field(default=0.001, ge=0)     # m/s^2 per sqrt(s) random walk
    gyro_std: float = Field(default=0.003, ge=0)          # rad/s
    gyro_bias_rw: float = Field(default=0.0001, ge=0)     # rad/s per sqrt(s)
    mag_std: float = Field(default=0.002, ge=0)           # gauss
    baro_std_m: float = Field(default=0.05, ge=0)         # m of altitude
    baro_bias_rw_m: float = Field(default=0.002, ge=0)    # m per sqrt(s)
    gps_pos_std_h: float = Field(default=0.02, ge=0)      # m
    gps_pos_std_v: float = Field(default=0.04, ge=0)      # m
    gps_vel_std: float = Field(default=0.02, ge=0)        # m/s
    gps_bias_std_m: float = Field(default=0.0, ge=0)      # m per axis, a slowly wandering offset (Gauss-Markov) ...
    gps_bias_tau_s: float = Field(default=60.0, gt=0)     # ... over this correlation time
    gps_eph_m: float = Field(default=0.3, gt=0)           # accuracy the receiver reports (EKF2 weighs by it)
    gps_epv_m: float = Field(default=0.4, gt=0)
    satellites: int = Field(default=16, ge=6, le=40)


_PX4_PARAM_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")   # PX4 parameter names: 16 characters at most


class Px4Config(_Strict):
    """``[sitl.px4]``: how a vehicle with ``autopilot = "px4"`` is run (a real PX4 SITL process per vehicle).

    ``build_dir``: the unpacked PX4 SITL build (``bin/px4`` + ``etc/``) or a PX4-Autopilot
    ``build/px4_sitl_default``; unset = env ``DRONEDOCK_PX4_DIR``, else ``<repo>/.px4/px4-sitl``. A relative
    path is taken from the repository root. The instance of vehicle i is ``instance_base + i``: PX4's ports are
    fixed per instance (TCP 4560+n simulator, UDP 14580+n -> 14540+n offboard, 18570+n -> 14550 GCS)."""

    build_dir: str | None = None
    instance_base: int = Field(default=0, ge=0, le=8)   # PX4 sends to 14549 for instances > 9: keep 14540+n
    noise: Px4NoiseConfig = Field(default_factory=Px4NoiseConfig)
    gps_rate_hz: float = Field(default=10.0, gt=0, le=50)
    truth_rate_hz: float = Field(default=50.0, ge=0, le=250)     # HIL_STATE_QUATERNION (PX4's ground truth); 0 = off
    # simulated UTC at sim time 0 (HIL_GPS time, PX4's SYSTEM_TIME); also picks the WMM epoch of the mag field
    utc_epoch: datetime = datetime(2026, 1, 1, tzinfo=timezone.utc)
    # PX4's boot clock (time_boot_ms) at sim time 0 is boot_offset_s + instance * boot_stagger_s: distinct boot
    # instants per vehicle, as real vehicles have (DESIGN.md)
    boot_offset_s: float = Field(default=1.0, gt=0, le=3600)
    boot_stagger_s: float = Field(default=0.25, ge=0, le=60)
    thr_mdl_fac: float = Field(default=0.0, ge=0, le=1)     # PX4 THR_MDL_FAC; the plant's motor curve follows it
    logging: bool = True                                    # ULog flight logs in run_dir/px4-<name>/log/
    params: dict[str, float] = Field(default_factory=dict)  # extra PX4 parameters, applied after the airframe
    startup_timeout_s: float = Field(default=30.0, gt=0, le=600)   # wall time for PX4 to connect to its port
    reply_timeout_s: float = Field(default=2.0, gt=0, le=60)       # wall time PX4 may take to answer one step

    @field_validator("utc_epoch", mode="after")
    @classmethod
    def _aware(cls, value: datetime) -> datetime:
        if value.tzinfo is None:
            raise ValueError("must carry a time zone (e.g. 2026-01-01T00:00:00Z)")
        return value

    @field_validator("params", mode="after")
    @classmethod
    def _param_names(cls, value: dict[str, float]) -> dict[str, float]:
        for name in value:
            if not _PX4_PARAM_NAME.match(name):
                raise ValueError(f"{name!r} is not a PX4 parameter name (A-Z, 0-9, _; at most 16 characters)")
        return value

    @property
    def utc_epoch_us(self) -> int:
        return int(round(self.utc_epoch.timestamp() * 1e6))


class TimePlaceFault(_Strict):
    """``[[sitl.faults]]``: a time or place event of one simulated autopilot (emulated vehicles only).

    ``utc_step``: from ``at_s`` (simulation time) its SYSTEM_TIME UTC jumps by ``utc_step_s`` (a GPS time jump),
    for ``duration_s`` (0 = for good). ``origin_reset``: at ``at_s`` its estimator origin moves by ``origin_shift_m``
    (ENU m; an estimator reset): a new GPS_GLOBAL_ORIGIN goes out before the next LOCAL_POSITION_NED, which is
    relative to the new origin from then on."""

    vehicle: Literal["chaser", "target"]
    kind: Literal["utc_step", "origin_reset"]
    at_s: float = Field(ge=0)
    utc_step_s: float = 0.0
    duration_s: float = Field(default=0.0, ge=0)
    origin_shift_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])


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
    px4: Px4Config = Field(default_factory=Px4Config)
    wake: WakeConfig = Field(default_factory=WakeConfig)
    ground_effect: GroundEffectConfig = Field(default_factory=GroundEffectConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    docking_camera: DockingCameraConfig = Field(default_factory=DockingCameraConfig)
    target_hold: TargetHoldConfig = Field(default_factory=TargetHoldConfig)
    faults: list[TimePlaceFault] = Field(default_factory=list)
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
    airframe: HullConfig = Field(default_factory=HullConfig)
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
        if name not in VEHICLE_NAMES:
            raise KeyError(f"no vehicle named {name!r}")
        return getattr(self.vehicles, name)


def load_sitl_config(path: str | Path, overrides: dict[str, Any] | None = None) -> SitlConfig:
    """Load and validate ``path`` (following ``extends``); ``overrides`` is a nested dict merged over it."""
    path = Path(path)
    data = read_config_data(path, overrides, SitlConfigError)
    data.pop("source_path", None)
    try:
        cfg = SitlConfig.model_validate({**data, "source_path": str(path.resolve())})
    except ValidationError as exc:
        raise SitlConfigError(describe_validation_error(path, exc)) from None
    problem = hover_thrust_problem(path, cfg.vehicles, cfg.world.gravity)
    if problem:
        raise SitlConfigError(problem)
    min_z = cfg.airframe.body_half_z + 0.05
    for key in ("chaser_start", "target_start"):
        if getattr(cfg.scenario, key)[2] < min_z:
            raise SitlConfigError(f"{path}: scenario.{key}: vehicles boot airborne: z must be >= {min_z:.3f} m")
    for name in VEHICLE_NAMES:
        v = cfg.vehicle(name)
        if v.autopilot == "px4" and v.dynamics != "rigid":
            raise SitlConfigError(f"{path}: vehicles.{name}.dynamics: a vehicle with autopilot = \"px4\" must be "
                                  f"\"rigid\" (PX4 flies a body through its rotors), not {v.dynamics!r}")
    if cfg.wind.max_speed == 0 and cfg.wind.sigma > 0:
        raise SitlConfigError(f"{path}: wind.max_speed: must be > 0 when wind.sigma > 0")
    att_steps = 1
    for key, rate, unit in (("sitl.attitude.loop_rate_hz", cfg.sitl.attitude.loop_rate_hz, None),
                            ("sitl.position.loop_rate_hz", cfg.sitl.position.loop_rate_hz, "attitude")):
        if rate == 0.0:
            continue
        steps = 1.0 / (rate * cfg.sitl.physics_dt)
        whole = loop_steps(rate, cfg.sitl.physics_dt)
        base = att_steps if unit else 1
        if steps < 1.0 - 1e-9 or abs(steps - whole) > 1e-6 or whole % base:
            what = "attitude-loop periods" if unit else "physics steps"
            raise SitlConfigError(f"{path}: {key}: {rate:g} Hz is not a whole number of {what} "
                                  f"(sitl.physics_dt {cfg.sitl.physics_dt:g} s)")
        if unit is None:
            att_steps = whole
    return cfg


def loop_steps(rate_hz: float, physics_dt: float, default: int = 1) -> int:
    """Physics steps per run of a loop at ``rate_hz`` (0: ``default``); load_sitl_config checked it is whole."""
    return default if rate_hz == 0.0 else max(1, int(round(1.0 / (rate_hz * physics_dt))))
