"""The chaser [p, v, w] filter and the target CV/CA filter on seeded simulated measurements."""

import numpy as np
import pytest

from offboard.config import load_offboard_config
from offboard.estimation import ChaserFilter, NisMonitor, TargetFilter

CFG = load_offboard_config("configs/paper.toml")
EST = CFG.estimator
RATE_HZ = 40.0


def simulate_target(seed: int, velocity, seconds: float, accel=(0.0, 0.0, 0.0)):
    """Noisy position samples of a target moving from Table I's start with constant velocity (or acceleration)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE_HZ) + 1) / RATE_HZ
    p0 = np.asarray(CFG.scenario.target_start)
    v, a = np.asarray(velocity), np.asarray(accel)
    truth_p = p0 + v * t[:, None] + 0.5 * a * t[:, None] ** 2
    truth_v = v + a * t[:, None]
    meas = truth_p + rng.normal(0.0, EST.position_noise_std, truth_p.shape)
    return t, meas, truth_p, truth_v


def test_target_filter_velocity_error_within_3cm_per_s_after_2s():
    velocity = np.asarray(CFG.scenario.target_velocity)  # Table I [0.15, 0.10, 0]
    assert np.allclose(velocity, [0.15, 0.10, 0.0])
    errors = []
    for seed in range(20):
        f = TargetFilter(EST)
        t, meas, _, truth_v = simulate_target(seed, velocity, 2.0)
        for ti, zi in zip(t, meas):
            f.update(zi, None, float(ti))
        errors.append(float(np.linalg.norm(f.state()[1] - truth_v[-1])))
    assert max(errors) <= 0.03, f"velocity errors after 2 s: max {max(errors):.4f}, mean {np.mean(errors):.4f}"


@pytest.mark.parametrize("model", ["cv", "ca", "imm"])
def test_target_filter_uses_velocity_measurements_when_given(model):
    velocity = np.asarray(CFG.scenario.target_velocity)
    rng = np.random.default_rng(3)
    f = TargetFilter(EST.model_copy(update={"target_model": model}))
    t, meas, _, truth_v = simulate_target(3, velocity, 0.25)
    for ti, zi, vi in zip(t, meas, truth_v):
        f.update(zi, vi + rng.normal(0.0, 0.02, 3), float(ti))
    # 10 samples of position alone cannot give the velocity this well; with velocity they do
    assert np.linalg.norm(f.state()[1] - velocity) < 0.03


def test_target_prediction_extrapolates_over_the_horizon():
    velocity = np.asarray(CFG.scenario.target_velocity)
    f = TargetFilter(EST)
    t, meas, truth_p, _ = simulate_target(5, velocity, 2.0)
    for ti, zi in zip(t, meas):
        f.update(zi, None, float(ti))
    n, dt = CFG.planner.horizon, CFG.planner.dt
    t0 = float(t[-1]) + 0.05  # the planner runs a little after the last sample
    positions, velocities = f.predict_trajectory(t0, dt, n)
    assert positions.shape == (n + 1, 3) and velocities.shape == (n + 1, 3)
    times = t0 + dt * np.arange(n + 1)
    expected = np.asarray(CFG.scenario.target_start) + velocity * times[:, None]
    # 2.5 s ahead, a 0.03 m/s velocity error is at most ~8 cm
    assert np.max(np.linalg.norm(positions - expected, axis=1)) < 0.1
    np.testing.assert_allclose(velocities, np.repeat(f.state()[1][None], n + 1, axis=0))


def test_constant_acceleration_model_tracks_an_accelerating_target_better_than_cv():
    accel = np.array([0.3, 0.0, 0.0])
    errs = {}
    for model in ("cv", "ca"):
        f = TargetFilter(EST.model_copy(update={"target_model": model}))
        t, meas, _, truth_v = simulate_target(11, [0.0, 0.0, 0.0], 4.0, accel)
        for ti, zi in zip(t, meas):
            f.update(zi, None, float(ti))
        errs[model] = float(np.linalg.norm(f.state()[1] - truth_v[-1]))
    assert errs["ca"] < errs["cv"]
    assert errs["ca"] < 0.05


def test_target_filter_drops_old_and_non_finite_samples():
    f = TargetFilter(EST)
    assert f.update([1.0, 0.0, 1.0], None, 1.0)
    assert not f.update([1.0, 0.0, 1.0], None, 1.0)
    assert not f.update([1.0, 0.0, 1.0], None, 0.5)
    assert not f.update([np.nan, 0.0, 1.0], None, 1.1)
    assert not f.update([1.0, 0.0, 1.0], [0.0, np.inf, 0.0], 1.2)
    assert f.counters.out_of_order == 2 and f.counters.non_finite == 2


def test_target_filter_unknown_model_is_an_error():
    class Bad:
        target_model = "singer"
        target_process_accel_std = 0.1
        position_noise_std = 0.02

    with pytest.raises(ValueError, match="singer"):
        TargetFilter(Bad())


def test_prediction_before_any_sample_is_an_error():
    with pytest.raises(RuntimeError):
        TargetFilter(EST).predict_trajectory(0.0, 0.1, 25)


def run_chaser(seed: int, disturbance, seconds: float, a_cmd_fn):
    """Double integrator under commanded acceleration + constant disturbance, noisy position at 40 Hz."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE_HZ
    f = ChaserFilter(EST)
    p = np.asarray(CFG.scenario.chaser_start, dtype=float)
    v = np.zeros(3)
    w = np.asarray(disturbance)
    history = []
    f.update(p + rng.normal(0.0, EST.position_noise_std, 3))
    for k in range(int(seconds * RATE_HZ)):
        a = a_cmd_fn(k * dt)
        # exact integration of the true motion over one sample interval
        p = p + v * dt + 0.5 * (a + w) * dt * dt
        v = v + (a + w) * dt
        f.predict(dt, a)
        f.update(p + rng.normal(0.0, EST.position_noise_std, 3))
        history.append((f.disturbance, f.velocity, v.copy()))
    return f, history


