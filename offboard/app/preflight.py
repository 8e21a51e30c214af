"""Preflight by the companion, with the autopilot's own modes: from disarmed on the ground to holding at the
scenario's start pose, then hand over (to the chaser's mission, or the target's hold / motion).

A real PX4 boots disarmed on the ground; the emulated SITL boots the vehicle armed in Hold at its start pose. So at
first contact (a heartbeat and a position sample) the preflight decides: armed = already airborne, nothing to do
(``SKIPPED``: the emulated path is unchanged, not one extra frame is sent); disarmed = fly it up:

1. ``ARMING``: once the local position has streamed for ``healthy_s``, MAV_CMD_COMPONENT_ARM_DISARM every
   ``command_period_s`` until the heartbeat says armed (PX4 refuses until its preflight checks pass);
2. ``TAKING_OFF``: MAV_CMD_NAV_TAKEOFF (PX4 climbs to MIS_TAKEOFF_ALT in AUTO.TAKEOFF, then holds in AUTO.LOITER);
3. ``GOING_TO_START``: SET_POSITION_TARGET_LOCAL_NED position + yaw (PX4's own position controller in OFFBOARD),
   the setpoint ramped from where the vehicle is to the start pose at ``ramp_speed_mps``; OFFBOARD requested while
   it streams;
4. ``HANDED_OVER`` once it has settled at the start pose in OFFBOARD (:class:`SettleWindow`: over the last
   ``settle_s`` of samples, the mean position within ``position_tolerance_m`` of the start, the mean velocity under
   ``speed_tolerance_mps`` and no sample farther than ``max_sample_error_factor`` tolerances): Hold is requested
   (``hold_on_handover``), so the vehicle is where the emulated SITL would have booted it, in the state it would
   have booted it in.

"Settled" is a rule on a window, not on each sample: a position hold in gusts (real PX4 in the realistic world:
0.16 m/s median speed, 0.17-0.31 m position std, seconds at a time 0.2-0.5 m off its setpoint) wanders about it
without ever holding an instantaneous speed bound for long, and a single telemetry sample carries its sensor
noise. The window's means are what the vehicle is doing on average (where it holds, whether it still drifts); the
cap on each sample keeps a vehicle still flying through the start pose, or swinging about it, from counting.

Frames: the autopilot's LOCAL_POSITION_NED is relative to where its estimator initialised. For a vehicle found on
the ground that is its ground start (the scenario's x/y, the hull resting on the ground: the convention the SITL
uses when it places a PX4 vehicle), so :meth:`Preflight.to_world` shifts its samples by that origin; a vehicle found
airborne (the emulated SITL) reports the world frame already.
With the session's place (the shared origin through GPS_GLOBAL_ORIGIN, issue 12) the samples are already in the
mission frame and the local origin is the autopilot's own; the ground-start convention is the fallback.
"""

from __future__ import annotations

import enum
import logging
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from dockconfig.hull import hull_primitives
from offboard.config import OffboardConfig
from offboard.link.telemetry import LocalPosition
from offboard.link.vehicle_link import VehicleLink

log = logging.getLogger(__name__)


class PreflightPhase(enum.Enum):
    WAITING = "waiting"                # no heartbeat or no position yet
    SKIPPED = "skipped"                # airborne and armed at first contact: nothing to do
    ARMING = "arming"
    TAKING_OFF = "taking_off"
    GOING_TO_START = "going_to_start"
    HANDED_OVER = "handed_over"

    @property
    def flying(self) -> bool:
        """The preflight is commanding the vehicle (or is about to): nobody else may."""
        return self in (PreflightPhase.ARMING, PreflightPhase.TAKING_OFF, PreflightPhase.GOING_TO_START)


@dataclass(frozen=True)
class SettleStats:
    """What :class:`SettleWindow` saw of its samples against the goal (world ENU)."""

    span_s: float            # newest sample time minus oldest kept
    samples: int
    mean_error_m: float      # |mean position - goal|
    drift_mps: float         # |mean velocity|: the net drift, not the speed of the wander
    max_error_m: float       # the farthest single sample from the goal
    settled: bool

    def describe(self) -> str:
        return (f"mean error {self.mean_error_m:.3f} m, drift {self.drift_mps:.3f} m/s, farthest sample "
                f"{self.max_error_m:.3f} m over {self.span_s:.2f} s ({self.samples} samples)")


