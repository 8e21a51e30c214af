"""Config tables of the realism models (issue 14): turbulence, rotor drag, rotor wake, ground effect, sensor errors.

Kept apart from :mod:`sitl.config` so that file only gains the fields that hold these tables. Every default is
"off" (or today's behaviour), so the paper configs run bit for bit as before; ``configs/realistic.toml`` turns
them on. The models and their sources are in the modules that use them: ``sitl/physics/turbulence.py``,
``sitl/physics/wake.py``, ``sitl/physics/rotor_drag.py``, ``sitl/wire/sensor_errors.py``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from dockconfig.schema import Strict

__all__ = ["AttitudeErrorConfig", "BiasConfig", "DockingCameraConfig", "DrydenConfig", "GroundEffectConfig",
           "SensorsConfig", "TargetHoldConfig", "WakeConfig", "W20_KNOTS"]

# MIL-HDBK-1797 / MIL-F-8785C low-altitude turbulence: wind speed at 20 ft per intensity, knots
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


class DrydenConfig(Strict):
    """``[wind.dryden]`` (used when ``wind.model = "dryden"``): low-altitude Dryden turbulence, mean wind, gusts."""

    intensity: Literal["light", "moderate", "severe"] = "moderate"   # W20 = 15 / 30 / 45 kt
    w20_mps: float | None = Field(default=None, ge=0)   # overrides intensity: wind speed at 20 ft, m/s
    altitude_m: float = Field(default=2.0, gt=0, le=300)   # sets sigma and length scales (clamped to >= 10 ft)
    mean_speed_mps: float = Field(default=0.0, ge=0, le=30)  # mean (horizontal) wind
    mean_from_deg: float = Field(default=270.0, ge=0, le=360)  # meteorological: blowing FROM, clockwise from north
    # Taylor's frozen turbulence turns length scales into time scales with the speed the air passes the vehicle:
    # max(|mean wind|, this) for a hovering vehicle (the handbook's V is the airspeed)
    min_advection_speed_mps: float = Field(default=1.0, gt=0)
    gust_amplitude_mps: float = Field(default=0.0, ge=0, le=30)   # 1-cosine discrete gust peak (MIL-F-8785C)
    gust_duration_s: float = Field(default=1.0, gt=0, le=60)      # rise + fall
    gust_rate_per_min: float = Field(default=0.0, ge=0, le=60)    # Poisson arrivals; 0 = no gusts


class WakeConfig(Strict):
    """``[sitl.wake]``: one vehicle's rotor wake on a vehicle below it (thrust loss + downward push)."""

    enabled: bool = False
    air_density: float = Field(default=1.225, gt=0)                 # kg/m^3 (ISA sea level)
    # T_eff = T (1 - k v_wash / v_h): k calibrated so a rotor fully in the contracted wake (v = 2 v_h) loses 1/3
    thrust_loss_gain: float = Field(default=1.0 / 6.0, ge=0, le=0.5)
    core_length_diameters: float = Field(default=5.8, gt=0, le=20)  # potential core of a rotor jet, slipstream diam.
    spread_rate: float = Field(default=0.113, gt=0, le=1)           # Gaussian 1/e radius growth per metre downstream
    body_drag_coefficient: float = Field(default=1.0, ge=0, le=3)   # central box (flat plate) in the wash
    max_range_m: float = Field(default=4.0, gt=0)                   # farther than this below: no wake computed


class GroundEffectConfig(Strict):
    """``[sitl.ground_effect]``: Cheeseman-Bennett thrust gain near the ground, capped."""

    enabled: bool = False
    max_ratio: float = Field(default=1.3, ge=1, le=2)   # cap on T_IGE / T_OGE (the formula diverges at z = R/4)


class BiasConfig(Strict):
    """Two first-order Gauss-Markov errors per axis, each a stationary std and a correlation time: a slowly
    wandering bias (the aiding sensor's offset: GNSS, vision) and the navigation filter's own error, correlated
    over about a second (what an EKF's output carries instead of white noise: PX4 EKF2's measured against truth,
    ``experiments/estimate_errors.py``)."""

    bias_std: float = Field(default=0.0, ge=0)
    bias_tau_s: float = Field(default=300.0, gt=0)
    filter_error_std: float = Field(default=0.0, ge=0)
    filter_error_tau_s: float = Field(default=1.5, gt=0)


