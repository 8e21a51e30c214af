"""One trial in one process, in lockstep: the same SITL, companion and planner objects as the multi-process
run, wired through in-memory byte pipes that carry real MAVLink frames, and an in-process sample channel that
carries the same Zenoh payloads through the same decoder and validator.

Physics advances exactly one telemetry period between companion cycles, so a seeded trial is repeatable bit for
bit. This is the one place that holds both `sitl` and `offboard` (DESIGN.md, Experiments).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dockconfig.loader import merge
from experiments.blas_threads import limit_blas_threads
from offboard.app.companion import ChaserCompanion
from offboard.config import OffboardConfig, load_offboard_config
from offboard.app.mission import MissionPhase
from offboard.planning.planner import Planner
from offboard.app.run_log import RunLog
from offboard.app.target_companion import TargetCompanion, TargetPublisher
from offboard.app.target_flight import TargetMotionCommander
from offboard.sharing.target_feed import TargetFeed
from offboard.sharing.target_state import TargetStateValidator
from offboard.link.vehicle_link import VehicleLink
from sitl.config import load_sitl_config
from sitl.lockstep import LockstepSitl

log = logging.getLogger(__name__)


class PipeTransport:
    """A stream transport (the interface of offboard.link.transport's TCP/serial ones) over the lockstep SITL's
    in-memory byte pipe: real MAVLink frames, no socket."""

    stream = True

    def __init__(self, pipe) -> None:  # noqa: ANN001 - sitl.wire.transport.PipeClientEnd
        self._pipe = pipe
        self.fixed_peer = None

    def recv(self) -> tuple[bytes, object] | None:
        data = self._pipe.read()
        return (data, "pipe") if data else None

    def send(self, buf: bytes) -> bool:
        self._pipe.write(buf)
        return True

    def close(self) -> None:
        pass


class ComputeTimedPlanner:
    """The planner as a lockstep companion has it: each plan costs ``compute_s`` of vehicle time, during which the
    frames its companion writes are held (``[sitl.wire] lockstep_replan_compute_s``). A real-time companion spends
    its replan after answering the sample that triggered it, so the samples arriving meanwhile are answered late;
    a lockstep companion's clock stops while it computes, so without the hold they would be answered at once."""

    def __init__(self, planner: Planner, hold_for, compute_s: float) -> None:  # noqa: ANN001 - PipeClientEnd.hold_for
        self._planner = planner
        self._hold_for = hold_for
        self.compute_s = compute_s

    def __getattr__(self, name: str) -> Any:
        # everything but plan() is the wrapped planner's (model, geometry, offset, scp)
        return getattr(self._planner, name)

    def plan(self, *args: Any, **kwargs: Any) -> Any:
        plan = self._planner.plan(*args, **kwargs)
        self._hold_for(self.compute_s)
        return plan


class LatestSampleChannel:
    """In-process stand-in for the Zenoh latest-sample subscriber: `put` from the publisher, `take` newest."""

    def __init__(self, clock) -> None:  # noqa: ANN001
        self._clock = clock
        self._latest: tuple[bytes, float] | None = None

    def put(self, payload: bytes) -> None:
        self._latest = (payload, self._clock())

    def take(self) -> tuple[bytes, float] | None:
        got, self._latest = self._latest, None
        return got


@dataclass(frozen=True)
class TrialResult:
    seed: int
    docked: bool
    capture_time_s: float | None
    offboard_start_s: float | None
    sim_time_s: float
    wall_time_s: float
    phase: str
    companion: dict[str, Any]
    run_dir: Path | None

    @property
    def dock_time_s(self) -> float | None:
        if self.capture_time_s is None or self.offboard_start_s is None:
            return None
        return self.capture_time_s - self.offboard_start_s

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


class LockstepTrial:
    """Build once, `run()` once. `config` is a TOML path; `overrides` a nested dict merged over it for both sides;
    `sitl_overrides` one merged on top of that for the simulated plant only (the companion does not know it)."""

    def __init__(
        self,
        config: Path,
        seed: int,
        run_dir: Path | None = None,
        overrides: dict[str, Any] | None = None,
        step_s: float = 0.02,
        after_capture_s: float = 0.5,
        startup_limit_s: float = 10.0,
        sitl_overrides: dict[str, Any] | None = None,
    ) -> None:
        limit_blas_threads(1)   # this process's BLAS: one thread (experiments/blas_threads.py says why)
        self.seed = seed
        self.run_dir = run_dir
        self.step_s = step_s
        self.after_capture_s = after_capture_s
        self.startup_limit_s = startup_limit_s  # no OFFBOARD by then: the trial failed to start
        self.cfg: OffboardConfig = load_offboard_config(config, overrides)
        sitl_cfg = load_sitl_config(config, plant_overrides(overrides, sitl_overrides))
        self.sitl = LockstepSitl(sitl_cfg, seed, run_dir=None if run_dir is None else run_dir / "sitl")
        clock = lambda: self.sitl.time_s  # noqa: E731 - every clock in a lockstep trial is simulation time
        cfg = self.cfg

        def vehicle_link(name: str, sysid: int) -> VehicleLink:
            return VehicleLink(
                f"pipe:{name}", cfg.link.source_system, cfg.link.source_component, sysid,
                signing_key=cfg.link.signing_key, wall_clock=clock, transport=PipeTransport(self.sitl.link(name)),
            )

        self.chaser_link = vehicle_link("chaser", cfg.vehicles.chaser.sysid)
        self.target_link = vehicle_link("target", cfg.vehicles.target.sysid)
        self.channel = LatestSampleChannel(clock)
        # A rigid target flies the scenario's motion with its own flight controller, commanded by its companion as
        # against PX4 (in lockstep the chaser starts at its start pose, so the motion starts at once); a kinematic
        # one is moved by the simulator.
        motion = None
        if sitl_cfg.vehicle("target").dynamics == "rigid" and cfg.scenario.target_motion != "stationary":
            motion = TargetMotionCommander.for_config(cfg, self.target_link, ready=lambda: True)
        self.target = TargetCompanion(self.target_link, TargetPublisher(cfg, "target", self.channel.put), clock=clock,
                                      motion=motion, fly_when_found_airborne=motion is not None)
        validator = TargetStateValidator.for_config(cfg, "target")
        feed = TargetFeed(self.channel, validator, cfg.zenoh.max_sample_age_s)
        self.run_log = RunLog(None if run_dir is None else run_dir / "offboard" / "offboard.jsonl")
        planner: Planner | ComputeTimedPlanner = Planner(cfg)
        if self.sitl.wire.lockstep_replan_compute_s > 0.0:
            planner = ComputeTimedPlanner(planner, self.sitl.link("chaser").hold_for,
                                          self.sitl.wire.lockstep_replan_compute_s)
        self.companion = ChaserCompanion(cfg, self.chaser_link, feed, planner, self.run_log, wall_clock=clock)
        self.offboard_start_s: float | None = None
        self.sitl.stack.on_event = self._on_sitl_event

    def _on_sitl_event(self, event: dict[str, Any]) -> None:
        # The same EVENT records dock-sitl prints for orchestrators: the manoeuvre starts at OFFBOARD entry.
        if (
            self.offboard_start_s is None
            and event.get("kind") == "mode"
            and event.get("vehicle") == "chaser"
            and event.get("mode") == "OFFBOARD"
        ):
            self.offboard_start_s = float(event["t"])

    def run(self, duration_s: float | None = None) -> TrialResult:
        limit = duration_s if duration_s is not None else self.cfg.scenario.duration_s
        wall0 = time.perf_counter()
        capture: float | None = None
        try:
            while True:
                t = self.sitl.time_s
                start = self.offboard_start_s
                if (start is None and t > self.startup_limit_s) or (start is not None and t - start > limit):
                    break
                self.sitl.advance(self.step_s)
                self.target.step()
                self.companion.step()
                if capture is None and self.sitl.world.captured:
                    capture = self.sitl.world.capture_time_s
                if capture is not None and self.sitl.time_s - capture >= self.after_capture_s:
                    break
        finally:
            sim_t = self.sitl.time_s
            self.close()
        summary = self.companion.stats.summary()
        summary["aborts"] = self.companion.mission.abort_count
        return TrialResult(
            seed=self.seed,
            docked=capture is not None,
            capture_time_s=capture,
            offboard_start_s=self.offboard_start_s,
            sim_time_s=sim_t,
            wall_time_s=time.perf_counter() - wall0,
            phase=self.companion.mission.phase.value,
            companion=summary,
            run_dir=self.run_dir,
        )

    def close(self) -> None:
        self.chaser_link.close()
        self.target_link.close()
        self.run_log.close()
        self.sitl.close()


def plant_overrides(overrides: dict[str, Any] | None, plant: dict[str, Any] | None) -> dict[str, Any] | None:
    """The simulator's overrides: the shared ``overrides`` with the plant-only ``plant`` merged on top."""
    if not plant:
        return overrides
    return merge(overrides or {}, plant)


def run_trial(config: Path, seed: int, run_dir: Path | None = None,
              overrides: dict[str, Any] | None = None,
              sitl_overrides: dict[str, Any] | None = None) -> TrialResult:
    return LockstepTrial(config, seed, run_dir, overrides, sitl_overrides=sitl_overrides).run()


__all__ = ["ComputeTimedPlanner", "LatestSampleChannel", "LockstepTrial", "MissionPhase", "TrialResult",
           "plant_overrides", "run_trial"]
