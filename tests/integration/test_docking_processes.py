"""The stack as separate processes on loopback: real UDP MAVLink, real Zenoh, real MuJoCo SITL.

Docking outcome and contacts come from SITL truth (its EVENT lines and truth summary), never from the
companion's own belief. The target companion killed mid-approach is test_faults_target_killed.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.orchestration.demo import DemoOptions, run_demo
from offboard.config import load_offboard_config

pytestmark = pytest.mark.integration

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


# speed factor 3 did not dock within the limit in a CI rehearsal on a starved 2-core machine: the companion has to
# replan three times as fast; 2 is what the other speed-factor tests use
@pytest.mark.parametrize("speed_factor", [1.0, 2.0])
def test_static_scenario_docks_within_10_s_over_the_wire(tmp_path, speed_factor):
    # dock-demo's limit reads the chaser's PROGRESS t, which is the chaser's boot clock (booted boot_offset_s before
    # simulation time 0), not simulated time: give it the scenario's duration on that clock
    cfg = load_offboard_config(CONFIGS / "paper.toml")
    limit = cfg.scenario.duration_s + cfg.vehicles.chaser.boot_offset_s
    result = run_demo(DemoOptions(CONFIGS / "paper.toml", tmp_path, seed=1, speed_factor=speed_factor, quiet=True,
                                  timeout_sim_s=limit))
    assert result.docked, _why(result)
    assert result.dock_time_s is not None and result.dock_time_s <= 10.0, _why(result)
    assert result.collisions == 0, _why(result)
    s = result.offboard_summary
    assert s is not None and s["fallbacks"] <= s["plans"] // 10


def test_constant_velocity_target_docks_over_the_wire(tmp_path):
    result = run_demo(DemoOptions(CONFIGS / "constant_velocity.toml", tmp_path, seed=2, speed_factor=2.0, quiet=True))
    assert result.docked, _why(result)
    assert result.collisions == 0, _why(result)


def _why(result) -> str:
    """What to read when a run fails: the outcome and the SITL's collision lines."""
    log = (result.run_dir / "sitl.log").read_text() if (result.run_dir / "sitl.log").exists() else ""
    hits = [line for line in log.splitlines() if "collision" in line][:5]
    return f"{result.reason}; dock time {result.dock_time_s}; collisions {result.collisions}: {hits}"