@dataclass
class SettleWindow:
    """The preflight's "arrived and settled", on the samples of the last ``window_s`` (vehicle time): the window
    is full (its samples cover ``window_s``, none more than ``max_gap_s`` apart), the MEAN position is within
    ``position_tolerance_m`` of the goal, the MEAN velocity's norm (net drift) is under ``speed_tolerance_mps``, and
    no sample is farther than ``max_sample_error_factor`` x ``position_tolerance_m`` from the goal.

    Means are over the samples as they came (unweighted; the companion's samples are evenly spaced). The oldest kept
    sample is the newest one at or before ``newest - window_s``, so a full window spans at least ``window_s``. A gap
    longer than ``max_gap_s`` or a clock going backwards (a reboot) starts the window again; a repeated time stamp
    is ignored."""

    window_s: float
    position_tolerance_m: float
    speed_tolerance_mps: float
    max_gap_s: float = 0.5
    max_sample_error_factor: float = 2.0
    _samples: deque[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=deque, init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("window_s", "position_tolerance_m", "speed_tolerance_mps", "max_gap_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SettleWindow.{name} must be positive, not {getattr(self, name)}")
        if not self.max_sample_error_factor >= 1:
            raise ValueError(f"SettleWindow.max_sample_error_factor must be at least 1 (a sample may be as far as "
                             f"the mean), not {self.max_sample_error_factor}")

    def reset(self) -> None:
        self._samples.clear()

    def add(self, t: float, position_enu: np.ndarray, velocity_enu: np.ndarray) -> None:
        if self._samples:
            last = self._samples[-1][0]
            if t == last:
                return
            if t < last or t - last > self.max_gap_s:
                self._samples.clear()
        self._samples.append((float(t), np.array(position_enu, dtype=float), np.array(velocity_enu, dtype=float)))
        start = t - self.window_s
        while len(self._samples) >= 2 and self._samples[1][0] <= start:
            self._samples.popleft()

    def stats(self, goal_enu: np.ndarray) -> SettleStats:
        """The window's means against ``goal_enu`` (an empty window: infinitely far, not settled)."""
        if not self._samples:
            return SettleStats(0.0, 0, math.inf, math.inf, math.inf, False)
        goal = np.asarray(goal_enu, dtype=float)
        p = np.array([s[1] for s in self._samples])
        v = np.array([s[2] for s in self._samples])
        span = self._samples[-1][0] - self._samples[0][0]
        mean_error = float(np.linalg.norm(p.mean(axis=0) - goal))
        drift = float(np.linalg.norm(v.mean(axis=0)))
        max_error = float(np.max(np.linalg.norm(p - goal, axis=1)))
        settled = (span >= self.window_s and mean_error <= self.position_tolerance_m
                   and drift <= self.speed_tolerance_mps
                   and max_error <= self.max_sample_error_factor * self.position_tolerance_m)
        return SettleStats(span, len(self._samples), mean_error, drift, max_error, settled)


@dataclass(frozen=True)
class PreflightSettings:
    """Where to go (world ENU), where the autopilot's local origin is when it boots on the ground, and the
    tolerances of "arrived and settled" (:class:`SettleWindow`: means over ``settle_s``, each sample within
    ``max_sample_error_factor`` x ``position_tolerance_m``, no gap over ``settle_max_gap_s``)."""

    start_enu: tuple[float, float, float]
    ground_origin_enu: tuple[float, float, float]
    yaw_enu: float = 0.0
    position_tolerance_m: float = 0.15
    speed_tolerance_mps: float = 0.10
    settle_s: float = 1.0
    settle_max_gap_s: float = 0.5
    max_sample_error_factor: float = 2.0
    healthy_s: float = 1.0
    command_period_s: float = 1.0
    ramp_speed_mps: float = 0.8
    takeoff_done_altitude_m: float = 0.5   # in the air above the origin and back in Hold: the takeoff is done
    hold_on_handover: bool = True
    report_period_s: float = 10.0          # while it has not settled: the window's numbers in the log this often

    @classmethod
    def for_vehicle(cls, cfg: OffboardConfig, name: str, hold_on_handover: bool = True) -> "PreflightSettings":
        """The scenario's start pose of ``name`` ("chaser" / "target") and its ground start: the start's x/y with
        the hull's lowest point 1 mm above the ground, where the SITL rests a PX4 vehicle at boot."""
        start = cfg.scenario.chaser_start if name == "chaser" else cfg.scenario.target_start
        vehicle = cfg.vehicles.chaser if name == "chaser" else cfg.vehicles.target
        bottom = max(p.size[-1] - p.pos[2] for p in hull_primitives(cfg.airframe, vehicle.arm_length_m))
        x, y, z = (float(v) for v in start)
        return cls(start_enu=(x, y, z), ground_origin_enu=(x, y, bottom + 0.001),
                   yaw_enu=math.radians(cfg.scenario.yaw_deg), hold_on_handover=hold_on_handover,
                   position_tolerance_m=cfg.mission.preflight_position_tolerance_m,
                   speed_tolerance_mps=cfg.mission.preflight_speed_tolerance_mps)


class Preflight:
    """Owns the preflight phase, the decision of the local origin and the ramped setpoint. Sends only through the
    link it is given (arm, takeoff, position targets, mode requests), reads time only from vehicle telemetry, and
    does nothing once ``SKIPPED`` or ``HANDED_OVER`` (until :meth:`reset`)."""

    def __init__(self, link: VehicleLink, settings: PreflightSettings, place=None) -> None:  # noqa: ANN001
        """``place``: the session's ``VehiclePlace``. With it, samples arrive already in the mission frame and the
        autopilot's local origin is known from its GPS_GLOBAL_ORIGIN; without it, the ground-start convention."""
        self.link = link
        self.settings = settings
        self.place = place
        self.phase = PreflightPhase.WAITING
        self._ground_origin = np.zeros(3)   # world position of the local origin, by the ground-start rule
        self._origin_cache: tuple[object, np.ndarray] | None = None
        self.handover_time_s: float | None = None
        self.flew = False               # it flew the vehicle up (False when skipped)
        self._first_position_t: float | None = None
        self._last_command_t = -math.inf
        self._settle = SettleWindow(settings.settle_s, settings.position_tolerance_m, settings.speed_tolerance_mps,
                                    settings.settle_max_gap_s, settings.max_sample_error_factor)
        self._setpoint: np.ndarray | None = None
        self._last_t: float | None = None
        self._last_report_t = -math.inf

    @property
    def done(self) -> bool:
        """The vehicle is at its start pose (or was already): the mission may begin."""
        return self.phase in (PreflightPhase.SKIPPED, PreflightPhase.HANDED_OVER)

    def reset(self) -> None:
        """The autopilot restarted: decide again from its next heartbeat."""
        self.__init__(self.link, self.settings, self.place)

    @property
    def origin_enu(self) -> np.ndarray:
        """Mission-frame position of the autopilot's local origin, now: from its current GPS_GLOBAL_ORIGIN when the
        session knows it (it changes: PX4 first reports the origin at 0 m altitude, then at the real one), else
        from the ground-start rule."""
        if self.place is not None and self.place.valid:
            if self._origin_cache is None or self._origin_cache[0] is not self.place.origin:
                self._origin_cache = (self.place.origin, self.place.to_mission(np.zeros(3), np.zeros(3))[0])
            return self._origin_cache[1]
        return self._ground_origin

    def to_world(self, sample: LocalPosition) -> LocalPosition:
        """A position sample in the world ENU frame (the local origin added; as it is when the session has already
        converted it through the autopilot's GPS_GLOBAL_ORIGIN)."""
        if self.place is not None or not np.any(self.origin_enu):
            return sample
        return LocalPosition(sample.time_boot_s, sample.position_enu + self.origin_enu, sample.velocity_enu)

    def _enter(self, phase: PreflightPhase, t: float, why: str) -> None:
        log.info("preflight %s -> %s at t=%.2f (%s)", self.phase.value, phase.value, t, why)
        self.phase = phase
        self._last_command_t = -math.inf
        self._settle.reset()

    def _due(self, t: float) -> bool:
        if t - self._last_command_t >= self.settings.command_period_s:
            self._last_command_t = t
            return True
        return False

    def update(self, sample: LocalPosition | None) -> bool:
        """One step on the newest position sample (world frame, from :meth:`to_world`), or None if none arrived.
        Returns True on the step that decided the origin or handed over after flying: the caller's estimates made
        before it are in the wrong frame or from the wrong flight phase and should be restarted."""
        if self.done:
            return False
        status = self.link.status
        if sample is None:
            return False
        t = sample.time_boot_s
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        if self._first_position_t is None:
            self._first_position_t = t
        if self.phase is PreflightPhase.WAITING:
            if status is None:
                return False
            if status.armed:
                self._enter(PreflightPhase.SKIPPED, t, f"armed in {status.mode_name} at first contact")
                return False
            self._ground_origin = np.asarray(self.settings.ground_origin_enu, dtype=float)
            self.flew = True
            self._enter(PreflightPhase.ARMING, t, f"disarmed at first contact; local origin {self.origin_enu}")
            return True
        if status is None:
            return False
        p = np.asarray(sample.position_enu, dtype=float)
        v = np.asarray(sample.velocity_enu, dtype=float)
        altitude = float(p[2] - self.origin_enu[2])
        if self.phase is PreflightPhase.ARMING:
            if status.armed:
                self._enter(PreflightPhase.TAKING_OFF, t, "armed")
            elif t - self._first_position_t >= self.settings.healthy_s and self._due(t):
                self.link.arm()
        if self.phase is PreflightPhase.TAKING_OFF:
            if not status.armed:
                self._enter(PreflightPhase.ARMING, t, "disarmed before the takeoff (PX4's COM_DISARM_PRFLT?)")
            elif status.hold and altitude >= self.settings.takeoff_done_altitude_m:
                self._setpoint = p.copy()
                self._enter(PreflightPhase.GOING_TO_START, t, f"takeoff done at {altitude:.2f} m")
            elif altitude < self.settings.takeoff_done_altitude_m and self._due(t):
                self.link.takeoff()
        if self.phase is PreflightPhase.GOING_TO_START:
            return self._go_to_start(t, dt, p, v, status)
        return False

    def _go_to_start(self, t: float, dt: float, p: np.ndarray, v: np.ndarray, status) -> bool:  # noqa: ANN001
        goal = np.asarray(self.settings.start_enu, dtype=float)
        if self._setpoint is None:
            self._setpoint = p.copy()
        step = goal - self._setpoint
        dist = float(np.linalg.norm(step))
        max_step = self.settings.ramp_speed_mps * dt
        self._setpoint = goal.copy() if dist <= max_step else self._setpoint + step * (max_step / dist)
        try:
            self.link.send_position_target(self._setpoint - self.origin_enu, self.settings.yaw_enu,
                                           int(round(t * 1000)))
        except ValueError as exc:
            log.error("preflight setpoint refused: %s", exc)
            return False
        if not status.offboard:
            self._settle.reset()     # not flown by its setpoints: what it does now is not settling at the start
            if self._due(t):
                self.link.set_offboard()
            return False
        self._settle.add(t, p, v)
        stats = self._settle.stats(goal)
        if not stats.settled:
            if t - self._last_report_t >= self.settings.report_period_s:
                self._last_report_t = t
                log.info("preflight not settled yet at t=%.2f: %s", t, stats.describe())
            return False
        if self.settings.hold_on_handover:
            self.link.set_hold()
        self.handover_time_s = t
        self._enter(PreflightPhase.HANDED_OVER, t, f"settled at the start pose {goal}: {stats.describe()}")
        return True
