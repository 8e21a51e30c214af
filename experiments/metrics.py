"""Per-trial metrics from SITL truth (never from the companion's own estimates), plus planner figures.

Definitions (all times SITL time; "the manoeuvre" = from the chaser's first OFFBOARD entry to capture, or to the
end of the truth log when it never docked):

- dock time: capture time minus the chaser's first OFFBOARD entry (the paper times the manoeuvre, not the boot).
  A chaser on real PX4 (``autopilot = "px4"``) enters OFFBOARD in its preflight already, and its modes are on PX4's
  own ports, not in the SITL's truth log: its manoeuvre starts at the companion's "mission start" event (the
  first cycle that flies a plan, on the chaser's boot clock, moved to simulation time by its ``boot_offset_s``).
- hold before the latch: how long, up to the capture, the chaser's interface had stayed continuously within
  ``docking.eps_p`` of the target's (truth ``|dock_dp|``). The capture rule is instantaneous, so a chaser that
  flies through the capture ball at a relative speed just under eps_v is captured with a hold of a few samples;
  ``hold_before_capture_s >= 0.5`` separates a held docking point from a fly-through.
- peak cone violation (paper, deg): with a = docking axis (unit; the approach direction) and
  r = p_chaser_interface - p_target_interface (truth ``dock_dp``), the approach angle is
  angle(-a, r); the violation is max(0, approach angle - cone half angle), maxed over the samples where the
  cone is active. The cone is active from the first sample of the manoeuvre whose lateral distance
  |r - (r.a) a| is under ``planner.cone_lateral_threshold`` until capture (latched, as the planner latches it).
  Where the offboard log shows the planner holding its cone off on purpose, the window follows it: it does not
  open while the latest plan reports the docking corridor blocked by an obstacle (the chaser holds the standoff
  beside it, not approaching), and a go-around (a plan without the cone after one with it) restarts it at the
  first such sample after the last release. ``cone_releases`` counts the go-arounds. Without either the window
  is the paper's.
- control energy, both forms, with u = (roll_cmd rad, pitch_cmd rad, a_cmd m/s^2) decoded from the
  SET_ATTITUDE_TARGET frames the SITL received (a_cmd = normalised thrust * max_thrust_per_mass), each held until
  the next (zero-order hold, as the SITL flies them) and integrated over the time the chaser is in OFFBOARD
  during the manoeuvre (None for a chaser on PX4: its setpoints go to PX4, not through the SITL):
  ``energy`` = the paper's E = sum ||u||^2 dt; ``energy_hover_deviation`` = sum ||u - u_hover||^2 dt with
  u_hover = (0, 0, g). The paper's form is dominated by g^2 * duration; the second shows control effort.
- obstacle clearance: min over the manoeuvre and over obstacles of |p_chaser - c| (centre to centre; the
  planner keeps this >= planner.clearance = R_o + r_safe, the paper's 0.5 m line), and the same minus the
  obstacle radius (distance from the chaser's centre to the sphere's surface).
- peak speed: max |v_chaser| over the manoeuvre. Terminal errors: |dock_dp|, |dock_dv| interpolated to the
  capture: the values the SITL's capture check measured at the latching physics step (its capture event), else
  extrapolated to the capture time from the truth samples before it.
"""

from __future__ import annotations

import enum
import dataclasses
import math
import re
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from experiments.run_folder import PlanRecord, RunFolder, Truth
from offboard.config import OffboardConfig
from offboard.app.run_log import MISSION_START_EVENT
from offboard.planning.plan_types import FallbackKind


class Outcome(str, enum.Enum):
    DOCKED = "docked"
    COLLISION = "collision"        # the SITL reported a collision and the pair never docked
    INSTABILITY = "instability"    # MuJoCo reset the state
    LANDED = "landed"              # the chaser ended on the ground
    FAILSAFE = "failsafe"          # the chaser's commander left OFFBOARD by a failsafe
    NO_OFFBOARD = "no_offboard"    # the chaser never entered OFFBOARD
    TIMEOUT = "timeout"            # flew the whole log without capture


