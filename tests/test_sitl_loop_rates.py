"""The emulated flight controller's loop rates (``[sitl.attitude|position] loop_rate_hz``): PX4 runs its rate and
attitude loops on each gyro sample and its position loop on each local-position estimate, not at physics rate."""

import math
from pathlib import Path

import numpy as np
import pytest

from sitl.config import SitlConfigError, load_sitl_config
from sitl.flight.factory import world_with_controllers

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER = CONFIGS / "paper.toml"


def _cfg(att_hz: float = 0.0, pos_hz: float = 0.0):
    return load_sitl_config(PAPER, {"wind": {"sigma": 0.0},
                                    "sitl": {"attitude": {"loop_rate_hz": att_hz},
                                             "position": {"loop_rate_hz": pos_hz}}})


def _roll_q(roll: float) -> np.ndarray:
    return np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])


def test_at_250_hz_the_motor_command_changes_only_every_fourth_physics_step():
    world, fcs = world_with_controllers(_cfg(att_hz=250.0), seed=0)
    world.step(100)
    fcs["chaser"].fly_attitude(_roll_q(math.radians(10.0)), 0.55)
    act = world._chaser._act  # the chaser's rotor actuators
    ctrl = []
    for _ in range(200):
        world.step(1)
        ctrl.append(world.physics.ctrl[act].copy())
    changed = [k for k in range(1, len(ctrl)) if not np.array_equal(ctrl[k], ctrl[k - 1])]
    assert len(changed) > 20
    gaps = np.diff(changed)
    assert set(gaps.tolist()) <= {4, 8, 12}   # held in between; a multiple of the period when it did not move


def test_a_ten_degree_roll_step_still_settles_in_300_ms_at_250_hz():
    world, fcs = world_with_controllers(_cfg(att_hz=250.0), seed=0)
    world.step(200)
    step = math.radians(10.0)
    fcs["chaser"].fly_attitude(_roll_q(step), 0.5 / math.cos(step))
    rolls = []
    for _ in range(600):
        world.step(1)
        w, x, y, z = world.truth("chaser").quaternion
        rolls.append(math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    rolls = np.array(rolls)
    outside = np.nonzero(np.abs(rolls - step) > 0.1 * step)[0]
    assert (outside[-1] + 1) * world.dt <= 0.3
    assert abs(rolls[-1] - step) < 0.03 * step


@pytest.mark.parametrize("att_hz, pos_hz", [(0.0, 0.0), (250.0, 125.0)])
def test_hold_keeps_its_position_at_px4s_loop_rates(att_hz, pos_hz):
    world, fcs = world_with_controllers(_cfg(att_hz, pos_hz), seed=0)
    fcs["chaser"].hold()
    p0 = world.truth("chaser").position.copy()
    fcs["chaser"].hold(p0 + np.array([0.3, 0.0, 0.2]))   # a step to hold elsewhere: it gets there and stays
    world.step(6000)
    err = np.linalg.norm(world.truth("chaser").position - (p0 + np.array([0.3, 0.0, 0.2])))
    assert err < 0.02
    assert np.linalg.norm(world.truth("chaser").velocity) < 0.02


@pytest.mark.parametrize("att_hz, pos_hz, key", [
    (300.0, 0.0, "sitl.attitude.loop_rate_hz"),      # 3.33 physics steps
    (2000.0, 0.0, "sitl.attitude.loop_rate_hz"),     # faster than the physics
    (250.0, 200.0, "sitl.position.loop_rate_hz"),    # 5 steps: not a whole number of 4-step attitude periods
    (0.0, 333.0, "sitl.position.loop_rate_hz"),
    (-1.0, 0.0, "sitl.attitude.loop_rate_hz"),
])
def test_a_loop_rate_that_is_not_a_whole_number_of_periods_is_a_config_error_naming_the_key(att_hz, pos_hz, key):
    with pytest.raises(SitlConfigError, match=key.replace(".", r"\.")):
        _cfg(att_hz, pos_hz)


def test_the_realistic_profile_runs_px4s_loop_rates_and_the_paper_profile_physics_rate():
    realistic = load_sitl_config(CONFIGS / "realistic.toml").sitl
    assert (realistic.attitude.loop_rate_hz, realistic.position.loop_rate_hz) == (250.0, 125.0)
    paper = load_sitl_config(PAPER).sitl
    assert (paper.attitude.loop_rate_hz, paper.position.loop_rate_hz) == (0.0, 0.0)
