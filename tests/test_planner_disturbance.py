"""The disturbance the planner holds: the chaser filter's estimate smoothed with a dead band
(offboard/estimation/planner_disturbance.py, ``[estimator.planner_disturbance]``)."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config import ConfigError, load_offboard_config
from offboard.estimation.planner_disturbance import PlannerDisturbance

DT = 0.02


def test_off_by_default_the_planner_gets_the_filters_estimate_unchanged():
    cfg = load_offboard_config("configs/paper.toml")
    pd = cfg.estimator.planner_disturbance
    cond = PlannerDisturbance(pd.smoothing_s, pd.deadband)
    rng = np.random.default_rng(1)
    for _ in range(50):
        w = rng.normal(size=3)
        cond.update(DT, w)
        assert np.array_equal(cond.value(w), w)


def test_noise_inside_the_band_is_removed():
    cond = PlannerDisturbance(0.3, 0.15)
    rng = np.random.default_rng(2)
    bias = np.array([0.4, -0.2, 0.1])
    raw, out = [], []
    for _ in range(3000):
        w = bias + 0.1 * rng.normal(size=3)   # per-sample noise of the order the filter's w shows
        cond.update(DT, w)
        raw.append(w)
        out.append(cond.value(w))
    raw, out = np.array(raw[500:]), np.array(out[500:])
    assert np.allclose(out.mean(axis=0), bias, atol=0.01)            # the level is kept ...
    assert np.all(out.std(axis=0) < 0.35 * raw.std(axis=0))          # ... its noise mostly removed


def test_a_gust_beyond_the_band_reaches_the_planner_at_once_less_the_band_then_in_full():
    cond = PlannerDisturbance(0.3, 0.15)
    for _ in range(100):
        cond.update(DT, np.zeros(3))
    step = np.array([1.0, 0.0, -0.6])
    cond.update(DT, step)
    first = cond.value(step)
    # whatever of the step lies beyond the band passes: the estimate less the band, on the axes that moved
    assert np.allclose(first, [1.0 - 0.15, 0.0, -0.6 + 0.15], atol=1e-12)
    for _ in range(int(1.5 / DT)):
        cond.update(DT, step)
    assert np.allclose(cond.value(step), step, atol=0.01)


def test_smoothing_without_a_band_is_a_first_order_lag():
    cond = PlannerDisturbance(0.5, 0.0)
    cond.update(DT, np.zeros(3))
    w = np.ones(3)
    for _ in range(int(0.5 / DT)):
        cond.update(DT, w)
    # one time constant after a unit step: 1 - (1 - dt/tau)^(tau/dt), about 1 - 1/e
    assert cond.value(w) == pytest.approx(np.full(3, 1.0 - (1.0 - DT / 0.5) ** 25), abs=1e-12)


def test_reset_forgets_the_mean_and_non_finite_estimates_are_ignored():
    cond = PlannerDisturbance(0.3, 0.1)
    cond.update(DT, np.full(3, 2.0))
    cond.update(DT, np.array([np.nan, 0.0, 0.0]))
    assert np.allclose(cond.value(np.full(3, 2.0)), 2.0)
    cond.reset()
    assert np.array_equal(cond.value(np.zeros(3)), np.zeros(3))


@pytest.mark.parametrize("key,value", [("smoothing_s", -0.1), ("deadband", -1.0), ("smoothing_s", 10.0)])
def test_invalid_settings_are_config_errors_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=f"planner_disturbance.{key}"):
        load_offboard_config("configs/paper.toml", {"estimator": {"planner_disturbance": {key: value}}})


def _plan_disturbances(tmp_path, name, overrides):
    import json
    from pathlib import Path

    from experiments.lockstep import LockstepTrial

    run_dir = tmp_path / name
    LockstepTrial(Path("configs/realistic.toml"), 1, run_dir, overrides=overrides).run(duration_s=3.0)
    rows = [json.loads(line) for line in (run_dir / "offboard" / "offboard.jsonl").read_text().splitlines()]
    return np.array([r["w"] for r in rows if r.get("kind") == "plan"])


def test_the_companion_plans_with_the_conditioned_disturbance(tmp_path):
    """The same lockstep trial (realistic world, light air, seed 1, the paper's white telemetry noise: a noisy
    estimate to condition, and Table I's position weights) with and without the conditioning: the plans' disturbance
    changes far less from one replan to the next, and its level stays."""
    light = {"wind": {"dryden": {"intensity": "light"}},
             "sitl": {"position_noise_std": 0.02, "velocity_noise_std": 0.02},
             "planner": {"weights": {"q": [2.0, 2.0, 5.0]}}}
    raw = _plan_disturbances(tmp_path, "raw", light)
    smooth = _plan_disturbances(tmp_path, "smooth", {**light, "estimator": {
        "planner_disturbance": {"smoothing_s": 0.3, "deadband": 0.15}}})
    jitter = lambda w: float(np.sqrt(np.mean(np.diff(w, axis=0) ** 2)))   # noqa: E731
    assert len(raw) > 20 and len(smooth) > 20
    assert jitter(smooth) < 0.6 * jitter(raw)
    assert np.allclose(smooth.mean(axis=0), raw.mean(axis=0), atol=0.15)
