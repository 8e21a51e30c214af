"""In-process lockstep SITL: ``advance(dt)`` steps physics exactly, MAVLink bytes go through in-memory pipes.

Same World, commanders and endpoint code as the UDP runtime; only the transport and the clock differ. A client
(the campaign runner's offboard side, a test) writes real MAVLink frames with ``link(name).write(bytes)`` and reads
the vehicle's frames with ``link(name).read()``. Bytes written before ``advance`` are handled at the start of the
first chunk; the chaser's, with ``[sitl.wire] lockstep_command_delay_s``, at the first chunk that long after they
were written, and those written while ``link(name).hold_for`` holds the link (``lockstep_replan_compute_s``: the
companion's replan, which real time spends and lockstep does not; experiments/lockstep.py) at the first chunk after
the hold. Telemetry produced during ``advance`` is waiting in ``read()`` afterwards. Seeded runs repeat exactly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sitl.runtime_config import SitlWireConfig
from sitl.config import VEHICLE_NAMES
from sitl.physics.world import World
from sitl.stack import LinkSpec, SitlStack
from sitl.wire.transport import BytePipe, PipeClientEnd


class LockstepSitl:
    """The SITL in one process without sockets: the same World, flight controllers and endpoints, MAVLink bytes
    through in-memory pipes, physics advanced only by :meth:`advance`. Owns the stack and the pipes."""

    def __init__(
        self,
        cfg: Any,
        seed: int,
        *,
        run_dir: Path | None = None,
        wire: SitlWireConfig | None = None,
        unix_epoch_us: int | None = None,
    ) -> None:
        self.wire = wire or SitlWireConfig.from_config(cfg)
        self.run_dir = Path(run_dir) if run_dir is not None else None
        if self.run_dir is not None:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        self.world = World(cfg, seed, run_dir=self.run_dir)
        # the chaser companion's command path as real time has it (runtime_config.py ``lockstep_command_delay_s``)
        delay = self.wire.lockstep_command_delay_s
        self._pipes = {name: BytePipe(name, clock=lambda: self.stack.time_s,
                                      uplink_delay_s=delay if name == "chaser" else 0.0)
                       for name in VEHICLE_NAMES}
        links = {
            name: [LinkSpec("offboard", pipe.sitl_end, dict(self.wire.offboard_streams_hz), self.wire.signing_secret)]
            for name, pipe in self._pipes.items()
        }
        self.stack = SitlStack(
            cfg,
            self.world,
            links,
            seed=seed,
            chunk_steps=self.wire.chunk_steps,
            run_dir=self.run_dir,
            # simulated UTC at sim time 0: the config's epoch (a fixed date: seeded runs repeat exactly)
            unix_epoch_us=cfg.sitl.px4.utc_epoch_us if unix_epoch_us is None else unix_epoch_us,
        )
        self._physics_dt = self.stack.physics_dt
        self._closed = False

    def __enter__(self) -> "LockstepSitl":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def time_s(self) -> float:
        return self.stack.time_s

    def link(self, name: str) -> PipeClientEnd:
        """The client end of vehicle ``name``'s offboard link (``write(bytes)`` / ``read() -> bytes``)."""
        try:
            return self._pipes[name].client_end
        except KeyError:
            raise KeyError(f"no vehicle named {name!r}; vehicles: {', '.join(VEHICLE_NAMES)}") from None

    def advance(self, dt: float) -> None:
        """Step the simulation by ``dt`` (rounded to whole physics steps), in chunks, handling the links between."""
        if not dt >= 0:
            raise ValueError(f"dt must be >= 0 (got {dt})")
        steps = int(round(dt / self._physics_dt))
        chunk = self.stack.chunk_steps
        while steps > 0:
            n = min(chunk, steps)
            self.stack.tick(n)
            steps -= n

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.stack.close()
        finally:
            self.world.close()
