"""The chaser's companion loop: estimate, plan, command (DESIGN.md "Offboard internals").

Event-driven on the vehicle's LOCAL_POSITION_NED: each sample updates the chaser filter, and the newest one is
answered at once with a SET_ATTITUDE_TARGET from the current plan (so telemetry -> setpoint latency is the
filter update, not the solve); a replan follows when the replan period of vehicle time has passed, and its
plan serves the next samples. The clock is the vehicle clock from telemetry, so the loop runs unchanged at any SITL
speed factor.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np

from offboard.config import OffboardConfig
from offboard.estimation.chaser_filter import ChaserFilter
from offboard.estimation.hover_thrust import ThrustScaleEstimator
from offboard.estimation.latency import advance_state
from offboard.estimation.planner_disturbance import PlannerDisturbance
from offboard.estimation.relative_track import RelativeTrack
from offboard.estimation.target_filter import TargetFilter
from offboard.estimation.thrust_lag import ThrustHistory, ThrustLag
from offboard.link.frames import (ThrustMap, attitude_from_tilt, quat_rotate, thrust_accel_world, thrust_direction,
                                  tilt_from_attitude)
from offboard.app.mission import Mission, MissionInputs, MissionPhase, MissionSettings
from offboard.app.preflight import Preflight, PreflightSettings
from offboard.planning.planner import ChaserEstimate, Phase, Plan, Planner, PlannerInputError, TargetPrediction
from offboard.app.run_log import MISSION_START_EVENT, RunLog
from offboard.app.sim_time_logging import VehicleClock
from offboard.sharing.target_feed import ReceivedTarget, TargetFeed
from offboard.link.session import VehicleSession
from offboard.link.vehicle_link import (Attitude, LinkEvent, LocalPosition, RelativeTarget, StatusText, VehicleLink,
                                        VehicleRestart)

log = logging.getLogger(__name__)

# LOCAL_POSITION_NED and ATTITUDE_QUATERNION at 50 Hz; ATTITUDE off (the same attitude twice per cycle).
STREAMS_HZ = {"LOCAL_POSITION_NED": 50.0, "ATTITUDE_QUATERNION": 50.0, "ATTITUDE": 0.0, "EXTENDED_SYS_STATE": 5.0}

_PLANNER_PHASE = {
    MissionPhase.STANDOFF: Phase.STANDOFF,
    MissionPhase.APPROACH: Phase.APPROACH,
    MissionPhase.ABORT: Phase.HOLD,
}


@dataclass
class LoopCounters:
    """What the loop did; ``dataclasses.asdict`` is its log record."""

    setpoints_sent: int = 0
    setpoints_refused: int = 0
    plans: int = 0
    fallbacks: int = 0
    planner_errors: int = 0


@dataclass
class LoopStats:
    """Per-cycle timing, kept as bounded windows for the periodic report and the closing summary, and the
    loop's counters."""

    latency_s: deque = field(default_factory=lambda: deque(maxlen=20000))
    replan_s: deque = field(default_factory=lambda: deque(maxlen=5000))
    target_age_s: deque = field(default_factory=lambda: deque(maxlen=20000))
    counters: LoopCounters = field(default_factory=LoopCounters)

    def summary(self) -> dict[str, float]:
        """Timing percentiles (ms) and the counters: the keys of ``offboard_summary.json``."""
        def pct(values: deque, q: float) -> float:
            return float(np.percentile(np.asarray(values), q)) if values else math.nan

        return {
            "latency_p50_ms": 1e3 * pct(self.latency_s, 50),
            "latency_p99_ms": 1e3 * pct(self.latency_s, 99),
            "replan_p50_ms": 1e3 * pct(self.replan_s, 50),
            "replan_p95_ms": 1e3 * pct(self.replan_s, 95),
            "target_age_p50_ms": 1e3 * pct(self.target_age_s, 50),
            "target_age_p99_ms": 1e3 * pct(self.target_age_s, 99),
            **asdict(self.counters),
        }