def test_chaser_filter_wind_estimate_converges_under_constant_disturbance():
    w = np.array([0.4, -0.3, 0.2])  # m/s^2, e.g. drag of a steady wind

    def a_cmd(t):  # a gentle manoeuvre, so the disturbance is not confused with the command
        return np.array([0.3 * np.sin(0.8 * t), 0.2 * np.cos(0.5 * t), 0.0])

    f, history = run_chaser(1, w, 10.0, a_cmd)
    w_est = np.array([h[0] for h in history])
    err = np.linalg.norm(w_est - w, axis=1)
    first = err[: int(0.25 * RATE_HZ)].mean()
    late = w_est[int(5 * RATE_HZ):].mean(axis=0)
    assert np.linalg.norm(late - w) < 0.05, f"mean estimate over 5-10 s {late} vs {w}"
    assert err[int(5 * RATE_HZ):].max() < 0.3
    assert first > 3 * err[int(5 * RATE_HZ):].mean()  # it started far and converged
    v_err = np.linalg.norm(history[-1][1] - history[-1][2])
    assert v_err < 0.1
    assert not f.diverging
    assert f.counters.gated <= 2  # a consistent filter rarely exceeds the 99.9 % gate


def test_chaser_filter_is_not_overconfident():
    f, _ = run_chaser(2, [0.1, 0.0, -0.1], 5.0, lambda t: np.zeros(3))
    # A consistent 3-D filter has mean NIS ~3. Table I's process covariance is generous for a truly constant
    # disturbance, so the filter is conservative (NIS below 3), never overconfident (NIS well above 3).
    assert 0.2 < f.monitor.mean_nis < 4.5
    assert not f.diverging


def test_chaser_filter_gates_an_outlier():
    f, _ = run_chaser(4, [0.0, 0.0, 0.0], 2.0, lambda t: np.zeros(3))
    p_before = f.position
    f.predict(0.025, np.zeros(3))
    assert not f.update(p_before + np.array([1.0, 0.0, 0.0]))
    assert f.counters.gated >= 1
    assert np.linalg.norm(f.position - p_before) < 0.02
    assert not f.diverging


def test_chaser_filter_reinitialises_and_flags_divergence_after_a_jump():
    f, _ = run_chaser(6, [0.0, 0.0, 0.0], 2.0, lambda t: np.zeros(3))
    jumped = f.position + np.array([0.0, 2.0, 0.0])
    rng = np.random.default_rng(0)
    flags = []
    for _ in range(60):
        f.predict(0.025, np.zeros(3))
        f.update(jumped + rng.normal(0.0, EST.position_noise_std, 3))
        flags.append(f.diverging)
    assert f.counters.reinitialised == 1
    assert any(flags) and not flags[-1]  # flagged while lost, healthy again after a window of normal updates
    assert np.linalg.norm(f.position - jumped) < 0.05


def test_chaser_filter_drops_non_finite_measurements_and_refuses_non_finite_inputs():
    f = ChaserFilter(EST)
    assert not f.update([np.nan, 0.0, 0.0])
    assert not f.initialised and f.counters.non_finite == 1
    assert f.update([0.0, 0.0, 1.0])
    with pytest.raises(ValueError):
        f.predict(0.025, [np.nan, 0.0, 0.0])
    with pytest.raises(ValueError):
        f.predict(-0.1, [0.0, 0.0, 0.0])
    f.predict(0.0, [0.0, 0.0, 0.0])  # zero dt is a no-op
    np.testing.assert_allclose(f.position, [0.0, 0.0, 1.0])


