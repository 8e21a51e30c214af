"""Composition root of the real-time SITL: World + per-vehicle endpoints on UDP, and the wall-clock loop.

Sim time tracks wall time times the speed factor (PX4_SIM_SPEED_FACTOR): physics runs in chunks of
``chunk_steps``; between chunks the sockets are polled without blocking; when ahead of schedule the loop sleeps
in ``select`` on the sockets (so input is still handled at once), never spinning a core. When the machine cannot
keep up, the loop runs as fast as it can and, if it falls further behind than ``MAX_LAG_S`` of sim time, it
re-anchors its schedule instead of bursting, counts that and logs it.

With PX4 vehicles the physics step itself waits for each PX4's answer (lockstep), so the loop runs as fast as
PX4 answers, paced to the speed factor like any other: PX4's clock is the simulation's, so any factor works.
"""

from __future__ import annotations

import json
import logging
import select
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sitl.runtime_config import SitlWireConfig
from sitl.config import VEHICLE_NAMES
from sitl.docking_latch import DockingLatchLinks
from sitl.physics.world import World
from sitl.stack import LinkSpec, SitlStack
from sitl.wire.transport import UdpTransport

log = logging.getLogger(__name__)

MAX_LAG_S = 0.25


@dataclass(frozen=True)
class ListenInfo:
    vehicle: str
    link: str
    local: tuple[str, int]
    remote: tuple[str, int]


@dataclass(frozen=True)
class RunStats:
    sim_time_s: float
    wall_time_s: float
    chunks: int
    lag_resets: int


def _port(base: int, index: int) -> int:
    return 0 if base == 0 else base + index


def build_udp_links(wire: SitlWireConfig, vehicles: tuple[str, ...] = VEHICLE_NAMES) -> dict[str, list[LinkSpec]]:
    """PX4 SITL's port layout per vehicle instance i, for ``vehicles`` (those with a SITL endpoint; i is the
    index in :data:`VEHICLE_NAMES`). Sockets that did bind are closed if a later one fails."""
    links: dict[str, list[LinkSpec]] = {}
    made: list[UdpTransport] = []
    try:
        for i, name in enumerate(VEHICLE_NAMES):
            if name not in vehicles:
                continue
            specs = []
            t = UdpTransport(
                (wire.bind_address, _port(wire.offboard_bind_base_port, i)),
                (wire.offboard_remote_host, wire.offboard_remote_base_port + i),
            )
            made.append(t)
            specs.append(LinkSpec("offboard", t, dict(wire.offboard_streams_hz), wire.signing_secret))
            if wire.gcs_enabled:
                g = UdpTransport(
                    (wire.bind_address, _port(wire.gcs_bind_base_port, i)),
                    (wire.gcs_remote_host, wire.gcs_remote_port),
                )
                made.append(g)
                specs.append(LinkSpec("gcs", g, dict(wire.gcs_streams_hz)))
            links[name] = specs
    except OSError:
        for t in made:
            t.close()
        raise
    return links


