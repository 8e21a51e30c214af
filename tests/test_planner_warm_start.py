"""The warm start's "do nothing" candidate: level hover, or (planner.warm_start_against_disturbance) the command
that holds the vehicle at rest against the estimated disturbance."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from offboard.config import load_offboard_config
from offboard.planning.model import P as PS, V as VS, W as WS
from offboard.planning.planner import Phase, Planner

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _guess(switch: bool) -> tuple[Planner, np.ndarray, np.ndarray]:
    cfg = load_offboard_config(CONFIGS / "paper.toml", {"planner": {"warm_start_against_disturbance": switch}})
    planner = Planner(cfg)
    n = cfg.planner.horizon
    pos = np.tile([1.0, 0.0, 1.0], (n + 1, 1))
    x0 = np.zeros(12)
    x0[PS] = pos[0] + planner.offset + np.array([0.0, 0.0, 0.6])
    x0[8] = cfg.world.gravity
    x0[WS] = [1.0, -0.5, -0.8]                    # a gust pushing east, south and down
    ref = planner.reference(x0, pos, np.zeros((n + 1, 3)), Phase.STANDOFF)
    return planner, x0, planner._initial_guess(x0, 0.0, ref)


def test_disturbance_hover_rolls_out_to_rest_where_level_hover_drifts():
    planner, x0, u = _guess(True)
    _, _, level = _guess(False)
    drift = planner.model.rollout(x0, u)[-1, PS] - x0[PS]
    drift_level = planner.model.rollout(x0, level)[-1, PS] - x0[PS]
    assert np.linalg.norm(drift_level) > 2.0             # 0.5 |w| t^2 over 2.5 s
    # the tilt and thrust that cancel w: what is left is the velocity picked up while the tilt lags in (~w tau_rp)
    assert np.linalg.norm(drift) < 0.15 * np.linalg.norm(drift_level)
    states = planner.model.rollout(x0, u)
    assert np.allclose(states[-1, VS], states[10, VS], atol=1e-3)   # and then at rest relative to that


def test_level_hover_is_the_default_candidate():
    planner, _, u = _guess(False)
    np.testing.assert_array_equal(u, np.tile(planner.scp.u_hover, (planner.N, 1)))
