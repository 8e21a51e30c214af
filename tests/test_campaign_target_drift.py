"""The target prediction the wind campaigns rely on: a target drifting in the wind accelerates, and the drift fit
(estimator.target_drift_window_s) predicts it where the CV state alone falls behind."""

from __future__ import annotations

import numpy as np

from offboard.config import load_offboard_config
from offboard.estimation import TargetFilter

EST = load_offboard_config("configs/paper.toml").estimator
RATE_HZ = 40.0


def _feed(f: TargetFilter, accel: np.ndarray, seconds: float, seed: int, with_velocity: bool) -> float:
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE_HZ) + 1) / RATE_HZ
    for ti in t:
        p = 0.5 * accel * ti * ti + rng.normal(0.0, 0.02, 3)
        v = accel * ti + rng.normal(0.0, 0.02, 3)
        f.update(p, v if with_velocity else None, float(ti))
    return float(t[-1])


def _horizon_error(window: float, seed: int) -> float:
    accel = np.array([0.15, -0.08, 0.0])  # ~ the drag of a 0.6 m/s wind on a drifting target
    f = TargetFilter(EST.model_copy(update={"target_drift_window_s": window}))
    t_end = _feed(f, accel, 3.0, seed, with_velocity=True)
    times = t_end + 0.1 * np.arange(26)
    positions, velocities = f.predict_trajectory(t_end, 0.1, 25)
    truth = 0.5 * accel * times[:, None] ** 2
    return float(np.max(np.linalg.norm(positions - truth, axis=1)))


def test_paper_config_enables_the_drift_fit():
    assert EST.target_model == "cv" and EST.target_drift_window_s > 0


def test_drift_fit_predicts_an_accelerating_target_over_the_horizon_better_than_cv():
    # 2.5 s ahead the CV state is ~0.6 m behind; the 0.5 s fit's slope noise (40 Hz, 0.02 m/s) leaves ~0.15 m
    # there (the near knots, which the planner follows first, are much closer)
    with_fit = [_horizon_error(EST.target_drift_window_s, s) for s in range(8)]
    cv_only = [_horizon_error(0.0, s) for s in range(8)]
    assert max(with_fit) < 0.4, with_fit
    assert np.mean(with_fit) < 0.4 * np.mean(cv_only), (with_fit, cv_only)


def test_drift_fit_changes_nothing_without_velocity_samples():
    accel = np.array([0.15, 0.0, 0.0])
    a, b = TargetFilter(EST), TargetFilter(EST.model_copy(update={"target_drift_window_s": 0.0}))
    t_end = _feed(a, accel, 2.0, 1, with_velocity=False)
    _feed(b, accel, 2.0, 1, with_velocity=False)
    assert a.drift_fit() is None
    for x, y in zip(a.predict_trajectory(t_end, 0.1, 25), b.predict_trajectory(t_end, 0.1, 25)):
        np.testing.assert_array_equal(x, y)


def test_drift_fit_waits_for_half_a_window_of_samples():
    f = TargetFilter(EST)
    _feed(f, np.zeros(3), 0.5 * EST.target_drift_window_s - 0.1, 2, with_velocity=True)
    assert f.drift_fit() is None
    g = TargetFilter(EST)
    _feed(g, np.zeros(3), 0.5 * EST.target_drift_window_s + 0.2, 2, with_velocity=True)
    fit = g.drift_fit()
    assert fit is not None and np.linalg.norm(fit[0]) < 0.05