def test_chaser_filter_reset_waits_for_a_new_measurement():
    f = ChaserFilter(EST)
    f.update([1.0, 2.0, 3.0])
    f.reset()
    assert not f.initialised
    f.predict(0.1, np.zeros(3))  # ignored before initialisation
    f.update([4.0, 5.0, 6.0])
    np.testing.assert_allclose(f.position, [4.0, 5.0, 6.0])


def test_nis_monitor_gate_is_the_chi_square_quantile():
    m = NisMonitor(3)
    assert m.gate == pytest.approx(16.27, abs=0.01)
    assert m.check(2.0) and not m.check(20.0) and not m.check(float("nan"))


def test_chaser_filter_with_velocity_measurements_converges_faster():
    w = np.array([0.3, 0.2, -0.2])
    rng = np.random.default_rng(9)
    dt = 1.0 / RATE_HZ
    errs = {}
    for use_velocity in (False, True):
        f = ChaserFilter(EST)
        p, v = np.zeros(3), np.zeros(3)
        for _ in range(int(2.0 * RATE_HZ)):
            p = p + v * dt + 0.5 * w * dt * dt
            v = v + w * dt
            f.predict(dt, np.zeros(3))
            f.update(p + rng.normal(0.0, 0.02, 3), v + rng.normal(0.0, 0.02, 3) if use_velocity else None)
        errs[use_velocity] = float(np.linalg.norm(f.disturbance - w))
    assert errs[True] < 0.1 and errs[True] < errs[False]


def run_manoeuvre(model: str, seed: int, seconds: float = 4.0):
    """CV target that accelerates at 0.5 m/s^2 along x between 2 s and 3 s; velocity errors after 2 s."""
    f = TargetFilter(EST.model_copy(update={"target_model": model}))
    rng = np.random.default_rng(seed)
    p, v = np.asarray(CFG.scenario.target_start, dtype=float), np.asarray(CFG.scenario.target_velocity)
    dt = 1.0 / RATE_HZ
    errs, ca_prob = [], []
    for k in range(int(seconds * RATE_HZ) + 1):
        t = k * dt
        f.update(p + rng.normal(0.0, EST.position_noise_std, 3), None, t)
        if t >= 2.0:
            errs.append(float(np.linalg.norm(f.state()[1] - v)))
            ca_prob.append(float(f.mode_probabilities[-1]))
        a = np.array([0.5, 0.0, 0.0]) if 2.0 <= t < 3.0 else np.zeros(3)
        p = p + v * dt + 0.5 * a * dt * dt
        v = v + a * dt
    return f, np.array(errs), np.array(ca_prob)


def test_imm_follows_a_manoeuvre_better_than_cv_and_believes_in_ca_during_it():
    cv_peaks, imm_peaks = [], []
    for seed in range(5):
        _, e_cv, _ = run_manoeuvre("cv", seed)
        f, e_imm, ca = run_manoeuvre("imm", seed)
        cv_peaks.append(e_cv.max())
        imm_peaks.append(e_imm.max())
        assert ca[: int(0.1 * RATE_HZ)].mean() < 0.5  # steady before: mostly CV
        assert ca[int(0.4 * RATE_HZ): int(1.0 * RATE_HZ)].max() > 0.5  # accelerating: CA takes over
        assert e_imm[-1] < 0.05  # steady again at the end
        assert f.counters.reinitialised == 0
    assert np.mean(imm_peaks) < 0.6 * np.mean(cv_peaks)


def test_imm_on_a_steady_target_stays_close_to_the_cv_accuracy():
    errors = []
    for seed in range(20):
        f = TargetFilter(EST.model_copy(update={"target_model": "imm"}))
        t, meas, _, truth_v = simulate_target(seed, CFG.scenario.target_velocity, 2.0)
        for ti, zi in zip(t, meas):
            f.update(zi, None, float(ti))
        errors.append(float(np.linalg.norm(f.state()[1] - truth_v[-1])))
    assert np.mean(errors) < 0.03 and max(errors) < 0.05


def test_lost_cv_filter_restarts_from_a_line_through_the_rejected_samples():
    f, errs, _ = run_manoeuvre("cv", 0)
    # the 0.5 m/s^2 manoeuvre is far outside the CV model's 0.02 m/s^2: the gate loses it once, and the restart
    # takes its velocity from the rejected samples instead of from zero
    assert f.counters.reinitialised >= 1
    assert errs.max() < 0.6
    assert errs[-1] < 0.05
