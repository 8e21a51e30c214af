"""The physics world of the SITL: one MuJoCo model with the vehicles (rotor-driven rigid bodies and kinematic
motion sources), obstacles, ground, air, the capture latch, collisions and the truth log. World ENU, bodies FLU,
SI units.

The World owns no flight controller and never asks which vehicle is which: a rigid body's rotors are set every
step by the :class:`~sitl.physics.bodies.RotorController` attached to it from above (``sitl.flight``), a
kinematic body follows its motion source. Capture is a property of the docking pair (``chaser`` above ``target``),
the one place where the two roles are named.

Seeding: every random stream is derived from ``seed`` with :meth:`World.make_rng` (stream 0 wind, 1 the first
kinematic body's disturbance; other components take their own stream numbers), so one (config, seed) is one run.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from sitl.config import SitlConfig
from sitl.physics.air import RandomWalkWind
from sitl.physics.turbulence import DrydenWind
from sitl.physics.wake import ProximityAero
from sitl.physics.bodies import KinematicBody, RigidBody
from sitl.physics.capture import CaptureMonitor, ContactMonitor
from sitl.physics.model import VEHICLES, Physics, is_rigid, starts_on_ground
from sitl.physics.truth import Collision, EventKind, VehicleTruth, WorldEvent
from sitl.physics.truth_log import TruthLog

__all__ = ["VehicleTruth", "World", "Collision", "WorldEvent", "STREAM_WIND", "STREAM_TARGET"]

log = logging.getLogger(__name__)

STREAM_WIND = 0
STREAM_TARGET = 1   # the first kinematic body; further ones take the next numbers


class World:
    """Owns the MuJoCo model and data, the bodies, the air, capture, contacts and the truth log.

    Must not hold flight-controller state or branch on a vehicle's name: what flies a rigid body is attached to
    it (``world.rigid[name].controller``); what the wire says is not its business.
    """

    def __init__(self, cfg: SitlConfig, seed: int, run_dir: Path | None = None) -> None:
        self.cfg = cfg
        self.seed = int(seed)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self.vehicle_names: tuple[str, ...] = VEHICLES
        self.physics = ph = Physics(cfg)
        self.dt = ph.timestep
        self.time_s = 0.0
        self._steps = 0

        wind_model = DrydenWind if cfg.wind.model == "dryden" else RandomWalkWind
        self.wind = wind_model(cfg.wind, self.dt, self.make_rng(STREAM_WIND))
        self.rigid: dict[str, RigidBody] = {}
        self.kinematic: dict[str, KinematicBody] = {}
        for name in VEHICLES:
            if is_rigid(cfg, name):
                self.rigid[name] = RigidBody(cfg, name, ph)
            else:
                rng = self.make_rng(STREAM_TARGET + len(self.kinematic))
                self.kinematic[name] = KinematicBody(cfg, name, ph, rng)
        self.bodies: dict[str, RigidBody | KinematicBody] = {
            name: self.rigid.get(name) or self.kinematic[name] for name in VEHICLES
        }
        self._rigid = tuple(self.rigid.values())
        self._named_bodies = tuple(self.bodies.items())
        self._kinematic = tuple(self.kinematic.values())
        self._chaser, self._target = self.bodies["chaser"], self.bodies["target"]
        self._capture = CaptureMonitor(cfg, ph)
        self._no_wash_set = False   # True while every body's wash terms are known to be None (skip re-setting)
        aero = ProximityAero(cfg, VEHICLES)
        self.aero: ProximityAero | None = aero if aero.enabled else None
        if self.aero is not None:
            for name, rb in self.rigid.items():
                rb.thrust_factors = self._factors_for(name, rb)
        self._contacts = ContactMonitor(cfg, ph, self.bodies)
        # a vehicle that boots on the ground is landed from the start: no "landed" event for that
        self._landed_reported = {name: starts_on_ground(cfg, name) for name in VEHICLES}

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

    # ------------------------------------------------------------------ the truth log, for the layers above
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
        self._check_name(name)
        truth = self.bodies[name].truth(self.time_s)
        for arr in (truth.position, truth.velocity, truth.acceleration, truth.quaternion, truth.body_rates):
            arr.flags.writeable = False      # shared by every caller until the next step
        self._truth_cache[name] = truth
        return truth

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps; controllers, air, motion sources, capture and contacts run every step."""
        if n > 0:
            self._truth_cache.clear()
        for _ in range(int(n)):
            self._step_once()

    def _read_state(self) -> None:
        ph = self.physics
        qpos, qvel, forces = ph.qpos.tolist(), ph.qvel.tolist(), ph.actuator_force.tolist()
        for body in self._rigid:
            body.read(qpos, qvel, forces)

    def _step_once(self) -> None:
        wind = self.wind
        wind.step()
        wx, wy, wz = wind.wx, wind.wy, wind.wz
        if self.aero is not None:
            self._proximity()
        for kb in self._kinematic:
            kb.step(wx, wy, wz)
        rigid = self._rigid
        for rb in rigid:
            rb.actuate(wx, wy, wz)
        ph = self.physics
        ph.step()
        self._steps += 1
        self.time_s = self._steps * self.dt
        # _read_state, inlined (the 1 kHz loop)
        qpos, qvel, forces = ph.qpos.tolist(), ph.qvel.tolist(), ph.actuator_force.tolist()
        for body in rigid:
            body.read(qpos, qvel, forces)
        self._after_step()
        if self._steps % self._log_every == 0:
            self._sample_truth()

    def _factors_for(self, name: str, body: RigidBody):
        aero = self.aero
        ground_zone = aero.ground_zone(name)

        def factors(thrusts):
            wash = aero.last_wash[name]
            if wash is None and body.p[2] >= ground_zone:
                return None             # what thrust_factors returns there (no wash, above its ground zone)
            return aero.thrust_factors(name, body.p, body.q, thrusts, wash)
        return factors

    def _proximity(self) -> None:
        """Each vehicle's wash on the other (only on the one below; none after capture), before the rotors act."""
        aero = self.aero
        c, tg = self._chaser, self._target
        if self._capture.captured or not aero.wake.enabled:
            if self._no_wash_set:
                return          # nothing changed since the last step: no wash, no push, no extra acceleration
            washes = {"chaser": None, "target": None}
        else:
            # only the lower vehicle can be in the other's wash: interaction() is None for the upper one (its
            # height difference, -dz exactly, is <= 0), so it is not called (both are with a NaN height)
            dz = c.p[2] - tg.p[2]
            on_target = None if dz <= 0.0 else aero.interaction("target", tg.p, tg.q, "chaser", c.p, c.q,
                                                                c.rotor_forces())
            on_chaser = None if dz >= 0.0 else aero.interaction("chaser", c.p, c.q, "target", tg.p, tg.q,
                                                                tg.rotor_forces())
            if on_target is None and on_chaser is None and self._no_wash_set:
                return
            washes = {"target": on_target, "chaser": on_chaser}
        aero.last_wash = washes
        self._no_wash_set = washes["chaser"] is None and washes["target"] is None
        for name, body in self._named_bodies:
            wash = washes[name]
            push = None if wash is None else aero.push(name, wash)
            if isinstance(body, RigidBody):
                body.extra_force = push
            else:
                # a motion source: the thrust its rotors would lose, and the push, become an acceleration
                ax = ay = az = 0.0
                if wash is not None:
                    hover = body.rotor_forces()
                    factors = aero.thrust_factors(name, body.p, body.q, hover, wash) or [1.0] * len(hover)
                    az = -sum(t * (1.0 - f) for t, f in zip(hover, factors)) / body.mass
                if push is not None:
                    ax, ay, az = ax + push[0] / body.mass, ay + push[1] / body.mass, az + push[2] / body.mass
                body.motion.external_accel = (ax, ay, az) if (ax or ay or az) else None

    def _after_step(self) -> None:
        t = self.time_s
        c, tg = self._chaser, self._target
        cap = self._capture
        if not cap.captured and cap.check(t, c.p, c.v, c.q, c.w, tg.p, tg.v, tg.q, tg.w):
            cap.latch(self.physics, c.p, c.q, tg.p, tg.q)
            # STATUSTEXT carries 50 characters; the companion watches for "captured" (mission.capture_text)
            text = f"Docking captured t={t:.3f} dp={cap.last_dp:.3f} dv={cap.last_dv:.3f}"
            self._events.append(WorldEvent(t, EventKind.CAPTURE, text))
            self.truth_log.record_event(t, "capture", text)
            self.truth_log.capture_time_s = t
            log.info(text)
        for col in self._contacts.update(t, cap.captured):
            text = f"Collision {col.geom1}/{col.geom2} t={t:.3f}"
            self._events.append(WorldEvent(t, EventKind.COLLISION, text))
            self.truth_log.record_event(t, "collision", text)
            self.truth_log.record_collision(t, col.geom1, col.geom2, col.vehicle)
            log.info(text)
        log_contacts = self._contacts.contact_log
        while log_contacts:
            ct, g1, g2 = log_contacts.pop(0)
            self.truth_log.record_contact(ct, g1, g2)
        for rb in self._rigid:
            rb.after_step()
        for name, body in self._named_bodies:
            landed = body.landed
            if landed and not self._landed_reported[name]:
                text = f"{name} landed t={t:.3f}"
                self._events.append(WorldEvent(t, EventKind.LANDED, text))
                self.truth_log.record_event(t, "landed", text)
            self._landed_reported[name] = landed

    def _sample_truth(self) -> None:
        ph = self.physics
        bad = ph.instability_count()
        if bad != self._bad_qacc:
            # MuJoCo resets the state when the dynamics blow up; never let that pass silently
            self._bad_qacc = bad
            text = f"Physics unstable: state reset t={self.time_s:.3f}"
            self._events.append(WorldEvent(self.time_s, EventKind.NOTE, text))
            self.truth_log.record_event(self.time_s, "instability", text)
            log.error(text)
        w = self.wind
        c, tg = self._chaser, self._target
        ic, ivc, it, ivt = self._capture.interface_states(c.p, c.v, c.q, c.w, tg.p, tg.v, tg.q, tg.w)
        row: list[float] = [self.time_s, w.wx, w.wy, w.wz]
        for body in self.bodies.values():
            row += [*body.p, *body.v, *body.acceleration, *body.q, *body.w, body.thrust_norm]
        row += [ic[0] - it[0], ic[1] - it[1], ic[2] - it[2], ivc[0] - ivt[0], ivc[1] - ivt[1], ivc[2] - ivt[2]]
        self.truth_log.sample(tuple(row), tuple(body.landed for body in self.bodies.values()))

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
        if name not in self.bodies:
            raise KeyError(f"no vehicle named {name!r} (have {', '.join(self.vehicle_names)})")
