"""The reduced model's analytic Jacobians and its discretisation."""

import numpy as np
import pytest
from scipy.linalg import expm

from offboard.model import ReducedModel

MODEL = ReducedModel(gravity=9.81, tau_rp=0.1, tau_t=0.05, dt=0.1)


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
    for dt in (0.01, 0.1, 0.3):  # dt/tau_t up to 6: forward Euler would be unstable beyond 2
        m = ReducedModel(9.81, 0.1, 0.05, dt)
        x = np.zeros(12)
        x[6:9] = [0.3, -0.2, 4.0]
        u = np.array([-0.1, 0.4, 12.0])
        # the lag block as an autonomous linear system with the held command as a constant state
        tau = np.array([0.1, 0.1, 0.05])
        M = np.zeros((6, 6))
        M[0:3, 0:3] = np.diag(-1 / tau)
        M[0:3, 3:6] = np.diag(1 / tau)
        exact = expm(M * dt) @ np.concatenate([x[6:9], u])
        np.testing.assert_allclose(m.step(x, u)[6:9], exact[0:3], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("x,u", random_points(6, 10))
def test_discrete_map_tracks_the_continuous_model_over_one_step(x, u):
    from reduced_loop import rk4

    fine = x.copy()
    for _ in range(100):
        fine = rk4(MODEL, fine, u, MODEL.dt / 100)
    coarse = MODEL.step(x, u)
    np.testing.assert_allclose(coarse[6:12], fine[6:12], atol=1e-9)  # lags exact, w constant
    # translational error of the step-mean discretisation: second order in the attitude change over a step
    assert np.max(np.abs(coarse[3:6] - fine[3:6])) <= 0.05
    assert np.max(np.abs(coarse[0:3] - fine[0:3])) <= 0.01  # worst case here ~6 mm (0.6 rad, 15 m/s^2 jumps)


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
