"""``planner.weights.q_outside_cone``: the position weights of the transfer and the standoff hold, with ``q`` kept
for the cone's final approach. One solver, its P values switched in place when the cone switches."""

from pathlib import Path

import numpy as np
import pytest

from offboard.config import ConfigError, load_offboard_config
from offboard.planning.planner import Planner
from offboard.planning.plan_types import ChaserEstimate, Phase, TargetPrediction

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
STIFF = {"planner": {"weights": {"q": [30.0, 30.0, 5.0]}}}
SOFT = {"planner": {"weights": {"q": [2.0, 2.0, 5.0]}}}
BOTH = {"planner": {"weights": {"q": [30.0, 30.0, 5.0], "q_outside_cone": [2.0, 2.0, 5.0]}}}


def _planner(overrides) -> Planner:
    return Planner(load_offboard_config(CONFIGS / "paper.toml", overrides))


def _plan(planner: Planner, p, phase: Phase, t0: float = 0.0):
    cfg = planner.cfg
    N, dt = cfg.planner.horizon, cfg.planner.dt
    target = np.tile(np.asarray(cfg.scenario.target_start, float), (N + 1, 1))
    chaser = ChaserEstimate(np.asarray(p, float), np.zeros(3), 0.0, 0.0, cfg.world.gravity, np.zeros(3))
    return planner.plan(chaser, TargetPrediction(t0, dt, target, np.zeros((N + 1, 3))), phase)


def _above(planner: Planner, height: float, lateral: float) -> np.ndarray:
    dock = np.asarray(planner.cfg.scenario.target_start, float) + planner.offset
    return dock + np.array([lateral, 0.0, height])


def test_outside_the_cone_the_plan_is_the_one_the_outside_weights_give_and_inside_the_one_q_gives():
    far = [-2.5, 0.0, 1.5]   # the transfer: cone off
    both, soft, stiff = _planner(BOTH), _planner(SOFT), _planner(STIFF)
    a, b, c = (_plan(p, far, Phase.STANDOFF) for p in (both, soft, stiff))
    assert not a.cone_active
    assert np.allclose(a.inputs, b.inputs, atol=1e-5)
    assert not np.allclose(a.inputs, c.inputs, atol=1e-2)     # the weights matter here
    # then the same solver, switched in place, plans the final approach with q
    low = _above(both, 0.3, 0.03)
    a2, c2 = _plan(both, low, Phase.APPROACH, 0.1), _plan(stiff, low, Phase.APPROACH, 0.1)
    assert a2.cone_active and c2.cone_active
    fresh = _plan(_planner(STIFF), low, Phase.APPROACH, 0.1)
    assert np.allclose(a2.inputs, fresh.inputs, atol=1e-3)
    assert both.scp.solver.builds == 1                         # updated, never rebuilt


def test_without_outside_weights_the_planner_is_unchanged():
    a, b = _planner(STIFF), _planner({"planner": {"weights": {"q": [30.0, 30.0, 5.0], "q_outside_cone": None}}})
    pa, pb = _plan(a, [-2.5, 0.0, 1.5], Phase.STANDOFF), _plan(b, [-2.5, 0.0, 1.5], Phase.STANDOFF)
    assert np.array_equal(pa.inputs, pb.inputs)


def test_the_realistic_profile_transfers_on_table_i_weights_and_approaches_on_its_own():
    w = load_offboard_config(CONFIGS / "realistic.toml").planner.weights
    assert w.q == [30.0, 30.0, 15.0] and w.q_outside_cone == [2.0, 2.0, 5.0]
    assert load_offboard_config(CONFIGS / "paper.toml").planner.weights.q_outside_cone is None


@pytest.mark.parametrize("bad", [[2.0, 2.0], [2.0, 0.0, 5.0], [2.0, -1.0, 5.0]])
def test_a_bad_outside_weight_is_a_config_error_naming_the_key(bad):
    with pytest.raises(ConfigError, match=r"planner\.weights\.q_outside_cone"):
        load_offboard_config(CONFIGS / "paper.toml", {"planner": {"weights": {"q_outside_cone": bad}}})