@dataclass(frozen=True)
class PlannerMetrics:
    plans: int
    solve_ms_median: float | None   # per SCP iteration (one Clarabel solve each)
    solve_ms_p95: float | None
    solve_ms_max: float | None
    replan_ms_median: float | None  # whole replan (all iterations + setup), wall time
    replan_ms_p95: float | None
    iterations_mean: float | None
    iterations_max: int
    fallbacks: int                  # every plan that was not an adopted SCP solution ...
    no_step_replans: int            # ... of them: every subproblem solved, every step rejected (warm start flown)


@dataclass(frozen=True)
class TrialMetrics:
    docked: bool
    outcome: str                     # an Outcome value
    capture_time_s: float | None
    offboard_start_s: float | None
    dock_time_s: float | None
    cone_active_from_s: float | None
    peak_cone_violation_deg: float
    cone_releases: int               # go-arounds: the planner released its latched cone before capture
    energy: float | None             # paper's E = sum ||u||^2 dt (None: the SITL saw no setpoints, PX4)
    energy_hover_deviation: float | None   # sum ||u - (0, 0, g)||^2 dt
    min_obstacle_distance_m: float | None    # chaser centre to obstacle centre
    min_obstacle_clearance_m: float | None   # ... minus the obstacle radius
    collisions: int
    hold_before_capture_s: float | None   # the chaser's interface continuously within eps_p up to the latch
    peak_speed_mps: float
    nonfinite_samples: int           # truth samples left out because they held NaN/inf
    terminal_dp_m: float | None
    terminal_dv_mps: float | None
    planner: PlannerMetrics | None

    def to_dict(self) -> dict[str, Any]:
        """Flat, JSON/CSV-ready (planner fields prefixed ``planner_``; missing values are None)."""
        out = asdict(self)
        planner = out.pop("planner") or {k: None for k in PlannerMetrics.__dataclass_fields__}
        out.update({f"planner_{k}": v for k, v in planner.items()})
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


# ---- vectorised geometry ------------------------------------------------------------------------------------


