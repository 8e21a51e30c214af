"""The reduced model's analytic Jacobians and its discretisation."""

import numpy as np
import pytest
from scipy.linalg import expm

from pathlib import Path

from offboard.config import load_offboard_config
from offboard.planning.model import ReducedModel

PC = load_offboard_config(Path(__file__).resolve().parents[1] / "configs" / "paper.toml").planner
MODEL = ReducedModel(gravity=9.81, tau_rp=PC.tau_rp, tau_t=PC.tau_t, dt=PC.dt)


def random_points(seed: int, count: int = 20) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        x = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-4, 4, 3), rng.uniform(-0.8, 0.8, 2),
                            rng.uniform(1, 16, 1), rng.uniform(-2, 2, 3)])
        u = np.concatenate([rng.uniform(-0.6, 0.6, 2), rng.uniform(1, 16, 1)])
        out.append((x, u))
    return out


def central_difference(fun, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(z.size):
        e = np.zeros_like(z)
        e[i] = h
        cols.append((fun(z + e) - fun(z - e)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("x,u", random_points(1))
def test_continuous_jacobians_match_central_differences(x, u):
    A, B = MODEL.f_jacobians(x, u)
    assert np.max(np.abs(A - central_difference(lambda z: MODEL.f(z, u), x))) <= 1e-6
    assert np.max(np.abs(B - central_difference(lambda z: MODEL.f(x, z), u))) <= 1e-6


@pytest.mark.parametrize("x,u", random_points(2))
def test_discrete_step_jacobians_match_central_differences(x, u):
    Ad, Bd = MODEL.step_jacobians(x, u)
    assert np.max(np.abs(Ad - central_difference(lambda z: MODEL.step(z, u), x))) <= 1e-6
    assert np.max(np.abs(Bd - central_difference(lambda z: MODEL.step(x, z), u))) <= 1e-6


def test_jacobians_vectorise_over_knots():
    pts = random_points(3, 7)
    X = np.stack([p[0] for p in pts])
    U = np.stack([p[1] for p in pts])
    Ad, Bd = MODEL.step_jacobians(X, U)
    A, B = MODEL.f_jacobians(X, U)
    for k, (x, u) in enumerate(pts):
        np.testing.assert_allclose(Ad[k], MODEL.step_jacobians(x, u)[0])
        np.testing.assert_allclose(Bd[k], MODEL.step_jacobians(x, u)[1])
        np.testing.assert_allclose(A[k], MODEL.f_jacobians(x, u)[0])
        np.testing.assert_allclose(B[k], MODEL.f_jacobians(x, u)[1])


def test_lag_discretisation_is_the_exact_exponential_for_any_step_ratio():
    for dt in (0.01, 0.1, 0.3):  # dt/tau_t well beyond 2, where forward Euler would be unstable
        m = ReducedModel(9.81, PC.tau_rp, PC.tau_t, dt)
        x = np.zeros(12)
        x[6:9] = [0.3, -0.2, 4.0]
        u = np.array([-0.1, 0.4, 12.0])
        # the lag block as an autonomous linear system with the held command as a constant state
        tau = np.array([PC.tau_rp, PC.tau_rp, PC.tau_t])
        M = np.zeros((6, 6))
        M[0:3, 0:3] = np.diag(-1 / tau)
        M[0:3, 3:6] = np.diag(1 / tau)
        exact = expm(M * dt) @ np.concatenate([x[6:9], u])
        np.testing.assert_allclose(m.step(x, u)[6:9], exact[0:3], rtol=1e-12, atol=1e-12)


def envelope_steps(seed: int, count: int = 10) -> list[tuple[np.ndarray, np.ndarray]]:
    """States in the flight envelope and command changes a planner step makes (<= 0.3 rad, <= 5 m/s^2)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        x = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-4, 4, 3), rng.uniform(-0.4, 0.4, 2),
                            rng.uniform(4, 14, 1), rng.uniform(-2, 2, 3)])
        u = np.concatenate([np.clip(x[6:8] + rng.uniform(-0.3, 0.3, 2), -0.44, 0.44),
                            [np.clip(x[8] + rng.uniform(-5, 5), 2, 15)]])
        out.append((x, u))
    return out


def one_step_errors(x: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    from reduced_loop import rk4

    fine = x.copy()
    for _ in range(100):
        fine = rk4(MODEL, fine, u, MODEL.dt / 100)
    coarse = MODEL.step(x, u)
    np.testing.assert_allclose(coarse[6:12], fine[6:12], atol=1e-9)  # lags exact, w constant
    return float(np.max(np.abs(coarse[3:6] - fine[3:6]))), float(np.max(np.abs(coarse[0:3] - fine[0:3])))


@pytest.mark.parametrize("x,u", envelope_steps(6))
def test_discrete_map_tracks_the_continuous_model_over_one_planner_step(x, u):
    dv, dp = one_step_errors(x, u)
    # the step-mean discretisation errs at second order in the attitude/thrust change within a step
    assert dv <= 0.01 and dp <= 0.005


@pytest.mark.parametrize("x,u", random_points(7, 10))
def test_discrete_map_stays_close_for_extreme_command_jumps(x, u):
    dv, dp = one_step_errors(x, u)  # jumps up to 1.4 rad and 15 m/s^2 in one step: ~4 % of the 1.5 m/s change
    assert dv <= 0.1 and dp <= 0.02


def test_rollout_equals_repeated_steps():
    rng = np.random.default_rng(4)
    x0, _ = random_points(5, 1)[0]
    U = np.column_stack([rng.uniform(-0.4, 0.4, (25, 2)), rng.uniform(2, 15, 25)])
    X = MODEL.rollout(x0, U)
    x = x0
    for k in range(25):
        x = MODEL.step(x, U[k])
        np.testing.assert_allclose(X[k + 1], x, atol=1e-12)


def test_thrust_direction_sign_convention():
    hover = np.zeros(12)
    hover[8] = 9.81
    np.testing.assert_allclose(MODEL.f(hover, np.array([0, 0, 9.81]))[3:6], 0.0, atol=1e-12)
    pitched = hover.copy()
    pitched[7] = 0.2
    roll = hover.copy()
    roll[6] = 0.2
    assert MODEL.f(pitched, np.zeros(3))[3] > 0  # positive pitch accelerates +x
    assert MODEL.f(roll, np.zeros(3))[4] < 0  # positive roll accelerates -y
    w = hover.copy()
    w[9:12] = [0.5, -0.3, 0.2]  # w is a disturbance acceleration
    np.testing.assert_allclose(MODEL.f(w, np.array([0, 0, 9.81]))[3:6], [0.5, -0.3, 0.2], atol=1e-12)


def test_acceleration_and_jacobian_is_bit_identical_to_the_separate_calls():
    """The SCP's assemble takes both from one set of sines and cosines: the very same doubles as the two calls."""
    model = ReducedModel(gravity=9.81, tau_rp=0.08, tau_t=0.05, dt=0.1)
    rng = np.random.default_rng(3)
    m = np.column_stack([rng.uniform(-0.6, 0.6, 25), rng.uniform(-0.6, 0.6, 25), rng.uniform(2.0, 15.0, 25)])
    w = rng.normal(0.0, 0.5, 3)
    acc, jac = model.acceleration_and_jacobian(m, w)
    assert acc.tobytes() == model.acceleration(m, w).tobytes()
    assert jac.tobytes() == model.acceleration_jacobian(m).tobytes()


def test_scp_row_norms_are_numpys_norm_bit_for_bit():
    from offboard.planning.scp import _row_norms

    x = np.random.default_rng(4).normal(size=(2, 25, 3))
    assert _row_norms(x, 2).tobytes() == np.linalg.norm(x, axis=2).tobytes()
    assert _row_norms(x[0], 1).tobytes() == np.linalg.norm(x[0], axis=1).tobytes()
