"""A lockstep trial on configs/realistic.toml stepped one companion cycle at a time, for tests that compare what the
chaser believes of the target with truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import numpy as np

REALISTIC = Path(__file__).resolve().parents[1] / "configs" / "realistic.toml"


def realistic_cycles(overrides: dict[str, Any], until_s: float = 6.0,
                     seed: int = 1) -> Iterator[tuple[Any, float, np.ndarray, np.ndarray]]:
    """Yields (chaser companion, its vehicle time, truth target-minus-chaser position and velocity) after each
    cycle. The truth is one lockstep step (20 ms) old: the estimates carry the state of sitl.sensors.latency_s ago."""
    from experiments.lockstep import LockstepTrial

    trial = LockstepTrial(REALISTIC, seed, None, overrides)
    c, world = trial.companion, trial.sitl.world
    previous = None
    try:
        while trial.sitl.time_s < until_s:
            trial.sitl.advance(0.02)
            trial.target.step()
            c.step()
            target, chaser = world.truth("target"), world.truth("chaser")
            truth, previous = previous, (target.position - chaser.position, target.velocity - chaser.velocity)
            if truth is not None and c.vehicle_time_s is not None:
                yield c, c.vehicle_time_s, truth[0], truth[1]
    finally:
        trial.close()
