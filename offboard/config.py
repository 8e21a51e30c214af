"""Configuration of the companion processes: one TOML schema, validated on load.

A config file may name a base file in ``extends`` (relative to itself); tables are merged key by key, so a
scenario file states only what differs from ``configs/paper.toml``. Every error names the file and the dotted
key. Tables that belong to the SITL only (``sitl``, ``wind``) are accepted here without being interpreted:
the offboard process must not depend on how the simulator is built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError

from dockconfig.loader import ConfigFileError, describe_validation_error, read_config_data
from dockconfig.schema import (DockingConfig, HullConfig, NonNegVec3, Obstacle, PosVec3, ScenarioConfig, Vec3,
                               VehicleConfig, VehiclesConfig, WorldConfig, hover_thrust_problem)
from dockconfig.schema import Strict as _Strict

__all__ = ["ConfigError", "DockingConfig", "Obstacle", "OffboardConfig", "ScenarioConfig", "VehicleConfig",
           "VehiclesConfig", "WorldConfig", "load_offboard_config"]


class ConfigError(ConfigFileError):
    """A config file the companion processes cannot use; the message names the file and the key."""


class PlannerWeights(_Strict):
    q: Vec3
    q_v: float = Field(ge=0)
    q_att: float = Field(ge=0)
    r: Vec3
    q_f: float = Field(ge=0)
    q_v_f: float = Field(ge=0)
    q_att_f: float = Field(ge=0)
    rho_nu: float = Field(gt=0)
    rho_c: float = Field(gt=0)
    rho_u: float = Field(ge=0)
    # Linear penalty on the shared slack of the linearised obstacle and chaser-target distance rows (an exact
    # L-infinity penalty: one slack per constraint family over the horizon).
    rho_s: float = Field(default=1.0e4, gt=0)
    # Weight on the change of each input (roll rad, pitch rad, thrust m/s^2) from one knot to the next and from
    # the command in flight to the plan's first (the usual MPC "delta u" term; not in the paper, whose cost is
    # [0, 0, 0] here). It keeps a replan from answering a few centimetres per second of estimate noise with a step
    # of the attitude setpoint (scp.py).
    r_rate: NonNegVec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    # Position weights while the cone is off (the transfer to the standoff and the hold there); None: ``q``. A
    # lateral weight the final approach needs (realistic.toml) makes the transfer a sprint that overshoots the
    # standoff; the cone's knots keep ``q``.
    q_outside_cone: PosVec3 | None = None


class PlannerConfig(_Strict):
    dt: float = Field(gt=0)
    horizon: int = Field(ge=2, le=200)
    max_iterations: int = Field(ge=1, le=50)
    thrust_min: float = Field(gt=0)
    thrust_max: float = Field(gt=0)
    max_tilt_deg: float = Field(gt=0, lt=90)
    max_speed: float = Field(gt=0)
    clearance: float = Field(gt=0)
    tau_rp: float = Field(gt=0)
    tau_t: float = Field(gt=0)
    weights: PlannerWeights
    # Mission geometry of the planner (see offboard/planning/planner.py).
    standoff_height: float = Field(default=0.6, gt=0)  # standoff point above the docking point along -axis, m
    cone_lateral_threshold: float = Field(default=0.25, gt=0)  # lateral distance that activates the cone, m
    cone_activation_margin_deg: float = Field(default=3.0, ge=0)  # activate only this far inside the cone
    corridor_check: bool = True  # hold the standoff while an obstacle is in the docking corridor
    corridor_margin: float = Field(default=0.10, ge=0)  # docking corridor's extra distance from obstacles, m
    cone_knots: int = Field(default=25, ge=1, le=200)  # final knots carrying the cone (<= horizon)
    approach_time_constant: float = Field(default=1.0, gt=0)  # descent along the axis decays with this, s
    approach_max_descent_mps: float = Field(default=1.0e3, gt=0)  # ... but never faster than this, m/s
    # The glide levels off this fraction of docking.eps_p above the docking point instead of at it (0 = the
    # glide to the docking point). Inside the capture sphere the latch closes once the relative velocity is under
    # eps_v; not descending further keeps the approach angle of a position error the chaser cannot see (sensor
    # bias, a target bobbing in the wash) inside the cone (planner.py ``_glide``; docs/results.md "Deviations").
    capture_hold_fraction: float = Field(default=0.0, ge=0, lt=1)
    # Creep into the capture sphere: below approach_creep_fraction * eps_p above the docking point the glide
    # descends at approach_creep_mps (down to the hold height), above it the exponential leads into that speed.
    # The latch then closes where the true sphere is first entered, at the highest point a position error the
    # chaser cannot see allows, and slowly enough that the relative velocity is under eps_v (planner.py
    # ``_creep_heights``; docs/results.md "Deviations"). 0 = off (the exponential glide).
    approach_creep_mps: float = Field(default=0.0, ge=0)
    approach_creep_fraction: float = Field(default=1.0, ge=0, le=3)
    obstacle_margin: float = Field(default=0.10, ge=0)  # chord between knots + tracking/estimation error, m
    alpha_min: float = Field(default=0.03, ge=0)  # minimum chaser-target signed distance, m
    collision_activation_margin: float = Field(default=0.3, gt=0)  # bounding-sphere gap that adds a row, m
    # SCvx trust region on the inputs, in units of each input's range (tilt limit, thrust range).
    trust_radius_init: float = Field(default=0.5, gt=0)
    trust_radius_min: float = Field(default=0.05, gt=0)
    trust_radius_max: float = Field(default=1.0, gt=0)
    ratio_reject: float = Field(default=0.0)  # accept a step when actual/predicted reduction >= this
    ratio_shrink: float = Field(default=0.25)  # below this the radius shrinks
    ratio_grow: float = Field(default=0.7)  # above this the radius grows
    convergence_tol: float = Field(default=1.0e-3, gt=0)  # predicted reduction / |cost| that ends the SCP
    brake_gain: float = Field(default=1.5, gt=0)  # brake-and-hover velocity gain, 1/s
    # The warm start's "do nothing" candidate holds the attitude and thrust that cancel the estimated disturbance w
    # instead of level hover at g (planner.py ``_initial_guess``): under a 1 m/s^2 gust level hover rolls out to a
    # drift of metres over the horizon, and 4 trust-region steps do not bring the plan's tail back from there.
    warm_start_against_disturbance: bool = False
    # Deviations of the cost from the paper, switchable for the ablation campaign (docs/results.md "Deviations"):
    input_cost_about_hover: bool = True  # R on u - (0, 0, g), not on u (which would pull the thrust below hover)
    velocity_cost_relative: bool = True  # the velocity cost tracks the target's velocity, not zero
    solver_max_iter: int = Field(default=50, ge=1)  # Clarabel interior-point iteration cap
    solver_tol: float = Field(default=1.0e-7, gt=0)  # Clarabel gap/feasibility tolerances


class RelativeTrackConfig(_Strict):
    """``[estimator.relative]``: the target's position relative to the chaser tracked from a docking camera's
    detections (LANDING_TARGET in body FRD) and the two estimates' relative velocity (estimation/relative_track.py).
    Off by default: the chaser plans against the target's own estimate (each vehicle's errors in it)."""

    enabled: bool = False
    sensor_noise_m: float = Field(default=0.003, ge=0)      # the camera's noise per axis, m ...
    sensor_noise_per_m: float = Field(default=0.01, ge=0)   # ... plus this per metre of range
    velocity_noise_mps: float = Field(default=0.03, gt=0)   # the two estimates' relative velocity, per axis
    accel_std: float = Field(default=2.0, gt=0)             # relative acceleration (white), m/s^2 per axis
    gate_sigma: float = Field(default=5.0, gt=0)            # detections beyond this many sigma are rejected
    max_age_s: float = Field(default=0.5, gt=0)             # no detection for this long: the track is lost
    # the target's velocity in the relative-velocity measurement: "reported", as in its newest sample (white noise,
    # no lag), or "filter", the target filter's (smoothed with target_process_accel_std). Precision case, light,
    # seed 1: vertical relative-velocity error 0.070 m/s rms reported, 0.074 filter; both dock 1/10
    target_velocity: Literal["reported", "filter"] = "filter"
    # the estimates' relative velocity is biased (each vehicle's velocity estimate wanders by ~0.01 m/s): the track
    # estimates that bias as a Gauss-Markov state of this std and time constant, observable through the camera's
    # positions; 0 = no bias state (the velocity measurement taken as unbiased)
    velocity_bias_std: float = Field(default=0.0, ge=0)    # m/s per axis
    velocity_bias_tau_s: float = Field(default=30.0, gt=0)
    # the answer of ``state(t)`` includes the velocity measurements newer than the last camera frame (fused on a
    # copy); false: the fused state at the last frame, carried to t at constant velocity. Fresher, but it follows the
    # velocity measurements' noise: realistic, moderate, seeds 1-20, 9 of 60 trials over 2 deg of the cone against
    # 6 without (static, constant velocity, circling), so off
    fuse_newest_velocity: bool = False
    # carry the fused state to the asked time by the measured relative velocity's change since the last measurement
    # fused, not at constant velocity (relative_track.py ``_increment``); ignored with fuse_newest_velocity. The
    # planner's relative velocity in the approach, against truth (realistic, moderate, seeds 1-6, x / y / z rms):
    # static flying target 4.4 / 3.4 / 6.3 -> 2.1 / 2.3 / 4.2 cm/s, circling 3.5 / 3.8 / 7.4 -> 2.6 / 2.9 / 4.9; the
    # position unchanged (0.5-0.8 cm). No docking gain: seeds 1-20, five moderate cases, 2 of 100 trials over 2 deg
    # of the cone either way (the crossings moved: circling flying 4 and 16 without, static 14 in a 7-8 m/s gust and
    # circling 16 with), all docked, no collision; precision 20/20 docked either way. On PX4 (both vehicles, camera,
    # moderate, seeds 1-10 of static, constant-velocity and circling flying targets) it was worse: 30/30 docked but
    # 5 of 30 over 2 deg and one trial with 2 contacts with the target (constant-velocity seed 9), against 2 of 30 and
    # none on main (docs/results.md). So off
    carry_velocity_increments: bool = False


class PlannerDisturbanceConfig(_Strict):
    """``[estimator.planner_disturbance]``: the disturbance the planner holds over its horizon, the chaser filter's
    estimate smoothed with a dead band (estimation/planner_disturbance.py). Off by default (smoothing_s 0)."""

    smoothing_s: float = Field(default=0.0, ge=0, le=5)   # running mean's time constant, s; 0 = the filter's w
    deadband: float = Field(default=0.0, ge=0, le=5)      # departures from the mean beyond this pass, m/s^2


class EstimatorConfig(_Strict):
    chaser_process_cov: Vec3
    position_noise_std: float = Field(gt=0)
    target_model: Literal["cv", "ca", "imm"]  # constant velocity, constant acceleration, IMM of both
    target_process_accel_std: float = Field(gt=0)
    # std of LOCAL_POSITION_NED velocity noise (m/s) for filters given velocity measurements; unset: the number
    # of position_noise_std
    velocity_noise_std: float | None = Field(default=None, gt=0)
    # window of the target's reported velocities whose line fit gives the prediction's velocity and acceleration
    # (a target drifting in the wind accelerates; target_filter.py), s; 0 = off (the filter's own state)
    target_drift_window_s: float = Field(default=0.0, ge=0)
    # time constant with which the prediction's acceleration (the drift fit's or the model's) fades over the
    # horizon, s; 0 = held constant over all of it. A target held by its own flight controller in turbulence and
    # wash accelerates back and forth: 0.5 a t^2 of a 0.5 s fit over 2.5 s put the predicted docking point a
    # metre or more away (target_filter.py ``predict_trajectory``; docs/results.md "Deviations")
    target_accel_decay_s: float = Field(default=0.0, ge=0)
    # window of the target's reported velocities whose heading's line fit gives its turn rate, s; 0 = off. With a
    # significant turn rate the prediction turns at it (a coordinated turn: constant speed and rate) instead of
    # running off along the tangent (target_filter.py ``turn_rate``; measured in configs/realistic.toml)
    target_turn_window_s: float = Field(default=0.0, ge=0, le=10)
    # ... used only when every sample of the window is at least this fast (slower, the heading is the noise's), m/s
    target_turn_min_speed_mps: float = Field(default=0.2, gt=0)
    # ... at most this (faster is not a turn the vehicle can hold), rad/s
    target_turn_max_rate_rad_s: float = Field(default=1.5, gt=0)
    # ... and at least this many standard errors of the heading fit away from zero (else: straight), -
    target_turn_significance: float = Field(default=3.0, ge=0)
    # age of the vehicles' telemetry state when it is sent (estimator output delay, link), s; the chaser's
    # estimate is carried forward by it through the planner's model under the commands in force, and the target's
    # prediction starts this much later (estimation/latency.py). 0 = off (plan from the reported state)
    telemetry_latency_s: float = Field(default=0.0, ge=0, le=0.5)
    # time from a position sample to the first command of the plan made on it acting on the vehicle, s: the wait
    # for the next sample (the companion streams the plan in force before it replans) and the replan itself. The
    # plan starts that much later, from the estimate carried there under the commands in force (the vehicle flies
    # them meanwhile), against the target's prediction there. 0 = off (the plan starts at the sample)
    command_latency_s: float = Field(default=0.0, ge=0, le=0.5)
    # how long before a position sample's stamp the thrust acted that its interval is propagated with in the chaser
    # filter (and the hover-thrust estimate), s: the command's way to the motors beyond planner.tau_t, the
    # estimate's age and half the sample interval (python -m experiments.thrust_delay identifies it). 0 = off (the
    # modelled thrust of the sample's arrival, as the paper's filter)
    filter_thrust_delay_s: float = Field(default=0.0, ge=0, le=0.3)
    # time constant of the online thrust-scale (hover-thrust) estimate, s; 0 = off: thrust commands mapped with
    # the config's max_thrust_per_mass as they are (estimation/hover_thrust.py)
    hover_thrust_tau_s: float = Field(default=0.0, ge=0)
    relative: RelativeTrackConfig = Field(default_factory=RelativeTrackConfig)
    planner_disturbance: PlannerDisturbanceConfig = Field(default_factory=PlannerDisturbanceConfig)


class LinkConfig(_Strict):
    connection: str = Field(min_length=1)
    source_system: int = Field(ge=1, le=255)
    source_component: int = Field(ge=1, le=255)
    target_system: int = Field(ge=1, le=255)
    setpoint_rate_hz: float = Field(ge=2, le=500)
    signing_key: str | None = None


class ZenohConfig(_Strict):
    mode: Literal["peer", "client"]
    listen: list[str] = Field(default_factory=list)
    connect: list[str] = Field(default_factory=list)
    key_prefix: str = Field(min_length=1)
    publish_rate_hz: float = Field(gt=0, le=1000)
    max_sample_age_s: float = Field(gt=0)
    # With a key, state samples are sealed with HMAC-SHA256 and unsealed ones dropped (offboard/sharing/sample_auth.py).
    auth_key: str | None = Field(default=None, min_length=8)
    # The time base of samples shared between vehicles (DESIGN.md "Clocks and rates"): "autopilot" = UTC as the
    # vehicle's autopilot reports it (SYSTEM_TIME + TIMESYNC; GPS time), "host" = this computer's clock (a mocap
    # lab whose computers run NTP). Every sample states it; a receiver drops samples in any other base unless it
    # is listed in accept_time_bases (a chaser on GPS time flying against a host-clock virtual target).
    time_base: Literal["autopilot", "host"] = "autopilot"
    accept_time_bases: list[Literal["autopilot", "host"]] = Field(default_factory=list)
    # A jump of the autopilot's UTC against the boot clock larger than this is a step (GPS time jump): counted,
    # held at the old offset until the new one has lasted utc_step_confirm_s of vehicle time, then adopted.
    utc_step_threshold_s: float = Field(default=0.05, gt=0)
    utc_step_confirm_s: float = Field(default=3.0, ge=0)


class MissionConfig(_Strict):
    approach_lateral_m: float = Field(gt=0)  # standoff reached: lateral offset from the docking axis below this
    approach_speed_mps: float = Field(gt=0)  # ... and relative speed below this
    standoff_dwell_s: float = Field(ge=0)
    resume_dwell_s: float = Field(ge=0)
    replan_period_s: float = Field(gt=0)
    # Send the new plan's first command as soon as the replan is done, not with the next position sample: a real
    # companion's replan takes tens of ms (29-30 ms median here), and waiting for the next sample adds one telemetry
    # period (20 ms) to the time from a sample to the plan made on it acting. Off in paper.toml, whose lockstep
    # reproduction is the paper's (commands there act the instant they are made). Off by default: on the realistic
    # profile it measured no better (configs/realistic.toml [mission]).
    command_after_replan: bool = False
    offboard_request_period_s: float = Field(gt=0)
    capture_text: str = Field(min_length=1)  # STATUSTEXT fragment the vehicle sends when the latch closes
    geofence_min: Vec3 = Field(default_factory=lambda: [-50.0, -50.0, 0.2])  # ENU box the chaser may fly in, m
    geofence_max: Vec3 = Field(default_factory=lambda: [50.0, 50.0, 30.0])
    # the preflight's "at the start pose" (offboard/app/preflight.py SettleWindow): over the last 1 s of samples,
    # the mean position within this distance and the mean velocity (net drift) under this speed, no sample farther
    # than twice this distance (a vehicle that holds position less tightly than PX4 in this world, e.g. PX4 SIH's
    # default quad, needs wider ones)
    preflight_position_tolerance_m: float = Field(default=0.15, gt=0, le=2.0)
    preflight_speed_tolerance_mps: float = Field(default=0.10, gt=0, le=1.0)
    # The target companion's keep-out (offboard/app/target_keepout.py): a shell of obstacle radius + hull extent +
    # this margin that its path setpoints never pull into (off: the paper's target); the push out, m/s per m.
    target_keepout: bool = False
    target_keepout_margin_m: float = Field(default=0.6, ge=0, le=5.0)
    target_keepout_gain_per_s: float = Field(default=5.0, gt=0, le=50.0)


class OffboardConfig(_Strict):
    """Everything a companion process reads. ``sitl`` and ``wind`` are the simulator's and stay opaque."""

    schema_: int = Field(alias="schema", ge=1, le=1)
    name: str
    world: WorldConfig
    scenario: ScenarioConfig
    docking: DockingConfig
    vehicles: VehiclesConfig
    airframe: HullConfig = Field(default_factory=HullConfig)   # the collision hull the planner keeps clear
    planner: PlannerConfig
    estimator: EstimatorConfig
    link: LinkConfig
    zenoh: ZenohConfig
    mission: MissionConfig
    sitl: dict[str, Any] = Field(default_factory=dict)
    wind: dict[str, Any] = Field(default_factory=dict)
    extends: str | None = None


def load_offboard_config(path: str | Path, overrides: dict[str, Any] | None = None) -> OffboardConfig:
    """Load and validate; ``overrides`` is a nested dict merged over the file (used by campaigns)."""
    path = Path(path)
    data = read_config_data(path, overrides, ConfigError)
    try:
        cfg = OffboardConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(describe_validation_error(path, exc)) from None
    if cfg.planner.thrust_min >= cfg.planner.thrust_max:
        raise ConfigError(f"{path}: planner.thrust_min: must be below planner.thrust_max")
    problem = hover_thrust_problem(path, cfg.vehicles, cfg.world.gravity)
    if problem:
        raise ConfigError(problem)
    return cfg
