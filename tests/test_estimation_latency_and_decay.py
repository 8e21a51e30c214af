"""Realistic-world estimation switches: the target prediction's fading acceleration and the delay-aware first knot."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config import load_offboard_config
from offboard.estimation import TargetFilter
from offboard.estimation.latency import advance_state
from offboard.planning.model import ReducedModel

CFG = load_offboard_config("configs/paper.toml")
EST = CFG.estimator


def _accelerating_target(decay_s: float) -> TargetFilter:
    """A filter fed 1 s of exact samples of a target accelerating at 1 m/s^2 up (a sinking target's recovery)."""
    f = TargetFilter(EST.model_copy(update={"target_drift_window_s": 0.5, "target_accel_decay_s": decay_s}))
    for k in range(41):
        t = k / 40.0
        f.update(np.array([0.0, 0.0, 1.0 + 0.5 * t * t]), np.array([0.0, 0.0, t]), t)
    return f


def test_fading_acceleration_bounds_the_predicted_velocity_change_by_a_tau():
    n, dt = CFG.planner.horizon, CFG.planner.dt
    held = _accelerating_target(0.0)
    faded = _accelerating_target(0.3)
    p_held, v_held = held.predict_trajectory(1.0, dt, n)
    p_fade, v_fade = faded.predict_trajectory(1.0, dt, n)
    np.testing.assert_allclose(v_held[-1, 2] - v_held[0, 2], n * dt, atol=0.02)      # the trend held: +2.5 m/s
    assert v_fade[-1, 2] - v_fade[0, 2] == pytest.approx(0.3 * (1 - np.exp(-n * dt / 0.3)), abs=0.02)
    # the same start, and over the horizon a tenth of the held parabola's excursion
    np.testing.assert_allclose(p_fade[0], p_held[0], atol=1e-9)
    excursion = lambda p, v: p[-1, 2] - p[0, 2] - n * dt * v[0, 2]  # noqa: E731 - beyond the straight line
    assert excursion(p_fade, v_fade) < 0.25 * excursion(p_held, v_held)
    np.testing.assert_allclose(np.diff(p_fade[:, 2]) / dt, 0.5 * (v_fade[1:, 2] + v_fade[:-1, 2]), atol=0.01)


def _model() -> ReducedModel:
    pc = CFG.planner
    return ReducedModel(CFG.world.gravity, pc.tau_rp, pc.tau_t, pc.dt)


def test_latency_advance_moves_the_state_along_its_velocity_and_the_commanded_tilt():
    g = CFG.world.gravity
    x = np.zeros(12)
    x[0:3] = [1.0, 2.0, 3.0]
    x[3:6] = [0.5, 0.0, -0.2]
    x[8] = g                                            # hovering thrust
    tilt = 0.2
    out = advance_state(_model(), x, lambda t: (0.0, tilt, g), 10.0, 0.04)
    np.testing.assert_allclose(out[0:3], x[0:3] + 0.04 * x[3:6], atol=5e-4)   # + the tilt's 0.2 mm
    assert out[7] == pytest.approx(tilt * (1 - np.exp(-0.04 / CFG.planner.tau_rp)), rel=1e-3)   # pitch lags on
    assert out[3] > x[3]                                 # pitched forward: accelerating along +x
    assert out[8] == x[8]                                # the thrust state is the companion's, already current


def test_latency_advance_of_zero_is_the_state_itself():
    x = np.arange(12.0)
    np.testing.assert_array_equal(advance_state(_model(), x, lambda t: (0.0, 0.0, 9.81), 0.0, 0.0), x)


def test_thrust_scale_converges_to_the_vehicles_and_clears_the_disturbance():
    from offboard.estimation.hover_thrust import ThrustScaleEstimator

    k_true, g = 0.72, 9.81        # heavier and weaker than configured: 0.72 x the asked-for acceleration
    est = ThrustScaleEstimator(1.5)
    d = np.array([0.0, 0.0, 1.0])
    dt = 0.02
    for _ in range(int(10.0 / dt)):   # hovering: asks for a_T = g from a vehicle that makes k / s of it
        w = (k_true / est.scale - 1.0) * g * d   # what the filter's disturbance settles to
        est.update(dt, w, d, g)
    assert est.scale == pytest.approx(k_true, rel=0.01)
    assert abs((k_true / est.scale - 1.0) * g) < 0.1        # the residual disturbance is (almost) gone


def test_thrust_scale_ignores_disturbance_across_the_thrust_axis_and_stays_in_its_band():
    from offboard.estimation.hover_thrust import ThrustScaleEstimator

    est = ThrustScaleEstimator(1.0)
    for _ in range(500):
        est.update(0.02, np.array([3.0, -2.0, 0.0]), np.array([0.0, 0.0, 1.0]), 9.81)   # a side gust
    assert est.scale == 1.0
    for _ in range(5000):
        est.update(0.02, np.array([0.0, 0.0, -9.0]), np.array([0.0, 0.0, 1.0]), 9.81)
    assert est.scale == pytest.approx(est.min_scale)
