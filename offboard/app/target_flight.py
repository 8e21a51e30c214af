"""The target's own flight after its preflight: the scenario's motion flown by its autopilot's position controller.

With the emulated SITL the paper's target is a kinematic agent moved by the simulator. With a real PX4 target the
target's companion commands the same motion (DESIGN.md "a flying vehicle with its own flight controller ... flying
its path"): SET_POSITION_TARGET_LOCAL_NED with position + velocity feed-forward along the nominal path, in
OFFBOARD, on every position sample. The path is the simulator's (``sitl/physics/target_motion.py``), restated here
because offboard/ never imports sitl/: constant velocity from the start pose, or a horizontal circle through the
start heading +x, counter-clockwise for a positive radius.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from offboard.app.preflight import Preflight
from offboard.app.target_keepout import KeepOutShells
from offboard.config import OffboardConfig
from offboard.link.session import VehicleSession
from offboard.link.telemetry import LocalPosition
from offboard.link.vehicle_link import VehicleLink

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TargetPath:
    """A nominal target path in the world ENU frame, from ``start`` at ``t = 0``."""

    kind: str                      # "constant_velocity" | "circle"
    start: tuple[float, float, float]
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 1.0
    speed_mps: float = 0.0

    def nominal(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity at ``t`` seconds after the motion began."""
        p0 = np.asarray(self.start, dtype=float)
        if self.kind == "constant_velocity":
            v = np.asarray(self.velocity, dtype=float)
            return p0 + v * t, v
        if self.kind == "circle":
            r, s = self.radius_m, self.speed_mps
            theta = s * t / r
            centre = p0 + np.array([0.0, r, 0.0])
            p = centre + r * np.array([math.sin(theta), -math.cos(theta), 0.0])
            return p, s * np.array([math.cos(theta), math.sin(theta), 0.0])
        return p0, np.zeros(3)


class TargetMotionCommander:
    """Owns the motion's start time and the OFFBOARD request timing. Waits until ``ready()`` (the chaser is at its
    start), then streams the path on every sample; sends only through the link, reads only vehicle time. With
    ``keepout`` the setpoint stays out of the map's obstacle shells (``keepout_samples`` counts the samples it
    moved)."""

    def __init__(self, link: VehicleLink, path: TargetPath, yaw_enu: float, ready: Callable[[], bool],
                 command_period_s: float = 1.0, keepout: KeepOutShells | None = None) -> None:
        self.link = link
        self.path = path
        self.yaw_enu = yaw_enu
        self.ready = ready
        self.command_period_s = command_period_s
        self.keepout = keepout
        self.keepout_samples = 0
        self.start_time_s: float | None = None
        self._released_logged = False

    @classmethod
    def for_config(cls, cfg: OffboardConfig, link: VehicleLink, ready: Callable[[], bool]) -> "TargetMotionCommander":
        sc = cfg.scenario
        path = TargetPath(sc.target_motion, tuple(float(v) for v in sc.target_start),
                          tuple(float(v) for v in sc.target_velocity), float(sc.target_circle_radius_m),
                          float(sc.target_circle_speed_mps))
        return cls(link, path, math.radians(sc.yaw_deg), ready, keepout=KeepOutShells.for_target(cfg))

    def step(self, sample: LocalPosition, preflight: Preflight, session: VehicleSession) -> None:
        """One command on the newest sample (world frame); the local setpoint is the world one minus the origin.
        OFFBOARD is asked for through the vehicle's session, which stops asking once someone else took the vehicle
        out of it (``VehicleSession.released``); from then on the path is not commanded at all."""
        t = sample.time_boot_s
        if session.released is not None:
            if not self._released_logged:
                self._released_logged = True
                log.error("target released: %s; its path is not commanded any more", session.released)
            return
        if self.start_time_s is None:
            try:
                ready = bool(self.ready())
            except Exception as exc:  # noqa: BLE001 - a broken readiness source only delays the motion
                log.warning("chaser readiness unknown: %s", exc)
                ready = False
            if not ready:
                return
            self.start_time_s = t
            log.info("target motion %s starts at t=%.2f", self.path.kind, t)
        p, v = self.path.nominal(t - self.start_time_s)
        if self.keepout is not None:
            p, v, moved = self.keepout.apply(sample.position_enu, p, v)
            if moved:
                if self.keepout_samples == 0:
                    log.info("target keep-out: setpoint moved off an obstacle at t=%.2f", t)
                self.keepout_samples += 1
        try:
            self.link.send_position_target(p - preflight.origin_enu, self.yaw_enu, int(round(t * 1000)),
                                           velocity_enu=v)
        except ValueError as exc:
            log.error("target setpoint refused: %s", exc)
            return
        session.request_offboard(t, self.command_period_s, arm=False)
