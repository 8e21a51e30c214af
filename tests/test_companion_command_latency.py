"""The companion's command latency (estimator.command_latency_s): a plan made on a sample starts that much later,
from the estimate carried there under the commands the vehicle flies meanwhile, against the target predicted there;
with 0 it starts at the sample, as before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial
from offboard.config import ConfigError, load_offboard_config
from offboard.estimation.latency import advance_state
from offboard.planning.model import ReducedModel

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
CALM = {"wind": {"sigma": 0.0}, "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0}}


def _plans(lead: float, seconds: float = 2.0) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
    """(sample time, plan t0, the companion's estimate at the sample, the plan's first knot) per replan."""
    overrides = {**CALM, "estimator": {"command_latency_s": lead}}
    trial = LockstepTrial(PAPER, seed=1, overrides=overrides)
    comp, out = trial.companion, []
    try:
        while trial.sitl.time_s < seconds:
            before = comp.plan
            trial.sitl.advance(trial.step_s)
            trial.target.step()
            comp.step()
            if comp.plan is not None and comp.plan is not before and before is not None:
                out.append((comp._last_plan_t, comp.plan.t0, comp.chaser_filter.position.copy(),
                            np.asarray(comp.plan.states[0, :3])))
    finally:
        trial.close()
    return out


def test_a_plan_starts_the_command_latency_after_its_sample_from_where_the_vehicle_will_be():
    lead = 0.05
    plans = _plans(lead)
    assert len(plans) > 5
    for t, t0, _, _ in plans:
        assert t0 == pytest.approx(t + lead, abs=1e-9)
    # the chaser flies from its start towards the standoff: its first knot is the estimate carried ahead, not it
    moved = [float(np.linalg.norm(first - p)) for _, _, p, first in plans[2:]]
    assert max(moved) > 0.01


def test_without_a_command_latency_a_plan_starts_at_its_sample():
    for t, t0, _, _ in _plans(0.0, seconds=1.0):
        assert t0 == t


def test_carrying_the_state_past_the_present_runs_the_thrust_lag_on():
    cfg = load_offboard_config(PAPER)
    pc = cfg.planner
    model = ReducedModel(cfg.world.gravity, pc.tau_rp, pc.tau_t, pc.dt)
    x = np.zeros(12)
    x[8] = cfg.world.gravity
    command = lambda t: (0.0, 0.0, cfg.world.gravity + 2.0)  # noqa: E731
    kept = advance_state(model, x, command, 0.0, 0.05)
    run_on = advance_state(model, x, command, 0.0, 0.05, keep_thrust=False)
    assert kept[8] == x[8]
    assert run_on[8] == pytest.approx(cfg.world.gravity + 2.0 * (1 - np.exp(-0.05 / pc.tau_t)), rel=1e-3)
    np.testing.assert_array_equal(run_on[:8], kept[:8])   # the same flight; only the thrust state differs


def test_negative_command_latency_is_a_config_error_naming_the_key():
    with pytest.raises(ConfigError, match="command_latency_s"):
        load_offboard_config(PAPER, overrides={"estimator": {"command_latency_s": -0.01}})
