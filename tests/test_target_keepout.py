"""The target companion's obstacle keep-out (offboard/app/target_keepout.py): inside a shell around a mapped obstacle
its path setpoint loses the velocity toward the obstacle, gains one away in proportion to the depth, and its position
setpoint stays outside; outside every shell the path is flown unchanged. In lockstep (real MuJoCo, the emulated flight
controller with PX4's gains) a flying target whose path runs into the obstacle hits it without the keep-out and stops
at the shell with it."""

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial
from offboard.app.target_keepout import KeepOutShells
from offboard.config import ConfigError, load_offboard_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
REALISTIC, PAPER = CONFIGS / "realistic.toml", CONFIGS / "paper.toml"
SHELLS = KeepOutShells(np.array([[0.0, 0.0, 1.0]]), np.array([1.0]), gain_per_s=5.0)


def test_outside_every_shell_the_setpoint_is_the_paths():
    p_sp, v_sp = np.array([3.0, 0.0, 1.0]), np.array([-0.5, 0.0, 0.0])
    p, v, moved = SHELLS.apply(np.array([1.5, 0.0, 1.0]), p_sp, v_sp)
    assert not moved and p is p_sp and v is v_sp


def test_inside_a_shell_the_velocity_toward_the_obstacle_goes_and_a_push_out_comes_in_with_depth():
    position = np.array([0.8, 0.0, 1.0])                 # 0.2 m inside, outward = +x
    p, v, moved = SHELLS.apply(position, np.array([0.5, 0.3, 1.0]), np.array([-0.4, 0.2, 0.0]))
    assert moved
    np.testing.assert_allclose(v, [5.0 * 0.2, 0.2, 0.0])  # -0.4 toward it removed, tangential kept, 1 m/s out
    assert p[0] == pytest.approx(1.0) and p[1:] == pytest.approx([0.3, 1.0])   # radial no nearer than the shell
    deeper = SHELLS.apply(np.array([0.6, 0.0, 1.0]), np.array([2.0, 0.0, 1.0]), np.zeros(3))[1]
    assert deeper[0] == pytest.approx(2.0)               # twice the depth, twice the push
    away = SHELLS.apply(position, np.array([2.0, 0.0, 1.0]), np.array([0.7, 0.0, 0.0]))
    assert away[0][0] == 2.0 and away[1][0] == pytest.approx(0.7 + 1.0)   # already leaving: nothing removed


def test_the_shell_is_obstacle_radius_plus_rotor_tips_plus_margin_and_the_paper_target_has_none():
    cfg = load_offboard_config(REALISTIC)
    shells = KeepOutShells.for_target(cfg)
    assert shells is not None and shells.gain_per_s == cfg.mission.target_keepout_gain_per_s
    obstacle = cfg.world.obstacles[0]
    extent = shells.radii[0] - obstacle.radius - cfg.mission.target_keepout_margin_m
    assert cfg.vehicles.target.arm_length_m < extent < 1.5 * cfg.vehicles.target.arm_length_m   # arm + rotor radius
    np.testing.assert_allclose(shells.centres[0], obstacle.center)
    assert KeepOutShells.for_target(load_offboard_config(PAPER)) is None


@pytest.mark.parametrize("key, value", [("target_keepout_margin_m", -0.1), ("target_keepout_gain_per_s", 0.0)])
def test_a_bad_keepout_value_is_a_config_error_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=f"mission.{key}"):
        load_offboard_config(REALISTIC, {"mission": {key: value}})


def _fly_target_at_the_obstacle(keepout):
    """Calm air, the target's path straight at the obstacle's centre at 0.5 m/s; only the target's companion runs
    (the chaser holds its start). Returns (closest centre distance, target collisions, the shell radius)."""
    cfg = load_offboard_config(REALISTIC)
    start, centre = np.array(cfg.scenario.target_start), np.array(cfg.world.obstacles[0].center)
    velocity = 0.5 * (centre - start) / np.linalg.norm(centre - start)
    overrides = {"wind": {"model": "random_walk", "sigma": 0.0, "initial": [0.0, 0.0, 0.0]},
                 "scenario": {"target_motion": "constant_velocity", "target_velocity": velocity.tolist()},
                 "mission": {"target_keepout": keepout}}
    trial = LockstepTrial(REALISTIC, seed=1, overrides=overrides)
    closest = np.inf
    try:
        while trial.sitl.time_s < 8.0:
            trial.sitl.advance(trial.step_s)
            trial.target.step()
            closest = min(closest, float(np.linalg.norm(trial.sitl.world.truth("target").position - centre)))
        hits = [c for c in trial.sitl.world.collisions if c.vehicle == "target"]
    finally:
        trial.close()
    shells = KeepOutShells.for_target(trial.cfg)
    return closest, hits, None if shells is None else float(shells.radii[0])


def test_a_flying_target_whose_path_runs_into_the_obstacle_hits_it_without_the_keepout_and_stops_at_the_shell_with_it():
    closest_off, hits_off, _ = _fly_target_at_the_obstacle(False)
    assert hits_off, f"without the keep-out the target should reach the obstacle (closest {closest_off:.2f} m)"
    closest_on, hits_on, shell = _fly_target_at_the_obstacle(True)
    assert not hits_on
    assert shell - 0.35 < closest_on < shell     # held near the shell, not somewhere far
