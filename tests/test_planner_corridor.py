"""The docking corridor: no final descent (cone) while an obstacle is near the segment from a predicted docking
point up to its standoff point; a latched cone is released when the corridor becomes blocked (a go-around)."""

from pathlib import Path

import numpy as np

from offboard.config import load_offboard_config
from offboard.planning.plan_types import ChaserEstimate, Phase, TargetPrediction
from offboard.planning.planner import Planner

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
CFG = load_offboard_config(CONFIGS / "paper.toml")  # obstacle: sphere at [-1, 0, 1.25], R 0.4
N = CFG.planner.horizon


def _still(p) -> np.ndarray:
    return np.tile(np.asarray(p, float), (N + 1, 1))


def test_a_target_under_the_obstacle_blocks_the_corridor_and_one_clear_of_it_does_not():
    planner = Planner(CFG)
    assert planner.corridor_blocked(_still([-1.0, -0.3, 0.65])) == 0
    assert planner.corridor_blocked(_still([1.0, 0.0, 1.0])) is None
    # the limit: obstacle clearance + margin + corridor margin from the segment, measured horizontally here
    limit = float(planner.scp.obstacle_clearance[0]) + CFG.planner.corridor_margin
    assert planner.corridor_blocked(_still([-1.0, -(limit - 0.01), 0.65])) == 0
    assert planner.corridor_blocked(_still([-1.0, -(limit + 0.01), 0.65])) is None


def test_a_corridor_blocked_anywhere_in_the_predicted_horizon_counts():
    planner = Planner(CFG)
    path = np.linspace([0.5, -0.3, 0.65], [-1.0, -0.3, 0.65], N + 1)  # reaches the obstacle at the last knot
    assert planner.corridor_blocked(path) == 0
    assert planner.corridor_blocked(path[:5]) is None


def _plan_above(planner: Planner, target_p) -> object:
    target = _still(target_p)
    p = target[0] + planner.offset + np.array([0.0, 0.0, CFG.planner.standoff_height])
    chaser = ChaserEstimate(p=p, v=np.zeros(3), roll=0.0, pitch=0.0, a_T=CFG.world.gravity, w=np.zeros(3))
    pred = TargetPrediction(t0=0.0, dt=CFG.planner.dt, positions=target, velocities=np.zeros((N + 1, 3)))
    return planner.plan(chaser, pred, Phase.APPROACH)


def test_approach_above_a_target_under_the_obstacle_holds_the_standoff_and_says_so():
    plan = _plan_above(Planner(CFG), [-1.3, -0.5, 0.6])
    assert plan.corridor_blocked and not plan.cone_active


def test_approach_above_a_clear_target_switches_the_cone_on():
    plan = _plan_above(Planner(CFG), [1.0, 0.0, 1.0])
    assert plan.cone_active and not plan.corridor_blocked


def test_a_latched_cone_is_released_when_the_corridor_becomes_blocked():
    planner = Planner(CFG)
    assert _plan_above(planner, [1.0, 0.0, 1.0]).cone_active
    released = _plan_above(planner, [-1.3, -0.5, 0.6])
    assert not released.cone_active and released.corridor_blocked


def test_a_chaser_low_in_the_cone_when_the_corridor_blocks_climbs_straight_up_the_axis():
    planner = Planner(CFG)
    target = _still([-1.3, -0.5, 0.6])  # under the obstacle: blocked
    dock = target[0] + planner.offset
    low = dock + np.array([0.02, 0.0, 0.2])  # 0.2 m above the docking point, 6 deg off the axis
    x0 = ChaserEstimate(p=low, v=np.zeros(3), roll=0.0, pitch=0.0, a_T=CFG.world.gravity, w=np.zeros(3)).as_state()
    ref = planner.reference(x0, target, np.zeros((N + 1, 3)), Phase.APPROACH)
    assert not ref.cone_active
    lateral = [planner.geometry(r, target[0])[0] for r in ref.position]
    assert max(lateral) < 1e-9  # the standoff point straight above, no step aside
    # beside the target and as low, the detour still sends it out first
    beside = dock + np.array([0.3, 0.0, 0.2])
    x1 = ChaserEstimate(p=beside, v=np.zeros(3), roll=0.0, pitch=0.0, a_T=CFG.world.gravity, w=np.zeros(3)).as_state()
    ref = planner.reference(x1, target, np.zeros((N + 1, 3)), Phase.APPROACH)
    assert planner.geometry(ref.position[0], target[0])[0] > 0.5