class AttitudeErrorConfig(Strict):
    noise_deg: float = Field(default=0.0, ge=0, le=20)   # white, per message, per axis (body rotation vector)
    bias_deg: float = Field(default=0.0, ge=0, le=20)    # Gauss-Markov stationary std, per axis
    bias_tau_s: float = Field(default=300.0, gt=0)


class SensorsConfig(Strict):
    """``[sitl.sensors]``: errors of the estimator output the emulated vehicle reports (LOCAL_POSITION_NED,
    ATTITUDE, ATTITUDE_QUATERNION). White position/velocity noise stays ``sitl.position_noise_std`` /
    ``sitl.velocity_noise_std``; these add bias drift, attitude errors and latency. All off by default."""

    latency_s: float = Field(default=0.0, ge=0, le=0.5)   # messages carry the state of this long ago
    position: BiasConfig = Field(default_factory=BiasConfig)   # m
    velocity: BiasConfig = Field(default_factory=BiasConfig)   # m/s
    attitude: AttitudeErrorConfig = Field(default_factory=AttitudeErrorConfig)
    # The emulated flight controller flies on the estimate it reports, as PX4 flies on EKF2's: its position loops
    # (Hold, Land, OFFBOARD position) see the position and velocity with their bias and filter error, its attitude
    # loop the attitude with its bias (not the per-message white noise, nor the latency: the controller reads the
    # estimator's current output). Off: the loops fly on truth, and only the telemetry carries the errors.
    flight_controller_on_estimate: bool = False


class DockingCameraConfig(Strict):
    """``[sitl.docking_camera]``: a downward camera on one vehicle that sees a fiducial on the other (a relative
    position sensor, as docking and precision-landing systems carry; sitl/wire/docking_camera.py). Off by default.
    It reports LANDING_TARGET (MAV_FRAME_BODY_FRD) on the carrier's MAVLink links (a PX4 carrier: as its own
    component, MAV_COMP_ID_CAMERA, on the latch link; sitl/docking_camera_device.py)."""

    enabled: bool = False
    carrier: Literal["chaser", "target"] = "chaser"   # the vehicle that carries the camera
    target: Literal["chaser", "target"] = "target"    # the vehicle that carries the fiducial
    rate_hz: float = Field(default=30.0, gt=0, le=200)     # detections per second of simulation
    latency_s: float = Field(default=0.04, ge=0, le=0.5)   # exposure to message: detection pipeline
    fov_half_angle_deg: float = Field(default=50.0, gt=0, lt=90)   # about the carrier's body down axis
    max_range_m: float = Field(default=4.0, gt=0)          # the fiducial is too small to detect beyond this
    min_range_m: float = Field(default=0.05, ge=0)         # closer than this the fiducial overfills the image
    noise_std_m: float = Field(default=0.003, ge=0)        # per axis, white
    noise_per_m: float = Field(default=0.01, ge=0)         # per axis, grows with range (pixel error x range)
    dropout: float = Field(default=0.05, ge=0, lt=1)       # fraction of frames with no detection (blur, glare)

    @model_validator(mode="after")
    def _two_vehicles(self) -> "DockingCameraConfig":
        if self.carrier == self.target:
            raise ValueError(f"target: the camera's carrier and the vehicle it sees are both {self.carrier!r}")
        if self.min_range_m >= self.max_range_m:
            raise ValueError("min_range_m: must be below max_range_m")
        return self


class TargetHoldConfig(Strict):
    """``[sitl.target_hold]``: the kinematic target's own position hold. Its deviation from the nominal motion is
    a damped spring (a second-order Ornstein-Uhlenbeck process) driven by the drag drift and the random
    disturbance: it relaxes back to the nominal motion instead of random-walking. omega 0 = no hold (the
    unbounded random walk of the paper reproduction before issue 14). ``configs/paper.toml`` states both."""

    omega_rad_s: float = Field(default=2.0, ge=0, le=20)   # about the bandwidth of the emulated Hold loop
    zeta: float = Field(default=0.7, gt=0, le=5)
