"""One campaign trial with the vehicles on real PX4 SITL processes (``[vehicles.<name>] autopilot = "px4"``).

PX4 owns its MAVLink ports and runs on its own threads, so such a trial cannot be an in-process lockstep trial:
it is the ``dock-demo --autopilot px4`` stack (dock-sitl as PX4's simulator, lockstepped to PX4; dock-target and
dock-offboard on PX4's own ports, flying their vehicles up with PX4's modes first), run once per seed. The case's
overrides reach those processes as a config file that extends the campaign's config (dockconfig/overlay.py). The
metrics are computed from the run folder exactly as for a lockstep trial (experiments/metrics.py). PX4 instance i
listens on fixed ports (14540 + i, TCP 4560 + i), so PX4 trials run one at a time.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dockconfig.overlay import write_overlay_config
from experiments.orchestration.demo import DemoOptions, DemoResult, run_demo

log = logging.getLogger(__name__)

OVERLAY_FILE = "config.toml"


@dataclass(frozen=True)
class Px4TrialResult:
    demo: DemoResult
    config_path: Path      # the overlay the processes read
    wall_time_s: float


def run_px4_trial(config: Path, seed: int, run_dir: Path, overrides: dict[str, Any] | None = None,
                  px4_dir: Path | None = None) -> Px4TrialResult:
    """Run the PX4 stack for one seed in ``run_dir`` (which then holds sitl/, offboard/, the overlay config)."""
    run_dir = Path(run_dir)
    cfg_path = write_overlay_config(run_dir / OVERLAY_FILE, Path(config), overrides or {},
                                    comment=f"campaign trial, seed {seed}: the campaign config with the case's overrides")
    t0 = time.perf_counter()
    result = run_demo(DemoOptions(config=cfg_path, run_dir=run_dir, seed=seed, quiet=True, autopilot="px4",
                                  px4_dir=px4_dir))
    wall = time.perf_counter() - t0
    log.info("px4 trial seed %d: docked=%s reason=%s (%.1f s wall)", seed, result.docked, result.reason, wall)
    return Px4TrialResult(result, cfg_path, wall)


__all__ = ["OVERLAY_FILE", "Px4TrialResult", "run_px4_trial"]