class ChaserCompanion:
    """Owns the chaser's estimators (its own filter, the thrust lag, the target filter), the planner's current
    plan, the mission and the loop's statistics, and its vehicle session (heartbeat, streams, mode requests).

    Talks to the world only through the vehicle link (via the session, and setpoints) and the target feed; never
    opens sockets or Zenoh sessions itself, never reads the wall clock for anything but latency statistics, and
    never steps a simulator."""

    def __init__(
        self,
        cfg: OffboardConfig,
        link: VehicleLink,
        target_feed: TargetFeed,
        planner: Planner,
        run_log: RunLog,
        wall_clock=time.monotonic,
        vehicle_clock: VehicleClock | None = None,
        preflight: Preflight | None = None,
    ) -> None:
        self.cfg = cfg
        self.link = link
        self.session = VehicleSession.for_config(cfg, link, STREAMS_HZ, clock=wall_clock)
        self.target_feed = target_feed
        target_feed.time_base = self.session.time_base  # samples are judged on this vehicle's clock via UTC
        self.planner = planner
        self.run_log = run_log
        self._wall = wall_clock
        self.vehicle_clock = vehicle_clock or VehicleClock()
        chaser = cfg.vehicles.chaser
        self.thrust_map = ThrustMap(chaser.max_thrust_per_mass, chaser.hover_thrust)
        self.chaser_filter = ChaserFilter(cfg.estimator)
        pd = cfg.estimator.planner_disturbance
        self.planner_disturbance = PlannerDisturbance(pd.smoothing_s, pd.deadband)
        self.target_filter = TargetFilter(cfg.estimator)
        m = cfg.mission
        self.mission = Mission(MissionSettings(m.standoff_dwell_s, m.resume_dwell_s))
        self.yaw = math.radians(cfg.scenario.yaw_deg)
        self.stats = LoopStats()
        self.plan: Plan | None = None
        self._last_plan_t = -math.inf
        self._last_position_t: float | None = None
        self._attitude: Attitude | None = None
        self.thrust_lag = ThrustLag(cfg.planner.tau_t, cfg.world.gravity)  # modelled collective thrust
        # ... as it was when it shaped the state a position sample reports (estimator.filter_thrust_delay_s)
        self.thrust_history = ThrustHistory() if cfg.estimator.filter_thrust_delay_s > 0 else None
        tau_h = cfg.estimator.hover_thrust_tau_s
        self.thrust_scale = ThrustScaleEstimator(tau_h) if tau_h > 0 else None   # online hover-thrust estimate
        # the target relative to the chaser from the docking camera (estimation/relative_track.py)
        self.relative = RelativeTrack(cfg.estimator.relative) if cfg.estimator.relative.enabled else None
        self._offset_cache: tuple | None = None
        self._captured = False
        self._released_logged = False
        self.vehicle_time_s: float | None = None
        # From the ground to the start pose on a real PX4; skipped (no frame sent) on a vehicle already airborne.
        self.preflight = preflight or Preflight(link, PreflightSettings.for_vehicle(cfg, "chaser"),
                                                 place=self.session.place)
        self.mission_start_s: float | None = None   # vehicle time the mission first left WAIT_TARGET
        self.capture_seen_s: float | None = None    # vehicle time the capture report arrived

    # ---- one cycle -------------------------------------------------------------------------------------------
    def step(self) -> None:
        """Non-blocking: fold everything that has arrived into the estimate, then answer the newest position
        sample with one setpoint. A backlog (the loop fell behind a fast SITL) costs filter updates, not one
        replan and setpoint per stale sample."""
        newest_rx: float | None = None
        newest: LocalPosition | None = None
        detections: list[RelativeTarget] = []
        for item in self.session.step():
            if isinstance(item, VehicleRestart):
                self._on_vehicle_restart(item.time_boot_s)
            elif isinstance(item, LocalPosition):
                newest = self.preflight.to_world(item)
                self._fuse_position(newest)
                newest_rx = self._wall()
            elif isinstance(item, Attitude):
                self._attitude = item
            elif isinstance(item, RelativeTarget):
                detections.append(item)
            elif isinstance(item, StatusText):
                self.on_status_text(item)
            elif isinstance(item, LinkEvent) and not item.connected:
                self._on_link_lost()
        if not self.preflight.done and self.preflight.update(newest):
            self._restart_estimates()
        for det in detections:   # after this cycle's positions: the estimates they are compared with
            self._fuse_detection(det)
        if newest_rx is not None and self.vehicle_time_s is not None:
            self._act(self.vehicle_time_s, newest_rx)

    def on_status_text(self, item: StatusText) -> None:
        """A STATUSTEXT from the autopilot or the docking latch: the capture report ends the approach."""
        if self.cfg.mission.capture_text.lower() in item.text.lower():
            if not self._captured:
                log.info("vehicle reports capture: %s", item.text)
                self.capture_seen_s = self.vehicle_time_s
            self._captured = True

    def on_detection(self, det: RelativeTarget) -> None:
        """A docking-camera detection from the vehicle's device link (a camera of its own on the vehicle's MAVLink
        network, not the autopilot: PX4 vehicles), fused as the autopilot link's detections are."""
        self._fuse_detection(det)

    def _restart_estimates(self) -> None:
        """The preflight changed the frame or handed over: the estimates start again from the next sample, as at
        boot (the filter was fed while PX4 flew on its own, with no modelled thrust)."""
        self.chaser_filter.reset()
        self.planner_disturbance.reset()
        self.target_filter.reset()
        self.thrust_lag.reset()
        if self.thrust_history is not None:
            self.thrust_history.reset()
        if self.thrust_scale is not None:
            self.thrust_scale.reset()
        self._reset_relative()
        self._last_position_t = None
        self.plan = None

    def _on_link_lost(self) -> None:
        """Nothing from the autopilot (no heartbeat, no telemetry) for the link timeout: nothing more is commanded
        (the vehicle's own failsafe holds it); the mission drops back to CONNECT, so it re-enters through WAIT_TARGET
        and STANDOFF when the link is back."""
        if self.vehicle_time_s is not None:
            self.mission.update(self._mission_inputs(self.vehicle_time_s))
        log.warning("vehicle link lost: no setpoints until it is back (mission %s)", self.mission.phase.value)
        self.plan = None

    def _on_vehicle_restart(self, t: float) -> None:
        """The vehicle clock restarted (SITL or autopilot reboot): every time-stamped belief is void. (The session
        has already forgotten its stream and mode requests.)"""
        log.warning("resetting the chaser estimate, plan and target history")
        self.chaser_filter.reset()
        self.planner_disturbance.reset()
        self.target_filter.reset()
        # The target's samples restart on the new clock too (same publisher epoch, earlier times).
        self.target_feed.validator.reset()
        self.target_feed.latest = None
        self.plan = None
        self._last_plan_t = -math.inf
        self._last_position_t = None  # the next sample starts the estimate again
        self._captured = False
        self._released_logged = False
        self.thrust_lag.reset()
        if self.thrust_history is not None:
            self.thrust_history.reset()
        self._reset_relative()
        self.preflight.reset()
        if self.mission.phase is not MissionPhase.CONNECT:
            self.mission.restart(t, "vehicle clock reset")

    def _fuse_position(self, sample: LocalPosition) -> None:
        t = sample.time_boot_s
        dt = 0.0 if self._last_position_t is None else t - self._last_position_t
        self._last_position_t = t
        self.vehicle_time_s = t
        self.vehicle_clock.time_s = t
        self.thrust_lag.advance(dt)
        a_T = self.thrust_lag.a_T
        if self.thrust_history is not None:
            self.thrust_history.add(t, a_T)
            a_T = self.thrust_history.at(t - self.cfg.estimator.filter_thrust_delay_s)
        accel = self._world_accel(a_T)
        self.chaser_filter.predict(dt, accel)
        self.chaser_filter.update(sample.position_enu, sample.velocity_enu)
        if self.planner_disturbance.enabled and self.chaser_filter.initialised:
            self.planner_disturbance.update(dt, self.chaser_filter.disturbance)
        if (self.relative is not None and self.cfg.estimator.relative.target_velocity == "filter"
                and self.chaser_filter.initialised and self.target_filter.initialised):
            # a measurement of the relative velocity (noise velocity_noise_mps): the target filter's own velocity
            self.relative.add_velocity(t - self.cfg.estimator.telemetry_latency_s,
                                       self.target_filter.state()[1] - self.chaser_filter.velocity)
        if self.thrust_scale is not None and self.plan is not None and self.session.commands_fly:
            # only while our own thrust commands fly the vehicle (not in the autopilot's Hold before OFFBOARD)
            d = (accel + np.array([0.0, 0.0, self.cfg.world.gravity])) / a_T
            self.thrust_scale.update(dt, self.chaser_filter.disturbance, d, a_T)

    def _act(self, t: float, rx_wall: float) -> None:
        target_state = self.target_feed.poll(t)
        if target_state is not None:
            self.target_filter.update(target_state.position, target_state.velocity, target_state.vehicle_time_s)
            self.stats.target_age_s.append(max(0.0, t - target_state.vehicle_time_s))
            self._fuse_reported_velocity(target_state)

        phase = self.mission.update(self._mission_inputs(t))
        if self.mission_start_s is None and phase.flying_plan:
            self.mission_start_s = t
            self.run_log.write("event", t=t, text=MISSION_START_EVENT)
        if phase is MissionPhase.CAPTURED:
            self._on_captured()
            return
        if phase is MissionPhase.HANDOVER:
            self._hand_over()
            return
        if phase is MissionPhase.RELEASED:
            self._on_released()
            return
        if not phase.flying_plan:
            return
        self._ensure_offboard(t)
        if self.plan is not None:
            self._send_setpoint(t, rx_wall)
        if self.plan is None or t - self._last_plan_t >= self.cfg.mission.replan_period_s - 1e-6:
            replanned = self._replan(t, phase)
            if self.plan is not None and (self.stats.counters.setpoints_sent == 0
                                          or (replanned and self.cfg.mission.command_after_replan)):
                self._send_setpoint(t, rx_wall)

    # ---- estimation helpers --------------------------------------------------------------------------------
    def _reset_relative(self) -> None:
        if self.relative is not None:
            self.relative.reset()

    def _fuse_reported_velocity(self, target_state: ReceivedTarget) -> None:
        """The target's reported velocity minus the chaser's estimate, for the relative track, at the sample's
        time: both vehicles' estimates are ``telemetry_latency_s`` old when stamped."""
        rel = self.relative
        if (rel is None or self.cfg.estimator.relative.target_velocity != "reported"
                or not self.chaser_filter.initialised):
            return
        t_s = target_state.vehicle_time_s
        if self._last_position_t is None or abs(t_s - self._last_position_t) > self.cfg.planner.dt:
            return   # the chaser's estimate is not from about the same time
        rel.add_velocity(t_s - self.cfg.estimator.telemetry_latency_s,
                         np.asarray(target_state.velocity) - self.chaser_filter.velocity)

    def _fuse_detection(self, det: RelativeTarget) -> None:
        """A docking-camera detection: body FLU to world with the attitude estimate, into the relative track."""
        if self.relative is None or self._attitude is None:
            return
        r_world = quat_rotate(np.array(self._attitude.quaternion_enu_flu), np.array(det.position_flu))
        self.relative.add_detection(det.time_boot_s, r_world)

    def _target_offset(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """What the chaser adds to the target's own estimate (position, velocity) at vehicle time t to plan against
        the target where its camera sees it: zero without a live relative track."""
        lag = self.cfg.estimator.telemetry_latency_s
        rel = self.relative
        if rel is None or not rel.active(t - lag) or not self.chaser_filter.initialised:
            return np.zeros(3), np.zeros(3)
        key = (t, rel.counters.detections, self.target_filter.counters.updates)
        if self._offset_cache is not None and self._offset_cache[0] == key:
            return self._offset_cache[1]     # the mission's check and the replan of one cycle ask alike
        r, v = rel.state(t - lag)   # the estimates' stamps run the latency behind the state they carry
        p_t, v_t = self.target_filter.predict_trajectory(t, self.cfg.planner.dt, 0)
        offset = (self.chaser_filter.position + r - p_t[0], self.chaser_filter.velocity + v - v_t[0])
        self._offset_cache = (key, offset)
        return offset

    def _tilt(self) -> tuple[float, float]:
        if self._attitude is None:
            return 0.0, 0.0
        return tilt_from_attitude(self._attitude.quaternion_enu_flu)

    def _holding_thrust(self) -> float:
        """Specific thrust of a vehicle that holds its height at its measured tilt (tilt capped at 60 deg)."""
        roll, pitch = self._tilt()
        return self.cfg.world.gravity / max(float(thrust_direction(roll, pitch)[2]), 0.5)

    def _world_accel(self, a_T: float) -> np.ndarray:
        q = attitude_from_tilt(0.0, 0.0, self.yaw) if self._attitude is None else self._attitude.quaternion_enu_flu
        return thrust_accel_world(q, a_T) - np.array([0.0, 0.0, self.cfg.world.gravity])

    def _mission_inputs(self, t: float) -> MissionInputs:
        fresh = self.target_feed.fresh(t) and self.target_filter.initialised
        standoff = False
        if fresh and self.chaser_filter.initialised:
            p_ref, v_ref = self.target_filter.state()
            dp, dv = self._target_offset(t)
            p_ref, v_ref = p_ref + dp, v_ref + dv
            # The planner's own docking geometry (docking point, axis): one definition of "above the target".
            lateral, along = self.planner.geometry(self.chaser_filter.position, p_ref)
            standoff = (
                lateral <= self.cfg.mission.approach_lateral_m
                and along > 0.0
                and float(np.linalg.norm(self.chaser_filter.velocity - v_ref)) <= self.cfg.mission.approach_speed_mps
            )
        return MissionInputs(
            vehicle_time_s=t,
            link_connected=self.link.connected,
            chaser_estimate_ready=self.chaser_filter.initialised and self.preflight.done,
            target_fresh=fresh,
            estimator_healthy=not self.chaser_filter.diverging and not self.target_filter.diverging,
            standoff_reached=standoff,
            captured=self._captured,
            inside_geofence=self._inside_geofence(),
            released=self.session.released is not None,
        )

    def _inside_geofence(self) -> bool:
        if not self.chaser_filter.initialised:
            return True  # nothing known yet; taking over also needs a ready estimate
        p = self.chaser_filter.position
        m = self.cfg.mission
        return bool(np.all(p >= np.asarray(m.geofence_min)) and np.all(p <= np.asarray(m.geofence_max)))

    # ---- planning and commanding ---------------------------------------------------------------------------
    def _target_prediction(self, t: float, phase: MissionPhase, lead: float = 0.0) -> TargetPrediction:
        """The target over the horizon of a plan that starts ``lead`` after the sample at t."""
        n, dt = self.cfg.planner.horizon, self.cfg.planner.dt
        if phase is MissionPhase.ABORT:
            # Target state is not trusted: hold the standoff point over its last estimate, no motion assumed.
            p, _ = self.target_filter.state()
            positions = np.repeat((p + self._target_offset(t)[0])[None, :], n + 1, axis=0)
            return TargetPrediction(t + lead, dt, positions, np.zeros_like(positions))
        # the target's samples are as old as the chaser's (same telemetry): its prediction starts at the present
        lag = self.cfg.estimator.telemetry_latency_s
        positions, velocities = self.target_filter.predict_trajectory(t + lag + lead, dt, n)
        dp, dv = self._target_offset(t)
        return TargetPrediction(t + lead, dt, positions + dp, velocities + dv)

    def _replan(self, t: float, phase: MissionPhase) -> bool:
        """Plan from the estimate at ``t``; False when the planner refused its input (the old plan stays)."""
        roll, pitch = self._tilt()
        estimate = ChaserEstimate(
            p=self.chaser_filter.position,
            v=self.chaser_filter.velocity,
            roll=roll,
            pitch=pitch,
            a_T=self.thrust_lag.a_T,
            w=self.planner_disturbance.value(self.chaser_filter.disturbance),
        )
        lead = self.cfg.estimator.command_latency_s
        estimate = self._delay_compensated(t, estimate, lead)
        start = time.perf_counter()
        try:
            plan = self.planner.plan(estimate, self._target_prediction(t, phase, lead), _PLANNER_PHASE[phase])
        except PlannerInputError as exc:
            # Non-finite estimate: no command from it. The vehicle keeps the last plan or, after
            # COM_OF_LOSS_T without setpoints, its own failsafe.
            self.stats.counters.planner_errors += 1
            log.error("planner refused its input: %s", exc)
            return False
        elapsed = time.perf_counter() - start
        target_p, target_v = self.target_filter.state()
        self.stats.replan_s.append(elapsed)
        self.stats.counters.plans += 1
        if plan.is_fallback:
            self.stats.counters.fallbacks += 1
            log.warning("planner fallback %s (status %s)", plan.fallback.name, plan.status)
        self.plan = plan
        self._last_plan_t = t
        self.run_log.write(
            "plan",
            t=t,
            phase=phase.value,
            status=plan.status,
            fallback=plan.fallback.name,
            iterations=plan.iterations,
            nu=plan.virtual_control_norm,
            cone_slack=plan.cone_slack,
            cone_active=plan.cone_active,
            corridor_blocked=plan.corridor_blocked,
            solve_s=list(plan.solve_times_s),
            replan_s=elapsed,
            p=estimate.p,
            v=estimate.v,
            w=estimate.w,
            roll=roll,
            pitch=pitch,
            a_T=self.thrust_lag.a_T,
            thrust_scale=1.0 if self.thrust_scale is None else self.thrust_scale.scale,
            target_offset=self._target_offset(t)[0],
            target_p=target_p,
            target_v=target_v,
            u0=plan.inputs[0],
            states_p=plan.states[:, :3],
        )
        return True

    def _delay_compensated(self, t: float, estimate: ChaserEstimate, lead: float = 0.0) -> ChaserEstimate:
        """The estimate carried over the telemetry latency (``estimator.telemetry_latency_s``) and on by ``lead``
        past the present (``estimator.command_latency_s``: the new plan's commands act only then) under the current
        plan's commands; unchanged when both are 0, before the first plan, or if the estimate is not finite (the
        planner refuses it)."""
        lag = self.cfg.estimator.telemetry_latency_s
        if (lag <= 0.0 and lead <= 0.0) or self.plan is None:
            return estimate
        try:
            x = estimate.as_state()
        except PlannerInputError:
            return estimate
        x = advance_state(self.planner.model, x, self.plan.command_at, t - lag, lag)
        if lead > 0.0:
            x = advance_state(self.planner.model, x, self.plan.command_at, t, lead, keep_thrust=False)
        return ChaserEstimate(p=x[0:3], v=x[3:6], roll=float(x[6]), pitch=float(x[7]), a_T=float(x[8]), w=x[9:12])

    def _send_setpoint(self, t: float, rx_wall: float) -> None:
        assert self.plan is not None
        roll_cmd, pitch_cmd, a_cmd = self.plan.command_at(t)
        q = attitude_from_tilt(roll_cmd, pitch_cmd, self.yaw)
        # the vehicle makes thrust_scale x what the config says per unit: ask for a_cmd / scale of it
        scale = 1.0 if self.thrust_scale is None else self.thrust_scale.scale
        thrust = self.thrust_map.to_normalised(a_cmd / scale)
        try:
            self.link.send_attitude_target(q, thrust, int(round(t * 1000)))
        except ValueError as exc:
            self.stats.counters.setpoints_refused += 1
            log.error("setpoint refused before sending: %s", exc)
            return
        # The thrust model follows who flies: our command once the vehicle flies our setpoints, else the thrust
        # that holds it level against gravity at its measured tilt (the autopilot's own hold). Modelling commands
        # PX4 does not fly yet made the disturbance estimate swing +-1.3 m/s^2 per replan before OFFBOARD.
        self.thrust_lag.command(a_cmd if self.session.commands_fly else self._holding_thrust())
        self.stats.counters.setpoints_sent += 1
        self.stats.latency_s.append(self._wall() - rx_wall)

    def _ensure_offboard(self, t: float) -> None:
        # Setpoints are streamed before and while asking (PX4 accepts OFFBOARD only with recent setpoints).
        if self.stats.counters.setpoints_sent > 0:
            self.session.request_offboard(t, self.cfg.mission.offboard_request_period_s)

    def _hand_over(self) -> None:
        if self.session.request_hold():
            log.error("chaser left the geofence at %s: handing over to the autopilot (Hold)",
                      self.chaser_filter.position)
            self.run_log.write("event", t=self.vehicle_time_s, text="handover: outside the geofence")

    def _on_released(self) -> None:
        # Someone else flies it now: no setpoint, no mode request (the session refuses OFFBOARD from here on).
        if not self._released_logged:
            self._released_logged = True
            log.error("released: %s; the mission ends here", self.session.released)
            self.run_log.write("event", t=self.vehicle_time_s, text=f"released: {self.session.released}")
        self.plan = None

    def _on_captured(self) -> None:
        # Latched: hand the pair to the vehicle's own position hold.
        if self.session.request_hold():
            self.run_log.write("event", t=self.vehicle_time_s, text="captured")

    # ---- reporting -----------------------------------------------------------------------------------------
    def progress(self) -> dict[str, object]:
        rel = math.nan
        speed = math.nan
        if self.chaser_filter.initialised:
            speed = float(np.linalg.norm(self.chaser_filter.velocity))
            if self.target_filter.initialised:
                p_ref, _ = self.target_filter.state()
                rel = float(np.linalg.norm(self.chaser_filter.position - (p_ref + self.planner.offset)))
        return {
            "phase": self.mission.phase.value,
            "t": self.vehicle_time_s,
            "distance": rel,
            "speed": speed,
            "mode": None if self.link.status is None else self.link.status.mode_name,
            "preflight": self.preflight.phase.value,
            # the approach is holding at the standoff because an obstacle is in the docking corridor
            "corridor_blocked": bool(self.plan is not None and self.plan.corridor_blocked),
            # shared time base and mission-frame origin, or why there is none (no target samples without them)
            "sharing": self.session.sharing_status,
        }