def _rotate_rows(q_wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(N, 3): v rotated by each of (N, 4) quaternions w,x,y,z (scipy Rotation); rows whose quaternion is not
    finite or is zero come out NaN instead of raising, as a truth log with a bad sample must not stop the metrics."""
    q = np.asarray(q_wxyz, dtype=float).reshape(-1, 4)
    out = np.full((q.shape[0], 3), np.nan)
    ok = np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.0)
    if ok.any():
        out[ok] = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).apply(v)
    return out


def body_z_enu(q_enu_flu: np.ndarray) -> np.ndarray:
    """(N, 3) body z axis in the world for (N, 4) quaternions w,x,y,z body FLU -> world ENU."""
    return _rotate_rows(q_enu_flu, [0.0, 0.0, 1.0])


def body_z_enu_from_ned_frd(q_ned_frd: np.ndarray) -> np.ndarray:
    """(N, 3) FLU body z axis in ENU for (N, 4) MAVLink quaternions (FRD body -> NED world)."""
    d_ned = _rotate_rows(q_ned_frd, [0.0, 0.0, -1.0])  # z_FLU = -z_FRD
    return np.stack([d_ned[:, 1], d_ned[:, 0], -d_ned[:, 2]], axis=1)


def tilt_from_body_z(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(roll, pitch) of the planner's model from the body z axis (vectorised
    offboard.link.frames.tilt_from_attitude)."""
    pitch = np.arctan2(d[:, 0], np.hypot(d[:, 1], d[:, 2]))
    roll = np.arctan2(-d[:, 1], d[:, 2])
    return roll, pitch


def approach_geometry(dock_dp: np.ndarray, axis) -> tuple[np.ndarray, np.ndarray]:
    """(approach angle rad, lateral distance m) of interface offsets r = dock_dp against the docking axis."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    along = dock_dp @ a
    lateral = np.linalg.norm(dock_dp - along[:, None] * a[None, :], axis=1)
    norm = np.linalg.norm(dock_dp, axis=1)
    cos = np.divide(-along, norm, out=np.ones_like(norm), where=norm > 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0)), lateral


def commanded_inputs(truth: Truth, max_thrust_per_mass: float,
                     vehicle: str = "chaser") -> tuple[np.ndarray, np.ndarray]:
    """(times, (M, 3) u = roll_cmd, pitch_cmd, a_cmd) of the SET_ATTITUDE_TARGET frames the SITL received."""
    times, payload = truth.commands.select(vehicle, "set_attitude_target")
    if len(times) == 0:
        return times, np.zeros((0, 3))
    q = payload[:, :4]
    roll, pitch = tilt_from_body_z(body_z_enu_from_ned_frd(q / np.linalg.norm(q, axis=1, keepdims=True)))
    return times, np.stack([roll, pitch, payload[:, 4] * max_thrust_per_mass], axis=1)


def mode_intervals(truth: Truth, vehicle: str, mode: str, end_s: float) -> list[tuple[float, float]]:
    """[start, stop) intervals during which ``vehicle`` was in ``mode``, clipped at ``end_s``."""
    out: list[tuple[float, float]] = []
    start: float | None = None
    for m in truth.modes:
        if m.vehicle != vehicle:
            continue
        if m.mode == mode and start is None:
            start = m.time_s
        elif m.mode != mode and start is not None:
            out.append((start, m.time_s))
            start = None
    if start is not None:
        out.append((start, end_s))
    return [(a, min(b, end_s)) for a, b in out if a < end_s]


def zoh_integral(times: np.ndarray, values: np.ndarray, intervals: list[tuple[float, float]]) -> float:
    """Integral of a zero-order-held signal (value k holds from times[k] to times[k+1]) over the intervals."""
    if len(times) == 0:
        return 0.0
    total = 0.0
    for a, b in intervals:
        edges = np.clip(np.append(times, b), a, b)
        total += float(np.sum(values * np.diff(edges)))
    return total


# ---- the metrics ----------------------------------------------------------------------------------------------


def _outcome(truth: Truth, offboard_start: float | None) -> Outcome:
    if truth.capture_time_s is not None:
        return Outcome.DOCKED
    if truth.collisions:
        return Outcome.COLLISION
    if truth.events_of("instability"):
        return Outcome.INSTABILITY
    if offboard_start is None:
        return Outcome.NO_OFFBOARD
    if any(e.text.startswith("chaser landed") for e in truth.events_of("landed")):
        return Outcome.LANDED
    if any(e.text.startswith("chaser: failsafe") for e in truth.events):
        return Outcome.FAILSAFE
    return Outcome.TIMEOUT


def mission_start_on_simulation_time(run: RunFolder, boot_offset_s: float) -> float | None:
    """The chaser companion's "mission start" event (its boot clock), on simulation time; None without one."""
    if run.offboard is None:
        return None
    for event in run.offboard.events:
        if event.text == MISSION_START_EVENT and math.isfinite(event.time_s):
            return event.time_s - boot_offset_s
    return None


HOLD_S = 0.5   # a docking point held this long within eps_p before the latch is not a fly-through (issue 13)


def is_held(hold_before_capture_s: float | None) -> bool:
    """Held for HOLD_S, to within two physics steps (the entry is interpolated between 50 Hz truth samples)."""
    return hold_before_capture_s is not None and hold_before_capture_s >= HOLD_S - 0.002


def hold_before(t: np.ndarray, dp: np.ndarray, capture_s: float, eps_p: float) -> float:
    """Length of the last unbroken stay with |dp| <= eps_p that reaches the capture instant; its start is where
    |dp| crossed eps_p between the last sample outside and the first inside (linear), not the first sample inside:
    truth is sampled at 50 Hz, the capture rule at the physics rate."""
    before = np.flatnonzero(t <= capture_s)
    if len(before) == 0:
        return 0.0
    dist = np.linalg.norm(dp[before], axis=1)
    inside = dist <= eps_p
    if not inside[-1]:
        return 0.0
    outside = np.flatnonzero(~inside)
    if len(outside) == 0:
        return float(capture_s - t[before[0]])
    k0, k1 = before[outside[-1]], before[outside[-1] + 1]
    d0, d1 = dist[outside[-1]], dist[outside[-1] + 1]
    entry = t[k0] + (t[k1] - t[k0]) * (d0 - eps_p) / (d0 - d1) if d0 > d1 else t[k1]
    return float(capture_s - entry)


def _pct(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if len(values) else None


def _since_last_clock_reset(plans: tuple[PlanRecord, ...]) -> tuple[PlanRecord, ...]:
    """The plans after the vehicle clock last went back (a restarted SITL: its truth log starts again too)."""
    start = 0
    for i in range(1, len(plans)):
        if plans[i].t < plans[i - 1].t:
            start = i
    return plans[start:]


def _on_simulation_time(plans: tuple[PlanRecord, ...], boot_offset_s: float) -> tuple[PlanRecord, ...]:
    """Plans are stamped with the chaser's own boot clock, which the SITL starts at ``boot_offset_s`` (a vehicle
    that booted before the run); the truth log is on simulation time. Compare them on the truth's clock."""
    if not boot_offset_s:
        return plans
    return tuple(dataclasses.replace(p, t=p.t - boot_offset_s) for p in plans)


def corridor_blocked_mask(plans: tuple[PlanRecord, ...], t: np.ndarray) -> np.ndarray:
    """True at the samples whose latest plan (by plan time) reported the docking corridor blocked."""
    if not plans:
        return np.zeros(t.shape, bool)
    times = np.array([p.t for p in plans], float)
    blocked = np.array([p.corridor_blocked for p in plans], bool)
    k = np.searchsorted(times, t, side="right") - 1
    return np.where(k >= 0, blocked[np.clip(k, 0, None)], False)


def cone_releases(plans: tuple[PlanRecord, ...], until_s: float) -> list[float]:
    """Times (up to ``until_s``) of the plans where the planner's latched cone was released (a go-around)."""
    out: list[float] = []
    prev = False
    for rec in plans:
        if rec.t > until_s:
            break
        if prev and not rec.cone_active:
            out.append(rec.t)
        prev = rec.cone_active
    return out


def planner_metrics(plans: tuple[PlanRecord, ...]) -> PlannerMetrics:
    solve = 1e3 * np.array([s for p in plans for s in p.solve_times_s], dtype=float)
    replan = 1e3 * np.array([p.replan_s for p in plans if math.isfinite(p.replan_s)], dtype=float)
    iters = np.array([p.iterations for p in plans], dtype=float)
    return PlannerMetrics(
        plans=len(plans),
        solve_ms_median=_pct(solve, 50),
        solve_ms_p95=_pct(solve, 95),
        solve_ms_max=float(solve.max()) if len(solve) else None,
        replan_ms_median=_pct(replan, 50),
        replan_ms_p95=_pct(replan, 95),
        iterations_mean=float(iters.mean()) if len(iters) else None,
        iterations_max=int(iters.max()) if len(iters) else 0,
        fallbacks=sum(1 for p in plans if p.fallback != FallbackKind.NONE.name),
        no_step_replans=sum(1 for p in plans if p.fallback == FallbackKind.WARM_START.name),
    )


_CAPTURE_TEXT = re.compile(r"dp=(\d+(?:\.\d+)?)\s+dv=(\d+(?:\.\d+)?)")


def _capture_check_values(truth: Truth) -> tuple[float, float] | None:
    """(|dp|, |dv|) the SITL's capture check itself measured at the physics step it latched (its capture event,
    to the millimetre): exact where the 100 Hz samples straddle the latch."""
    for e in truth.events_of("capture"):
        m = _CAPTURE_TEXT.search(e.text)
        if m:
            return float(m.group(1)), float(m.group(2))
    return None


def _at_capture(t: np.ndarray, values: np.ndarray, capture: float) -> np.ndarray:
    """``values`` at the capture time from samples taken before it only: the weld acts at once, so samples after
    capture describe the latched pair, not the approach (linear extrapolation from the last two samples)."""
    k = int(np.searchsorted(t, capture, side="right")) - 1
    if k < 1 or t[k] == capture:
        return values[max(k, 0)]
    slope = (values[k] - values[k - 1]) / (t[k] - t[k - 1])
    return values[k] + slope * (capture - t[k])


def compute_metrics(run: RunFolder, cfg: OffboardConfig) -> TrialMetrics:
    """Metrics of one trial (see the module docstring for every definition)."""
    truth = run.truth
    t = truth.t
    if len(t) == 0:
        raise ValueError(f"{run.path}: the truth log has no samples")
    offboard_start = truth.first_mode_entry("chaser", "OFFBOARD")
    on_px4 = cfg.vehicles.chaser.autopilot == "px4"
    if on_px4:
        offboard_start = mission_start_on_simulation_time(run, cfg.vehicles.chaser.boot_offset_s)
    capture = truth.capture_time_s
    end = capture if capture is not None else float(t[-1])
    start = offboard_start if offboard_start is not None else float(t[0])
    # A sample with NaN/inf (e.g. around a physics reset) is left out and counted, never propagated.
    finite = np.isfinite(t) & np.all(
        np.isfinite(np.hstack([truth.chaser.pos, truth.chaser.vel, truth.dock_dp, truth.dock_dv])), axis=1)
    window = (t >= start) & (t <= end) & finite
    if not window.any():
        window = (t <= end) & finite
    if not window.any():
        raise ValueError(f"{run.path}: the truth log has no finite samples up to t = {end:.3f} s")

    angle, lateral = approach_geometry(truth.dock_dp, cfg.docking.axis)
    plans = _on_simulation_time(_since_last_clock_reset(run.offboard.plans if run.offboard is not None else ()),
                                cfg.vehicles.chaser.boot_offset_s)
    releases = cone_releases(plans, end)
    opens = window & (lateral < cfg.planner.cone_lateral_threshold) & ~corridor_blocked_mask(plans, t)
    if releases:
        opens &= t >= releases[-1]
    candidates = np.flatnonzero(opens)
    cone_from: float | None = None
    violation = 0.0
    if len(candidates):
        cone_from = float(t[candidates[0]])
        active = window & (t >= cone_from)
        excess = np.degrees(angle[active]) - cfg.docking.cone_half_angle_deg
        violation = float(max(0.0, excess.max()))

    g = cfg.world.gravity
    times, u = commanded_inputs(truth, cfg.vehicles.chaser.max_thrust_per_mass)
    flying = mode_intervals(truth, "chaser", "OFFBOARD", end) if offboard_start is not None else []
    energy = energy_dev = None
    if not on_px4:
        energy = zoh_integral(times, np.sum(u * u, axis=1), flying)
        dev = u - np.array([0.0, 0.0, g])
        energy_dev = zoh_integral(times, np.sum(dev * dev, axis=1), flying)

    min_dist = min_clear = None
    if cfg.world.obstacles:
        p = truth.chaser.pos[window]
        dists = [(np.linalg.norm(p - np.asarray(o.center), axis=1).min(), o.radius) for o in cfg.world.obstacles]
        d, r = min(dists, key=lambda dr: dr[0] - dr[1])
        min_dist = float(min(dd for dd, _ in dists))
        min_clear = float(d - r)

    terminal_dp = terminal_dv = None
    if capture is not None:
        checked = _capture_check_values(truth)
        if checked is not None:
            terminal_dp, terminal_dv = checked
        else:
            terminal_dp = float(np.linalg.norm(_at_capture(t[finite], truth.dock_dp[finite], capture)))
            terminal_dv = float(np.linalg.norm(_at_capture(t[finite], truth.dock_dv[finite], capture)))

    return TrialMetrics(
        docked=capture is not None,
        outcome=_outcome(truth, offboard_start).value,
        capture_time_s=capture,
        offboard_start_s=offboard_start,
        dock_time_s=(capture - offboard_start) if capture is not None and offboard_start is not None else None,
        cone_active_from_s=cone_from,
        peak_cone_violation_deg=violation,
        cone_releases=len(releases),
        energy=energy,
        energy_hover_deviation=energy_dev,
        min_obstacle_distance_m=min_dist,
        min_obstacle_clearance_m=min_clear,
        collisions=len(truth.collisions),
        hold_before_capture_s=(hold_before(t[finite], truth.dock_dp[finite], capture, cfg.docking.eps_p)
                               if capture is not None else None),
        peak_speed_mps=float(np.linalg.norm(truth.chaser.vel[window], axis=1).max()),
        nonfinite_samples=int(np.count_nonzero(~finite)),
        terminal_dp_m=terminal_dp,
        terminal_dv_mps=terminal_dv,
        planner=planner_metrics(run.offboard.plans) if run.offboard is not None else None,
    )
