"""Mission phases of the chaser (DESIGN.md): connect -> wait for target -> standoff -> approach -> captured,
with abort -> standoff hold -> resume; handover (outside the geofence) and released (someone else took the
vehicle out of OFFBOARD) end it.

Pure logic over typed inputs and the vehicle clock, so every transition is unit-testable without sockets.
The companion loop feeds it one `MissionInputs` per cycle and acts on the `MissionPhase` it returns.
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass

log = logging.getLogger(__name__)


class MissionPhase(enum.Enum):
    CONNECT = "connect"
    WAIT_TARGET = "wait_target"
    STANDOFF = "standoff"
    APPROACH = "approach"
    CAPTURED = "captured"
    ABORT = "abort"  # retreat to / keep the standoff hold until the target is back
    HANDOVER = "handover"  # left the geofence: control handed back to the autopilot's Hold; final
    RELEASED = "released"  # the vehicle left OFFBOARD without our request (pilot, ground station, failsafe): final

    @property
    def flying_plan(self) -> bool:
        return self in (MissionPhase.STANDOFF, MissionPhase.APPROACH, MissionPhase.ABORT)


@dataclass(frozen=True)
class MissionInputs:
    vehicle_time_s: float
    link_connected: bool
    chaser_estimate_ready: bool
    target_fresh: bool  # a valid target sample within the configured age
    estimator_healthy: bool  # chaser/target filters' innovation gates are not tripping
    standoff_reached: bool  # close to the standoff point and slow (from the estimate)
    captured: bool  # the vehicle reported capture (latch)
    inside_geofence: bool = True  # the chaser estimate is inside the configured box
    released: bool = False  # the vehicle left the OFFBOARD we flew it in, not on our request (VehicleSession)


@dataclass(frozen=True)
class MissionSettings:
    # Standoff must hold this long before the approach starts, so the approach starts from a settled state.
    standoff_dwell_s: float = 0.3
    # Target back and fresh this long before an abort resumes.
    resume_dwell_s: float = 0.5


class Mission:
    """Owns the mission phase, when it began, and the abort count. Decides transitions from ``MissionInputs``
    only: it sends nothing, reads no clock of its own and knows nothing of MAVLink or Zenoh."""

    def __init__(self, settings: MissionSettings | None = None) -> None:
        self.settings = settings or MissionSettings()
        self.phase = MissionPhase.CONNECT
        self.phase_since_s = 0.0
        self.abort_count = 0
        self._condition_since: float | None = None
        self.history: list[tuple[float, MissionPhase, str]] = []

    def _enter(self, phase: MissionPhase, now: float, why: str) -> None:
        if phase is self.phase:
            return
        log.info("mission %s -> %s (%s)", self.phase.value, phase.value, why)
        self.history.append((now, phase, why))
        if phase is MissionPhase.ABORT:
            self.abort_count += 1
        self.phase = phase
        self.phase_since_s = now
        self._condition_since = None

    def restart(self, now: float, why: str) -> None:
        """Back to CONNECT whatever the phase (the vehicle rebooted: even a capture latch is void)."""
        self._enter(MissionPhase.CONNECT, now, why)

    def _held(self, condition: bool, now: float, dwell: float) -> bool:
        """True once `condition` has held continuously for `dwell` seconds of vehicle time."""
        if not condition:
            self._condition_since = None
            return False
        if self._condition_since is None:
            self._condition_since = now
        return now - self._condition_since >= dwell

    def update(self, m: MissionInputs) -> MissionPhase:
        now = m.vehicle_time_s
        if self.phase is MissionPhase.RELEASED:
            return self.phase   # whoever took the vehicle flies it, a capture included: nothing more from us
        if m.released and self.phase.flying_plan:
            self._enter(MissionPhase.RELEASED, now, "the vehicle left OFFBOARD without our request")
            return self.phase
        if m.captured and self.phase is not MissionPhase.CAPTURED:
            self._enter(MissionPhase.CAPTURED, now, "capture latched")
            return self.phase
        p = self.phase
        if p in (MissionPhase.CAPTURED, MissionPhase.HANDOVER):
            return p
        if p is MissionPhase.CONNECT:
            if m.link_connected and m.chaser_estimate_ready:
                self._enter(MissionPhase.WAIT_TARGET, now, "vehicle link up, chaser estimate ready")
            return self.phase
        if not m.link_connected:
            self._enter(MissionPhase.CONNECT, now, "vehicle link lost")
            return self.phase
        if p.flying_plan and not m.inside_geofence:
            self._enter(MissionPhase.HANDOVER, now, "outside the geofence: handing over to the autopilot")
            return self.phase
        if p is MissionPhase.WAIT_TARGET:
            # Taking over is refused unless the estimate is healthy, the target fresh and we are inside the fence.
            if m.target_fresh and m.estimator_healthy and m.inside_geofence:
                self._enter(MissionPhase.STANDOFF, now, "target state fresh")
            return self.phase
        if p in (MissionPhase.STANDOFF, MissionPhase.APPROACH):
            if not m.target_fresh:
                self._enter(MissionPhase.ABORT, now, "target state lost or stale")
            elif not m.estimator_healthy:
                self._enter(MissionPhase.ABORT, now, "estimator diverging")
            elif p is MissionPhase.STANDOFF and self._held(m.standoff_reached, now, self.settings.standoff_dwell_s):
                self._enter(MissionPhase.APPROACH, now, "standoff reached")
            return self.phase
        if p is MissionPhase.ABORT:
            if self._held(m.target_fresh and m.estimator_healthy, now, self.settings.resume_dwell_s):
                self._enter(MissionPhase.STANDOFF, now, "target back: resuming")
            return self.phase
        return self.phase
