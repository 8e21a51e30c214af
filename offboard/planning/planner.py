"""The planner the companion loop calls: (chaser estimate, target prediction, phase) -> Plan.

Phases and the cone switch (the paper's standoff -> approach structure):
  * STANDOFF and HOLD track the standoff point, ``standoff_height`` above the chaser's docking point along the
    docking axis (``-axis``), cone off. HOLD is the companion's abort state; the planner treats it like STANDOFF.
  * APPROACH starts with the same standoff logic and switches the cone on by itself (the paper's "activated when
    the relative lateral distance falls below a threshold") once the chaser is laterally within
    ``cone_lateral_threshold`` of the docking axis, above the target, and ``cone_activation_margin_deg`` inside
    the cone. Then it follows an exponential glide down the docking axis to the docking point (time constant
    ``approach_time_constant``) with the cone SOC on the last ``cone_knots`` knots. The switch latches
    (hysteresis) until the lateral distance exceeds twice the threshold or the chaser drops below the docking
    point; ``Plan.cone_active`` reports it.
  * The cone never switches on, and a latched one is released (a go-around to the standoff point), while the
    docking corridor is blocked: the segment from a predicted docking point up to its standoff point passes within
    an obstacle's clearance (plus ``corridor_margin``) at any knot of the horizon. Descending there would put the
    cone, the obstacle and the target in conflict, and the soft rows would then trade the cone and the
    chaser-target distance against the obstacle. ``Plan.corridor_blocked`` reports it.
  * A chaser below half the standoff height is first sent around the target (``_detour``): out to a radius where
    the hulls cannot touch, then up beside it; one inside the cone above the docking point climbs straight up.

Warm start: the last good plan shifted to the current time, or a constant hover command if that rolls out to a
lower merit from the current state (see ``_initial_guess``).

Failure handling: a subproblem that is not Solved/AlmostSolved never becomes a command. If no subproblem of a
replan solved, the last good plan shifted to the current time replaces it (while at least half of it remains),
otherwise a brake-and-hover command sequence does; ``Plan.fallback`` says which and ``fallback_count`` counts.
Every command is clipped to the actuator limits and checked finite.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from offboard.config import OffboardConfig
from offboard.planning.model import P as PS, V as VS, W as WS
from offboard.planning.plan_types import ChaserEstimate, FallbackKind, Phase, Plan, PlannerInputError, TargetPrediction
from offboard.planning.scp import ScpProblem, ScpReference, ScpResult

log = logging.getLogger(__name__)

# Beyond these magnitudes the numbers are not a vehicle state but a broken estimator; refusing them keeps the
# solver's arithmetic meaningful (positions of 1e6 m would swamp every tolerance).
MAX_ABS_POSITION = 1.0e5
MAX_ABS_RATE = 1.0e3

__all__ = ["Planner", "PlannerInputError", "ChaserEstimate", "TargetPrediction", "Phase", "Plan", "FallbackKind"]


def _frozen(arr: np.ndarray) -> np.ndarray:
    """Plans are shared (the companion holds one, the planner keeps the last good one): make them read-only."""
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


class Planner:
    """Owns the SCP problem (pattern and solver, built once), the last good plan for warm starts and fallbacks,
    the cone latch and the fallback count.

    Pure computation on what it is given (estimate, prediction, phase): no clock, no link, no run log;
    the companion decides when to plan and what to do with the plan."""

    def __init__(self, cfg: OffboardConfig) -> None:
        self.cfg = cfg
        pc = cfg.planner
        self.N = pc.horizon
        self.dt = pc.dt
        self.scp = ScpProblem(cfg)  # builds the SOCP pattern and the Clarabel solver once
        self.model = self.scp.model
        self.fallback_count = 0   # every plan that is not an adopted SCP solution
        self.no_step_count = 0    # of them: replans whose every step was rejected (the warm start flown)
        self.yaw = math.radians(cfg.scenario.yaw_deg)
        self.offset = np.asarray(cfg.docking.target_interface, float) - np.asarray(cfg.docking.chaser_interface, float)
        self.axis = self.scp.axis
        self.cone_rad = math.radians(cfg.docking.cone_half_angle_deg)
        self._cone_latched = False
        self._corridor_blocked = False
        # the distance the docking corridor's axis segment must keep from each obstacle centre
        self._corridor_clearance = self.scp.obstacle_clearance + cfg.planner.corridor_margin
        self._knot_t = self.dt * np.arange(self.N + 1)
        self._decay = np.exp(-self._knot_t / cfg.planner.approach_time_constant)
        self._hold_height = cfg.planner.capture_hold_fraction * cfg.docking.eps_p   # glide's final height, m
        # lateral distance at which the two hulls cannot touch, plus the activation margin of the distance rows
        self._clear_radius = (max(s.bounding_radius + math.hypot(*s.pos[:2]) for s in self.scp.distance.shapes_c)
                              + max(s.bounding_radius + math.hypot(*s.pos[:2]) for s in self.scp.distance.shapes_t)
                              + cfg.planner.collision_activation_margin)
        self._last_good: Plan | None = None
        self._last_plan: Plan | None = None   # the last plan returned, fallbacks included: the one being flown
        self._hover = np.tile(self.scp.u_hover, (self.N, 1))
        self._hover.setflags(write=False)
        self.last_result: ScpResult | None = None

    # ------------------------------------------------------------------ inputs
    def _validate(self, chaser: ChaserEstimate, target: TargetPrediction,
                  phase: Phase) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not isinstance(phase, Phase):
            raise PlannerInputError(f"phase: expected a Phase, got {phase!r}")
        x0 = chaser.as_state()
        pos, vel = target.validated(self.N)
        if abs(target.dt - self.dt) > 1e-9:
            raise PlannerInputError(f"target.dt: prediction step {target.dt} differs from planner.dt {self.dt}")
        if np.max(np.abs(x0[PS])) > MAX_ABS_POSITION or np.max(np.abs(pos)) > MAX_ABS_POSITION:
            raise PlannerInputError(f"position beyond {MAX_ABS_POSITION:g} m: not a plausible estimate")
        if np.max(np.abs(x0[3:])) > MAX_ABS_RATE or np.max(np.abs(vel)) > MAX_ABS_RATE:
            raise PlannerInputError(f"velocity/attitude/thrust/w beyond {MAX_ABS_RATE:g}: not a plausible estimate")
        return x0, pos, vel

    # ------------------------------------------------------------------ references and the cone switch
    def geometry(self, p: np.ndarray, target_pos: np.ndarray) -> tuple[float, float]:
        """(lateral distance from the docking axis, height above the docking point along -axis) of the chaser."""
        e = p - (target_pos + self.offset)
        along = -float(e @ self.axis)
        lat = e + along * self.axis
        lateral = math.sqrt(lat.dot(lat))   # np.linalg.norm's own expression, undispatched
        return lateral, along

    def corridor_blocked(self, pos: np.ndarray) -> int | None:
        """Index of the first obstacle within the docking corridor of any predicted target position (rows of
        ``pos``), else None (always None with ``planner.corridor_check`` off). The corridor of a knot is the
        segment from its docking point up the docking axis to its standoff point; an obstacle blocks it when its
        centre is nearer than its clearance + ``corridor_margin``."""
        obs = self.scp.obstacles
        if obs.shape[0] == 0 or not self.cfg.planner.corridor_check:
            return None
        h = self.cfg.planner.standoff_height
        a = np.asarray(pos, float) + self.offset           # (K, 3) docking points
        seg = -h * self.axis                               # docking point -> standoff point
        rel = obs[None, :, :] - a[:, None, :]              # (K, n_obs, 3)
        s = np.clip(rel @ seg / (h * h), 0.0, 1.0)         # closest point's fraction along each segment
        d = np.linalg.norm(rel - s[..., None] * seg, axis=2)
        hit = np.flatnonzero(np.any(d < self._corridor_clearance[None, :], axis=0))
        return int(hit[0]) if len(hit) else None

    def _note_corridor(self, blocking: int | None) -> bool:
        blocked = blocking is not None
        if blocked != self._corridor_blocked:
            if blocked:
                log.info("docking corridor blocked by obstacle %d: holding the standoff", blocking)
            else:
                log.info("docking corridor clear")
        self._corridor_blocked = blocked
        return blocked

    def _cone_switch(self, x0: np.ndarray, pos: np.ndarray, phase: Phase) -> bool:
        if phase is not Phase.APPROACH:
            self._cone_latched = False
            self._corridor_blocked = False
            return False
        if self._note_corridor(self.corridor_blocked(pos)):
            self._cone_latched = False
            return False
        pc = self.cfg.planner
        lateral, along = self.geometry(x0[PS], pos[0])
        if self._cone_latched:
            if lateral > 2.0 * pc.cone_lateral_threshold or along < -0.05:
                self._cone_latched = False
        else:
            limit = self.cone_rad - math.radians(pc.cone_activation_margin_deg)
            if lateral <= pc.cone_lateral_threshold and along > 0.0 and math.atan2(lateral, along) <= limit:
                self._cone_latched = True
        return self._cone_latched

    def reference(self, x0: np.ndarray, pos: np.ndarray, vel: np.ndarray, phase: Phase,
                  u_prev: np.ndarray | None = None) -> ScpReference:
        dock = pos + self.offset
        cone = self._cone_switch(x0, pos, phase)
        h = self.cfg.planner.standoff_height
        if not self.cfg.planner.velocity_cost_relative:  # the paper's velocity cost: towards zero velocity
            vel = np.zeros_like(vel)
        if cone:
            target_ref, vel_ref = self._glide(x0, pos, vel)
        else:
            target_ref, vel_ref = dock - h * self.axis + self._detour(x0, pos), vel
        return ScpReference(position=target_ref, velocity=vel_ref, target=pos, cone_apex=dock, cone_active=cone,
                            u_prev=u_prev)

    def _command_in_flight(self, t0: float) -> np.ndarray | None:
        """The input the last plan returned commands at t0 (the input-rate cost's u_{-1}); None before the first
        plan, after it has run out, or with no input-rate cost."""
        last = self._last_plan
        if last is None or not self.scp.rate_cost or not 0.0 <= t0 - last.t0 < self.N * self.dt:
            return None
        return np.array(last.command_at(t0))

    def _glide(self, x0: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Final-approach reference: on the docking axis, the height above the docking point decaying as
        exp(-t / approach_time_constant) from the chaser's current height, with the matching velocity.

        Aiming straight at the docking point (terminal cost only) arrives at capture range still descending at
        about the capture speed limit, so any tracking error of the real vehicle turns into contact before
        capture. The exponential glide arrives with a speed proportional to the remaining height instead
        (0.15 m/s at 0.15 m for 1 s): the capture condition is met with margin, and the reference never goes
        below the docking point. Because the law is time-invariant, replanning from the new height continues it.
        """
        T = self.cfg.planner.approach_time_constant
        v_max = self.cfg.planner.approach_max_descent_mps
        _, along = self.geometry(x0[PS], pos[0])
        # The height the glide levels off at (capture_hold_fraction of eps_p; 0: the docking point). A chaser
        # below it (a target bobbing up in the wash) gets a reference that climbs back to it the same way.
        h_f = self._hold_height
        e0 = max(along, 0.0) - h_f
        # Above h_c = v_max T the exponential would descend faster than v_max: descend at v_max down to h_c,
        # then decay. Still time-invariant (replanning from any height continues the same law), and a slow
        # final descent bounds what the vehicle's last setpoint does if the companion dies (COM_OF_LOSS_T).
        t = self._knot_t
        if self.cfg.planner.approach_creep_mps > 0.0 and e0 >= 0.0:
            height, speed = self._creep_heights(h_f + e0)
        else:
            h_c = v_max * T
            t_lin = max(e0 - h_c, 0.0) / v_max
            excess = np.where(t <= t_lin, e0 - v_max * t, min(e0, h_c) * np.exp(-(t - t_lin) / T))  # (N+1,)
            height, speed = h_f + excess, np.minimum(excess / T, v_max)
        dock = pos + self.offset
        ref = dock - height[:, None] * self.axis
        vel_ref = vel + speed[:, None] * self.axis  # descending along +axis
        return ref, vel_ref

    def _creep_heights(self, h0: float) -> tuple[np.ndarray, np.ndarray]:
        """(height, descent speed) at the knots of the creeping glide from height ``h0`` (>= the hold height).

        Time-invariant like the exponential (dh/dt depends on h only): above the creep height h_s the excess
        e = h - h_s obeys de/dt = -(e / T + v_c), so it arrives at h_s with exactly the creep speed v_c (no step
        in the reference speed), then h descends at v_c down to the hold height h_f and stays there.
        """
        pc = self.cfg.planner
        T, v_c = pc.approach_time_constant, pc.approach_creep_mps
        h_f = self._hold_height
        h_s = max(pc.approach_creep_fraction * self.cfg.docking.eps_p, h_f)
        t = self._knot_t
        e0 = max(h0 - h_s, 0.0)
        t1 = T * math.log((e0 + v_c * T) / (v_c * T))  # when the exponential part reaches h_s
        e = (e0 + v_c * T) * np.exp(-np.minimum(t, t1) / T) - v_c * T
        h = np.where(t < t1, h_s + e, np.maximum(min(h0, h_s) - v_c * (t - t1), h_f))
        speed = np.where(t < t1, e / T + v_c, np.where(h > h_f, v_c, 0.0))
        return h, speed

    def _detour(self, x0: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Offset of the standoff reference that makes a chaser below the docking height go around the target.

        The signed-distance rows are linearised at discrete knots: a chaser climbing straight up through the thin
        target hull would satisfy them at every knot and still pass through between two (and a half-space
        linearised below the target points down, away from the goal). So while the chaser is less than half the
        standoff height above the docking point, the reference is moved radially out to ``clear`` from the
        docking axis: at the chaser's own height while it is inside that radius (step aside), at the standoff
        height once outside it (climb beside the target). The chaser-target rows stay on as the backstop.

        A chaser above the docking point and inside the cone (one whose final approach a blocked corridor has just
        released) climbs straight back up the axis instead: nothing of the target is above it, and stepping aside
        from there at full tilt is what left the cone (realistic static seed 3 went 46 deg outside it).
        """
        lateral, along = self.geometry(x0[PS], pos[0])
        h = self.cfg.planner.standoff_height
        if along >= 0.5 * h or (along > 0.0 and math.atan2(lateral, along) <= self.cone_rad):
            return np.zeros(3)
        e = x0[PS] - (pos[0] + self.offset)
        radial = e + along * self.axis
        norm = float(np.linalg.norm(radial))
        if norm < 1e-6:  # straight below: any horizontal direction will do; take one normal to the axis
            radial = np.cross(self.axis, [1.0, 0.0, 0.0])
            if np.linalg.norm(radial) < 1e-6:
                radial = np.cross(self.axis, [0.0, 1.0, 0.0])
            norm = float(np.linalg.norm(radial))
        out = radial / norm * self._clear_radius
        if lateral < self._clear_radius - 0.05:
            return out + (h - along) * self.axis  # replace the standoff height by the chaser's own
        return out

    # ------------------------------------------------------------------ warm start and fallbacks
    def _shifted_last(self, t0: float) -> np.ndarray | None:
        last = self._last_good
        if last is None:
            return None
        k = int(round((t0 - last.t0) / self.dt))
        if k < 0 or k > self.N // 2:
            return None
        tail = last.inputs[k:]
        return np.concatenate([tail, np.repeat(tail[-1:], k, axis=0)]) if k else tail.copy()

    def _initial_guess(self, x0: np.ndarray, t0: float, ref: ScpReference) -> np.ndarray:
        """The shifted last plan or a constant hover command, whichever rolls out to the lower merit.

        The shifted plan is the receding-horizon warm start, but rolled out from a state that differs from its
        prediction (estimation noise, disturbances, a reference that just switched) it can be far worse than
        doing nothing, e.g. dive through the docking point; the SCP, which moves a trust-region step per
        iteration with 4 iterations per replan, then stays in that basin for many replans.
        """
        hover = self._hover
        if self.cfg.planner.warm_start_against_disturbance:
            still = np.array(x0, dtype=float)
            still[VS] = 0.0   # no braking term: the command that holds a vehicle at rest against w
            hover = np.tile(self.brake_command(still), (self.N, 1))
        shifted = self._shifted_last(t0)
        if shifted is None:
            return hover
        if self.scp.initial_guess_merit(x0, hover, ref) < self.scp.initial_guess_merit(x0, shifted, ref):
            return hover
        return shifted

    def brake_command(self, x: np.ndarray) -> np.ndarray:
        """Roll/pitch/thrust that null the velocity against the estimated disturbance, within the limits."""
        pc = self.cfg.planner
        acc = -self.cfg.planner.brake_gain * x[VS] - x[WS] + np.array([0.0, 0.0, self.cfg.world.gravity])
        acc[2] = max(acc[2], pc.thrust_min)
        horiz = math.hypot(acc[0], acc[1])
        max_h = acc[2] * math.tan(math.radians(pc.max_tilt_deg))
        if horiz > max_h:
            acc[:2] *= max_h / horiz
        d = acc / np.linalg.norm(acc)
        u = np.array([math.atan2(-d[1], d[2]), math.asin(float(np.clip(d[0], -1.0, 1.0))), np.linalg.norm(acc)])
        return np.clip(u, self.scp.u_min, self.scp.u_max)

    def _brake_plan_inputs(self, x0: np.ndarray) -> np.ndarray:
        U = np.empty((self.N, 3))
        x = x0.copy()
        for k in range(self.N):  # fallback path only: closed-loop brake along the model rollout
            U[k] = self.brake_command(x)
            x = self.model.step(x, U[k])
        return U

    # ------------------------------------------------------------------ the call
    def plan(self, chaser: ChaserEstimate, target: TargetPrediction, phase: Phase) -> Plan:
        x0, pos, vel = self._validate(chaser, target, phase)
        ref = self.reference(x0, pos, vel, phase, self._command_in_flight(target.t0))
        plan = self._plan(x0, target, phase, ref)
        self._last_plan = plan
        return plan

    def _plan(self, x0: np.ndarray, target: TargetPrediction, phase: Phase, ref: ScpReference) -> Plan:
        u_init = self._initial_guess(x0, target.t0, ref)
        res = self.scp.solve(x0, u_init, ref, self.yaw)
        self.last_result = res
        times = tuple(t.total_s for t in res.timings)
        inputs = np.clip(res.inputs, self.scp.u_min, self.scp.u_max)
        if res.ok and np.isfinite(inputs).all() and np.isfinite(res.states).all():
            # A replan that adopted no step flies its warm start (the shifted plan or hover, the best iterate
            # known) and says so: it is a fallback, not a solution.
            kind = FallbackKind.NONE if res.step_adopted else FallbackKind.WARM_START
            if kind is not FallbackKind.NONE:
                self.fallback_count += 1
                self.no_step_count += 1
            plan = Plan(t0=target.t0, dt=self.dt, inputs=_frozen(inputs), states=_frozen(res.states), phase=phase,
                        status=res.status, iterations=res.iterations,
                        virtual_control_norm=res.virtual_control_norm, cone_slack=res.cone_slack,
                        solve_times_s=times, fallback=kind, cone_active=ref.cone_active,
                        corridor_blocked=self._corridor_blocked)
            self._last_good = plan
            return plan
        return self._fallback(x0, target.t0, phase, res, times, ref.cone_active)

    def _fallback(self, x0: np.ndarray, t0: float, phase: Phase, res: ScpResult, times: tuple[float, ...],
                  cone: bool) -> Plan:
        self.fallback_count += 1
        shifted = self._shifted_last(t0)
        if shifted is not None:
            kind, inputs = FallbackKind.SHIFTED_PREVIOUS, shifted
        else:
            kind, inputs = FallbackKind.BRAKE_HOVER, self._brake_plan_inputs(x0)
        inputs = np.clip(inputs, self.scp.u_min, self.scp.u_max)
        if not np.isfinite(inputs).all():  # cannot happen with finite x0; belt and braces for flight code
            kind, inputs = FallbackKind.BRAKE_HOVER, np.tile(self.scp.u_hover, (self.N, 1))
        log.warning("planner fallback %s: subproblem status %s (fallback #%d)", kind.value, res.status,
                    self.fallback_count)
        return Plan(t0=t0, dt=self.dt, inputs=_frozen(inputs), states=_frozen(self.model.rollout(x0, inputs)),
                    phase=phase, status=res.status, iterations=res.iterations, virtual_control_norm=0.0,
                    cone_slack=0.0, solve_times_s=times, fallback=kind, cone_active=cone,
                    corridor_blocked=self._corridor_blocked)