class SitlRuntime:
    """Owns the World, the UDP links and the loop. Construct, ``run(stop)``, ``close()`` (or use ``with``)."""

    def __init__(
        self,
        cfg: Any,
        wire: SitlWireConfig,
        *,
        seed: int,
        speed_factor: float,
        run_dir: Path | None = None,
        latch_remote: tuple[str, int] | None = None,
    ) -> None:
        """``latch_remote``: where the docking latch of PX4 vehicle i reports (port + i; None: nowhere); a PX4
        carrier's docking camera reports there too, as its own component (sitl/docking_camera_device.py)."""

        if not speed_factor > 0:
            raise ValueError(f"speed factor must be > 0 (got {speed_factor})")
        self.cfg = cfg
        self.wire = wire
        self.speed_factor = float(speed_factor)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        self.world = World(cfg, seed, run_dir=self.run_dir)
        # a PX4 vehicle's MAVLink ports are PX4's own: no SITL endpoint, no socket here
        emulated = tuple(n for n in VEHICLE_NAMES if cfg.vehicle(n).autopilot == "emulated")
        try:
            links = build_udp_links(wire, emulated)
        except OSError:
            self.world.close()
            raise
        self.listen: list[ListenInfo] = [
            ListenInfo(name, spec.name, spec.transport.local_address, spec.transport.remote)
            for name, specs in links.items()
            for spec in specs
        ]
        self._transports = [spec.transport for specs in links.values() for spec in specs]
        try:
            self.stack = SitlStack(
                cfg,
                self.world,
                links,
                seed=seed,
                chunk_steps=wire.chunk_steps,
                run_dir=self.run_dir,
                unix_epoch_us=int(time.time() * 1e6),
                pace_factor=self.speed_factor,
            )
            px4 = {n: (cfg.vehicle(n).sysid, i) for i, n in enumerate(VEHICLE_NAMES)
                   if cfg.vehicle(n).autopilot == "px4"}
            if px4 and latch_remote is not None:
                self.stack.attach_devices(DockingLatchLinks.open(px4, latch_remote, wire.bind_address))
        except BaseException:
            if getattr(self, "stack", None) is not None:
                self.stack.close()
            for t in self._transports:
                t.close()
            self.world.close()
            raise
        self._closed = False

    def __enter__(self) -> "SitlRuntime":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, stop: threading.Event, duration_s: float | None = None) -> RunStats:
        """Fly until ``stop`` is set (or ``duration_s`` of sim time has passed)."""
        stack = self.stack
        factor = self.speed_factor
        chunk_s = stack.chunk_steps * stack.physics_dt
        fds = [t.fileno() for t in self._transports if t.fileno() is not None]
        sim0 = stack.time_s
        end_s = None if duration_s is None else sim0 + duration_s
        wall0 = time.monotonic()
        anchor_wall, anchor_sim = wall0, sim0
        chunks = lag_resets = 0
        last_lag_log = -1e9
        while not stop.is_set() and (end_s is None or stack.time_s < end_s - 1e-9):
            now_wall = time.monotonic()
            target_sim = anchor_sim + (now_wall - anchor_wall) * factor
            if stack.time_s + chunk_s <= target_sim + 1e-9:
                stack.tick()
                chunks += 1
                lag = target_sim - stack.time_s
                if lag > MAX_LAG_S:
                    lag_resets += 1
                    # a lockstep PX4 slower than the speed factor re-anchors all the time: say so once a second
                    if time.monotonic() - last_lag_log >= 1.0:
                        log.warning("behind real time by %.3f s of sim time; re-anchoring the schedule "
                                    "(%d times so far)", lag, lag_resets)
                        last_lag_log = time.monotonic()
                    anchor_wall, anchor_sim = time.monotonic(), stack.time_s
                continue
            wait = (stack.time_s + chunk_s - target_sim) / factor
            try:
                ready, _, _ = select.select(fds, [], [], max(0.0, wait))
            except (InterruptedError, ValueError, OSError):
                ready = []
            if ready:
                stack.poll()
        wall = time.monotonic() - wall0
        stats = RunStats(stack.time_s - sim0, wall, chunks, lag_resets)
        log.info(
            "ran %.3f s sim in %.3f s wall (factor %.3f, target %.3f), %d lag resets",
            stats.sim_time_s, wall, stats.sim_time_s / wall if wall > 0 else float("nan"), factor, lag_resets,
        )
        return stats

    def link_report(self) -> list[dict[str, Any]]:
        return [asdict(s) for s in self.stack.link_stats()]

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        report = self.link_report()
        for entry in report:
            log.info(
                "link %s (%s): rx_ok=%d rx_bad=%d rx_rejected=%d rx_unhandled=%d rx_errors=%d rx_bad_signature=%d "
                "tx=%d tx_errors=%d",
                entry["name"], entry["transport"], entry["rx_ok"], entry["rx_bad"], entry["rx_rejected"],
                entry["rx_unhandled"], entry["rx_errors"], entry["rx_bad_signature"], entry["tx_frames"],
                entry["tx_errors"],
            )
        try:
            self.stack.close()
        finally:
            self.world.close()
            if self.run_dir is not None:
                (self.run_dir / "link_stats.json").write_text(json.dumps(report, indent=2))
