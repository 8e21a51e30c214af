"""The physics world of the SITL: one MuJoCo model with the chaser (rigid body, 4 rotors, attitude/position
controllers at physics rate), the kinematic target, obstacles, ground, wind, capture latch, collisions and the
truth log. World ENU, bodies FLU, SI units. The wire half (flight-controller modes, MAVLink) drives it only
through the methods below.

Seeding: every random stream is derived from ``seed`` with :meth:`World.make_rng` (stream 0 wind, 1 target
disturbance; other components take their own stream numbers), so one (config, seed) is one run.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sitl.attitude_controller import AttitudeController
from sitl.capture import CaptureMonitor, Collision, ContactMonitor, WorldEvent
from sitl.config import SitlConfig
from sitl.mixer import QuadMixer
from sitl.mjcf import (ROTOR_YAW_SIGN, VEHICLES, Physics, max_rotor_thrust, rotor_positions,
                       vehicle_collision_shapes, vehicle_inertia)
from sitl.position_controller import PositionController
from sitl.target_motion import KinematicTarget, make_target_motion
from sitl.truth_log import TruthLog
from sitl.wind import RandomWalkWind

__all__ = ["VehicleTruth", "World", "Collision", "WorldEvent", "STREAM_WIND", "STREAM_TARGET"]

log = logging.getLogger(__name__)

STREAM_WIND = 0
STREAM_TARGET = 1

# control modes of the physics-side flight controller (the wire half maps PX4 modes onto these)
IDLE, ATTITUDE, RATES, HOLD, LAND = "idle", "attitude", "rates", "hold", "land"


@dataclass(frozen=True)
class VehicleTruth:
    """All world ENU / body FLU, SI units."""

    time_s: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    quaternion: np.ndarray     # (w, x, y, z) rotating body FLU -> world ENU
    body_rates: np.ndarray     # FLU rad/s
    thrust_norm: float         # current collective thrust, normalised 0..1 (1 = max collective thrust)
    landed: bool


def _unit_quaternion(q) -> tuple[float, float, float, float]:
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError("quaternion must be 4 finite numbers (w, x, y, z)")
    n = float(np.linalg.norm(arr))
    if not 0.9 < n < 1.1:
        raise ValueError(f"quaternion must be unit length (norm {n:.4f})")
    w, x, y, z = (float(v) / n for v in arr)
    return (w, x, y, z)


class _ChaserFC:
    """Physics-rate controller state of the one dynamic vehicle."""

    def __init__(self, cfg: SitlConfig) -> None:
        v = cfg.vehicle("chaser")
        inertia = vehicle_inertia(cfg, "chaser")
        dt = cfg.sitl.physics_dt
        self.mass = v.mass_kg
        self.amax = v.max_thrust_per_mass
        self.hover = v.hover_thrust
        self.att = AttitudeController(cfg.sitl.attitude, inertia.diag_inertia, dt)
        self.pos = PositionController(cfg.sitl.position, cfg.world.gravity, v.max_thrust_per_mass, dt)
        self.mixer = QuadMixer(rotor_positions(cfg, "chaser")[:, :2], ROTOR_YAW_SIGN,
                               cfg.sitl.airframe.yaw_torque_per_thrust, max_rotor_thrust(cfg, "chaser"))
        self.yaw = math.radians(cfg.scenario.yaw_deg)
        self.armed = True
        self.mode = HOLD
        self.q_sp: tuple[float, float, float, float] = (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))
        self.thrust_sp = self.hover
        self.rates_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)  # FLU rad/s, in RATES mode
        self.hold_pos = tuple(float(x) for x in cfg.scenario.chaser_start)
        self.landed = False
        self.landed_timer = 0.0


class World:
    def __init__(self, cfg: SitlConfig, seed: int, run_dir: Path | None = None) -> None:
        self.cfg = cfg
        self.seed = int(seed)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.vehicle_names: tuple[str, ...] = VEHICLES
        self.physics = ph = Physics(cfg)
        self.dt = ph.timestep
        self.time_s = 0.0
        self._steps = 0
        self._g = cfg.world.gravity
        self._chaser_body = ph.body_id("chaser")
        self._target_mocap = ph.mocap_index("target")
        self._fc = _ChaserFC(cfg)
        yaw = math.radians(cfg.scenario.yaw_deg)
        self._target_quat = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self._target_amax = cfg.vehicle("target").max_thrust_per_mass
        self._target_mode = HOLD
        self._target_armed = True
        self._target_landed_reported = False

        self.wind = RandomWalkWind(cfg.wind, self.dt, self.make_rng(STREAM_WIND))
        bottom = max(s.size[-1] - s.pos[2] for s in vehicle_collision_shapes(cfg, "target"))
        self.target = KinematicTarget(cfg, make_target_motion(cfg), self.make_rng(STREAM_TARGET), bottom)
        self._capture = CaptureMonitor(cfg, ph)
        self._contacts = ContactMonitor(cfg, ph)
        self._drag_k = self._fc.mass * cfg.wind.drag_per_mass
        self._landed_speed = cfg.sitl.position.landed_speed
        self._landed_time = cfg.sitl.position.landed_time_s

        # boot airborne at the start pose, armed, in Hold, rotors already carrying the weight
        hover_rotor = self._fc.mass * self._g / 4.0
        ph.ctrl[:] = hover_rotor
        if ph.act.size:
            ph.act[:] = hover_rotor
        ph.mocap_pos[self._target_mocap] = self.target.position
        ph.mocap_quat[self._target_mocap] = self._target_quat
        ph.forward()
        self._read_state()

        self.truth_log = TruthLog(self.vehicle_names)
        self._log_every = max(1, int(round(1.0 / (cfg.sitl.truth_log_rate_hz * self.dt))))
        self._events: list[WorldEvent] = []
        self._bad_qacc = 0
        self._truth_cache: dict[str, VehicleTruth] = {}
        self._sample_truth()
        self._closed = False

    # ------------------------------------------------------------------ seeding
    def make_rng(self, stream: int) -> np.random.Generator:
        """The independent random stream number ``stream`` of this run (same seed -> same stream)."""
        return np.random.default_rng(np.random.SeedSequence(entropy=self.seed, spawn_key=(int(stream),)))

    # ------------------------------------------------------------------ properties
    @property
    def captured(self) -> bool:
        return self._capture.captured

    @property
    def capture_time_s(self) -> float | None:
        return self._capture.capture_time_s

    @property
    def collisions(self) -> list[Collision]:
        return list(self._contacts.collisions)

    def mode(self, name: str) -> str:
        """The physics-side control mode: "idle" | "attitude" | "rates" | "hold" | "land"."""
        self._check_name(name)
        return self._fc.mode if name == "chaser" else self._target_mode

    def armed(self, name: str) -> bool:
        self._check_name(name)
        return self._fc.armed if name == "chaser" else self._target_armed

    # ------------------------------------------------------------------ commands
    def command_attitude(self, name: str, q_enu_flu: np.ndarray, thrust_norm: float) -> None:
        """Attitude + normalised collective thrust setpoint, held until replaced. Bad values raise ValueError."""
        self._check_name(name)
        q = _unit_quaternion(q_enu_flu)
        fc = self._offboard(name, ATTITUDE, thrust_norm)
        if fc is not None:
            fc.q_sp = q

    def command_rates(self, name: str, rates_flu, thrust_norm: float) -> None:
        """Body-rate (FLU rad/s) + normalised collective thrust setpoint, held until replaced. Bad values raise."""
        self._check_name(name)
        rates = np.asarray(rates_flu, dtype=float).reshape(-1)
        if rates.shape != (3,) or not np.all(np.isfinite(rates)):
            raise ValueError("body rates must be 3 finite numbers (FLU rad/s)")
        fc = self._offboard(name, RATES, thrust_norm)
        if fc is not None:
            fc.rates_sp = (float(rates[0]), float(rates[1]), float(rates[2]))

    def _offboard(self, name: str, mode: str, thrust_norm: float) -> _ChaserFC | None:
        """Enter an offboard control mode with this thrust; the chaser's FC to set its setpoint on, or None."""
        thrust = float(thrust_norm)
        if not math.isfinite(thrust):
            raise ValueError("thrust_norm must be finite")
        if name != "chaser":
            self._target_mode = mode    # the target is kinematic: its FC state only
            return None
        fc = self._fc
        if fc.mode not in (ATTITUDE, RATES):  # attitude <-> rates keeps the rate loop's integrators
            fc.att.reset()
        fc.mode, fc.thrust_sp = mode, min(max(thrust, 0.0), 1.0)
        return fc

    def command_hold(self, name: str, position_enu: np.ndarray | None = None) -> None:
        """Position hold at ``position_enu`` (None = where it is now), start heading kept."""
        self._check_name(name)
        if position_enu is not None:
            pos = np.asarray(position_enu, dtype=float).reshape(-1)
            if pos.shape != (3,) or not np.all(np.isfinite(pos)):
                raise ValueError("hold position must be 3 finite numbers")
        if name != "chaser":
            self._target_mode = HOLD
            return
        fc = self._fc
        fc.hold_pos = tuple(self._p) if position_enu is None else tuple(float(x) for x in pos)
        if fc.mode != HOLD:
            fc.pos.reset()
            fc.mode = HOLD

    def command_land(self, name: str) -> None:
        """Descend at the land speed holding x/y; landed is reported after touchdown, then the thrust is cut."""
        self._check_name(name)
        if name != "chaser":
            self._target_mode = LAND
            self.target.land()
            return
        fc = self._fc
        if fc.mode != LAND:
            fc.hold_pos = tuple(self._p)
            fc.pos.reset()
            fc.mode = LAND

    def disarm(self, name: str) -> None:
        """Motors off (a vehicle disarmed in the air falls)."""
        self._check_name(name)
        if name != "chaser":
            self._target_armed = False
            self._target_mode = IDLE
            self.target.cut_motors()
            return
        self._fc.armed = False
        self._fc.mode = IDLE

    def arm(self, name: str) -> None:
        """Motors armed at idle until a command arrives."""
        self._check_name(name)
        if name != "chaser":
            self._target_armed = True
            return
        self._fc.armed = True

    def record_command(self, name: str, kind: str, payload: tuple[float, ...]) -> None:
        self.truth_log.record_command(self.time_s, name, kind, payload)

    def record_event(self, text: str) -> None:
        self.truth_log.record_event(self.time_s, "note", text)

    def record_mode(self, name: str, mode: str) -> None:
        self.truth_log.record_mode(self.time_s, name, mode)

    def pop_events(self) -> list[WorldEvent]:
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------ truth
    def truth(self, name: str) -> VehicleTruth:
        """Ground-truth state now (cached until the next physics step: telemetry asks several times a chunk)."""
        cached = self._truth_cache.get(name)
        if cached is not None:
            return cached
        truth = self._make_truth(name)
        for arr in (truth.position, truth.velocity, truth.acceleration, truth.quaternion, truth.body_rates):
            arr.flags.writeable = False      # shared by every caller until the next step
        self._truth_cache[name] = truth
        return truth

    def _make_truth(self, name: str) -> VehicleTruth:
        self._check_name(name)
        if name == "chaser":
            fc = self._fc
            thrust = float(self.physics.actuator_force[:4].sum()) / (fc.mass * fc.amax)
            return VehicleTruth(self.time_s, np.array(self._p), np.array(self._v), self.physics.qacc[0:3].copy(),
                                np.array(self._q), np.array(self._w), thrust, fc.landed)
        t = self.target
        a = t.acceleration
        thrust = math.sqrt(a[0] ** 2 + a[1] ** 2 + (a[2] + self._g) ** 2) / self._target_amax
        if not self._target_armed or t.behaviour in ("fall", "landed"):
            thrust = 0.0
        return VehicleTruth(self.time_s, np.array(t.position), np.array(t.velocity), np.array(a),
                            np.array(self._target_quat), np.zeros(3), thrust, t.landed)

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps; controllers, wind, target, capture and contacts run every step."""
        if n > 0:
            self._truth_cache.clear()
        for _ in range(int(n)):
            self._step_once()

    def _read_state(self) -> None:
        qpos = self.physics.qpos.tolist()
        qvel = self.physics.qvel.tolist()
        self._p = qpos[0:3]
        self._q = qpos[3:7]
        self._v = qvel[0:3]
        self._w = qvel[3:6]

    def _step_once(self) -> None:
        ph, fc = self.physics, self._fc
        wind = self.wind
        wind.step()
        wx, wy, wz = wind.wx, wind.wy, wind.wz
        target = self.target
        target.step(wx, wy, wz)
        ph.mocap_pos[self._target_mocap] = target.position

        # chaser flight controller
        p, v = self._p, self._v
        if not fc.armed or fc.mode == IDLE or (fc.mode == LAND and fc.landed):
            ph.ctrl[:] = 0.0
        else:
            on_ground = self._contacts.chaser_on_ground
            if fc.mode == RATES:
                thrust = fc.thrust_sp
                tx, ty, tz = fc.att.update_rates(self._w, fc.rates_sp, integrate=not on_ground)
            else:
                if fc.mode == ATTITUDE:
                    q_sp, thrust = fc.q_sp, fc.thrust_sp
                else:
                    q_sp, thrust = fc.pos.update(p, v, fc.hold_pos, fc.yaw, descend=fc.mode == LAND)
                tx, ty, tz = fc.att.update(self._q, self._w, q_sp, integrate=not on_ground)
            ph.ctrl[:] = fc.mixer.mix(thrust * fc.mass * fc.amax, tx, ty, tz)
        k = self._drag_k
        ph.xfrc_applied[self._chaser_body, 0:3] = (k * (wx - v[0]), k * (wy - v[1]), k * (wz - v[2]))

        ph.step()
        self._steps += 1
        self.time_s = self._steps * self.dt
        self._read_state()
        self._after_step()
        if self._steps % self._log_every == 0:
            self._sample_truth()

    def _after_step(self) -> None:
        fc, t = self._fc, self.time_s
        target = self.target
        cap = self._capture
        if not cap.captured and cap.check(t, self._p, self._v, self._q, self._w, target.position,
                                          target.velocity, self._target_quat):
            cap.latch(self.physics, self._p, self._q, target.position, self._target_quat)
            # STATUSTEXT carries 50 characters; the companion watches for "captured" (mission.capture_text)
            text = f"Docking captured t={t:.3f} dp={cap.last_dp:.3f} dv={cap.last_dv:.3f}"
            self._events.append(WorldEvent(t, "capture", text))
            self.truth_log.record_event(t, "capture", text)
            self.truth_log.capture_time_s = t
            log.info(text)
        new = self._contacts.update(
            t, target.position, cap.captured,
            chaser_ground_ok=fc.mode == LAND or fc.landed,
            target_ground_ok=target.behaviour in ("land", "landed"),
        )
        for col in new:
            text = f"Collision {col.geom1}/{col.geom2} t={t:.3f}"
            self._events.append(WorldEvent(t, "collision", text))
            self.truth_log.record_event(t, "collision", text)
            self.truth_log.record_collision(t, col.geom1, col.geom2, col.vehicle)
            log.info(text)
        log_contacts = self._contacts.contact_log
        while log_contacts:
            ct, g1, g2 = log_contacts.pop(0)
            self.truth_log.record_contact(ct, g1, g2)
        # land detector: touching the ground, slow, not asking for more than hover thrust
        on_ground = self._contacts.chaser_on_ground
        if on_ground and fc.mode in (LAND, IDLE) or on_ground and fc.mode in (ATTITUDE, RATES) and fc.thrust_sp <= fc.hover:
            vx, vy, vz = self._v
            if vx * vx + vy * vy + vz * vz < self._landed_speed ** 2:
                fc.landed_timer += self.dt
            else:
                fc.landed_timer = 0.0
        else:
            fc.landed_timer = 0.0
            if fc.landed and not on_ground:
                fc.landed = False
        if not fc.landed and fc.landed_timer >= self._landed_time:
            fc.landed = True
            self._landed_event("chaser", t)
        if target.landed and not self._target_landed_reported:
            self._target_landed_reported = True
            self._landed_event("target", t)

    def _landed_event(self, name: str, t: float) -> None:
        text = f"{name} landed t={t:.3f}"
        self._events.append(WorldEvent(t, "landed", text))
        self.truth_log.record_event(t, "landed", text)

    def _sample_truth(self) -> None:
        fc, target, ph = self._fc, self.target, self.physics
        bad = ph.instability_count()
        if bad != self._bad_qacc:
            # MuJoCo resets the state when the dynamics blow up; never let that pass silently
            self._bad_qacc = bad
            text = f"Physics unstable: state reset t={self.time_s:.3f}"
            self._events.append(WorldEvent(self.time_s, "note", text))
            self.truth_log.record_event(self.time_s, "instability", text)
            log.error(text)
        w = self.wind
        thrust_c = float(ph.actuator_force[:4].sum()) / (fc.mass * fc.amax)
        ta = target.acceleration
        thrust_t = 0.0 if target.behaviour in ("fall", "landed") else math.sqrt(
            ta[0] ** 2 + ta[1] ** 2 + (ta[2] + self._g) ** 2) / self._target_amax
        ic, ivc, it, ivt = self._capture.interface_states(self._p, self._v, self._q, self._w, target.position,
                                                          target.velocity, self._target_quat)
        row = (self.time_s, w.wx, w.wy, w.wz, *self._p, *self._v, *ph.qacc[0:3].tolist(), *self._q, *self._w,
               thrust_c, *target.position, *target.velocity, *ta, *self._target_quat, 0.0, 0.0, 0.0, thrust_t,
               ic[0] - it[0], ic[1] - it[1], ic[2] - it[2], ivc[0] - ivt[0], ivc[1] - ivt[1], ivc[2] - ivt[2])
        self.truth_log.sample(row, (fc.landed, target.landed))

    # ------------------------------------------------------------------ teardown
    def close(self) -> Path | None:
        """Flush the truth log to ``run_dir/truth.npz`` (when a run folder was given); safe to call twice."""
        if self._closed:
            return None
        self._closed = True
        if self.run_dir is None:
            return None
        path = self.truth_log.write(self.run_dir / "truth.npz")
        log.info("truth log written to %s", path)
        return path

    def _check_name(self, name: str) -> None:
        if name not in self.vehicle_names:
            raise KeyError(f"no vehicle named {name!r} (have {', '.join(self.vehicle_names)})")
