"""The coordinated-turn target prediction (estimator.target_turn_window_s): a target on a circle is predicted along
the circle, where the straight (fading-acceleration) prediction runs off along the tangent; targets that are not
turning, or too slow for their heading to mean anything, are predicted exactly as before."""

from __future__ import annotations

import numpy as np
import pytest

from offboard.config import ConfigError, load_offboard_config
from offboard.estimation import TargetFilter

EST = load_offboard_config("configs/realistic.toml").estimator
PAPER = "configs/paper.toml"
RATE_HZ = 40.0
RADIUS, SPEED = 0.8, 0.5        # the realistic campaign's circling target: 0.31 m/s^2 centripetal


def _circle(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    w = SPEED / RADIUS
    p = np.column_stack([RADIUS * np.sin(w * t), RADIUS * (1.0 - np.cos(w * t)), np.full(len(t), 1.0)])
    v = np.column_stack([SPEED * np.cos(w * t), SPEED * np.sin(w * t), np.zeros(len(t))])
    return p, v


def _fed(track, seconds: float, seed: int, window: float, **settings: float) -> tuple[TargetFilter, float]:
    """A filter of the realistic estimator (turn window ``window``, other ``settings``) fed ``seconds`` of noisy
    40 Hz samples of ``track``."""
    rng = np.random.default_rng(seed)
    f = TargetFilter(EST.model_copy(update={"target_turn_window_s": window, **settings}))
    t = np.arange(int(seconds * RATE_HZ) + 1) / RATE_HZ
    p, v = track(t)
    for k, tk in enumerate(t):
        f.update(p[k] + rng.normal(0.0, 0.02, 3), v[k] + rng.normal(0.0, 0.02, 3), float(tk))
    return f, float(t[-1])


def _error_at(f: TargetFilter, t_end: float, track, ahead_s: float) -> float:
    """Horizontal error of the prediction ``ahead_s`` after t_end, the position error at t_end taken out (the
    relative track corrects the present; the horizon's shape is the prediction's)."""
    n = int(round(ahead_s / 0.1))
    positions, _ = f.predict_trajectory(t_end, 0.1, n)
    truth, _ = track(np.array([t_end, t_end + ahead_s]))
    return float(np.linalg.norm(((positions[-1] - positions[0]) - (truth[1] - truth[0]))[:2]))


def test_realistic_config_turns_and_the_paper_does_not():
    assert EST.target_turn_window_s > 0
    assert load_offboard_config(PAPER).estimator.target_turn_window_s == 0


def test_circling_target_is_predicted_within_5_cm_at_1_s_where_the_straight_prediction_is_8_cm_or_more_off():
    turned, straight = [], []
    for seed in range(8):
        f, t_end = _fed(_circle, 4.0, seed, EST.target_turn_window_s)
        g, _ = _fed(_circle, 4.0, seed, 0.0)
        assert f.turn_rate() == pytest.approx(SPEED / RADIUS, rel=0.1)
        assert g.turn_rate() is None
        turned.append(_error_at(f, t_end, _circle, 1.0))
        straight.append(_error_at(g, t_end, _circle, 1.0))
        # and over the whole 2.5 s horizon: under a fifth of the straight prediction's miss (measured 2-15 vs 72-85 cm)
        assert _error_at(f, t_end, _circle, 2.5) < 0.2 * _error_at(g, t_end, _circle, 2.5)
    assert max(turned) < 0.05                  # measured 0.7-4.5 cm (the drift fit's velocity noise)
    assert min(straight) > 0.08                # measured 8-13 cm: 0.31 m/s^2 fading over 0.3 s, then the tangent


def test_turn_prediction_keeps_the_speed_and_is_consistent():
    f, t_end = _fed(_circle, 4.0, 3, EST.target_turn_window_s)
    positions, velocities = f.predict_trajectory(t_end, 0.1, 25)
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    assert np.ptp(speed) < 0.02                # turns, does not speed up or slow down
    mid = 0.5 * (velocities[1:] + velocities[:-1])
    np.testing.assert_allclose(np.diff(positions, axis=0) / 0.1, mid, atol=0.01)


def _straight(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([0.5, 0.1, 0.0])
    return np.array([0.0, 0.0, 1.0]) + v * t[:, None], np.broadcast_to(v, (len(t), 3)).copy()


def _hovering(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.tile([0.0, 0.0, 1.0], (len(t), 1)), np.zeros((len(t), 3))


@pytest.mark.parametrize("track", [_straight, _hovering], ids=["straight", "hovering"])
def test_targets_not_turning_are_predicted_as_without_the_turn_model(track):
    for seed in range(5):
        f, t_end = _fed(track, 4.0, seed, EST.target_turn_window_s)
        g, _ = _fed(track, 4.0, seed, 0.0)
        assert f.turn_rate() is None           # not significant (straight) or too slow (hovering)
        for a, b in zip(f.predict_trajectory(t_end, 0.1, 25), g.predict_trajectory(t_end, 0.1, 25)):
            np.testing.assert_array_equal(a, b)


def test_turn_rate_beyond_the_plausible_range_is_not_used():
    f, _ = _fed(_circle, 4.0, 1, EST.target_turn_window_s)
    g, _ = _fed(_circle, 4.0, 1, EST.target_turn_window_s, target_turn_max_rate_rad_s=0.5)
    assert f.turn_rate() is not None
    assert g.turn_rate() is None               # 0.625 rad/s against a 0.5 rad/s limit


@pytest.mark.parametrize("key, value", [("target_turn_window_s", -1.0), ("target_turn_min_speed_mps", 0.0),
                                        ("target_turn_max_rate_rad_s", -0.1), ("target_turn_significance", -1.0)])
def test_turn_model_config_errors_name_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"estimator\.{key}"):
        load_offboard_config(PAPER, {"estimator": {key: value}})


def test_realistic_target_filter_follows_the_circling_velocity_where_table_i_noise_lags_it_outward():
    """configs/realistic.toml's target process noise: the filter's velocity (the relative track's relative velocity
    measurement) on the circle, against Table I's 0.02, which lags the turn and points outward of it."""
    def cross_error(q: float) -> float:
        errors = []
        for seed in range(12):
            f, t_end = _fed(_circle, 4.0, seed, 0.0, target_process_accel_std=q)
            _, v = _circle(np.array([t_end]))
            left = np.array([-v[0, 1], v[0, 0]]) / SPEED          # towards the circle's centre
            errors.append(float((f.state()[1] - v[0])[:2] @ left))
        return float(np.mean(errors))

    assert EST.target_process_accel_std > 0.02
    assert abs(cross_error(EST.target_process_accel_std)) < 0.015   # measured 0.1: -0.8 cm/s (12 seeds)
    assert cross_error(0.02) < -0.035                                # measured -4.7 cm/s: outward
