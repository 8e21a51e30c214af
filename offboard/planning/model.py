"""Reduced-order chaser model of the paper (eq. 2-4), its analytic Jacobians and the discretisation the SCP uses.

State ``x = [p(3), v(3), phi, theta, a_T, w(3)]`` (world ENU), input ``u = [phi_cmd, theta_cmd, a_cmd]``.
Thrust direction in world ``d(phi, theta) = [sin(theta), -sin(phi) cos(theta), cos(phi) cos(theta)]``
(positive pitch accelerates +x, positive roll -y), independent of yaw.

How ``w`` enters
    ``w`` is a *disturbance acceleration* (m/s^2), not a wind velocity: ``dv/dt = a_T d - g e3 + w``. It is what
    the chaser's Kalman filter estimates as the unexplained part of the measured acceleration (wind drag, thrust
    model error), so no drag coefficient is needed in the planner. Over a prediction horizon it is held constant
    (``dw/dt = 0``, the paper's "piecewise constant over each NMPC horizon"); the SCP therefore carries no
    decision variables or rows for it: it is a known constant in the velocity update.

How the actuator lags are discretised
    ``dphi/dt = (phi_cmd - phi)/tau_rp`` etc. are linear; with the command held over a step (zero-order hold)
    their exact solution is ``s_{k+1} = alpha s_k + (1 - alpha) u_k`` with ``alpha = exp(-dt/tau)``. This is
    exact and stable for any dt/tau (forward Euler would need dt/tau < 2 and is inaccurate near dt = tau).
    The translational part uses the step-mean of the lag states, again exact for the linear lag:
    ``m = u + beta (s_k - u)``, ``beta = (tau/dt)(1 - alpha)``, and ``acc_k = m_aT d(m_phi, m_theta) - g e3 + w``,
    ``v_{k+1} = v_k + dt acc_k``, ``p_{k+1} = p_k + dt v_k + dt^2/2 acc_k`` (equivalently
    ``p_{k+1} = p_k + dt (v_k + v_{k+1})/2``, which is how the SCP writes it: a linear, exact row).
    The only nonlinearity of the discrete map is ``acc_k`` as a function of ``m``, i.e. of ``(s_k, u_k)``;
    that is where the SCP puts its virtual control.

Everything here is vectorised over a leading knot axis: ``x`` may be ``(12,)`` or ``(K, 12)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NX = 12
NU = 3
P = slice(0, 3)
V = slice(3, 6)
S = slice(6, 9)  # lag states: roll, pitch, a_T
W = slice(9, 12)


def _stacked(*parts: np.ndarray) -> np.ndarray:
    """np.stack(parts, axis=-1) for a few same-shape parts, written into one array (the SCP loop calls this
    thousands of times a trial on 10-element arrays, where np.stack's generality costs more than the copy)."""
    first = parts[0]
    out = np.empty(np.shape(first) + (len(parts),), dtype=np.result_type(*parts))
    for i, part in enumerate(parts):
        out[..., i] = part
    return out


def thrust_direction(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """d(phi, theta), shape (..., 3)."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    return _stacked(st, -sp * ct, cp * ct)


def thrust_direction_jacobian(phi: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dd/dphi, dd/dtheta), each shape (..., 3)."""
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    zero = np.zeros_like(sp)
    return _stacked(zero, -cp * ct, -sp * ct), _stacked(ct, sp * st, -cp * st)


@dataclass(frozen=True)
class ReducedModel:
    gravity: float
    tau_rp: float
    tau_t: float
    dt: float
    alpha: np.ndarray = field(init=False, repr=False)  # per lag channel, exp(-dt/tau)
    beta: np.ndarray = field(init=False, repr=False)  # step-mean weight of the lag state
    _kernels: dict = field(init=False, repr=False, compare=False, default_factory=dict)  # rollout kernels by n

    def __post_init__(self) -> None:
        tau = np.array([self.tau_rp, self.tau_rp, self.tau_t])
        alpha = np.exp(-self.dt / tau)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "beta", tau / self.dt * (1.0 - alpha))
        for arr in (self.alpha, self.beta):
            arr.setflags(write=False)

    # ---------------------------------------------------------------- continuous time (paper eq. 2-4)
    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        out = np.zeros(np.broadcast_shapes(x.shape[:-1], u.shape[:-1]) + (NX,))
        out[..., P] = x[..., V]
        out[..., V] = x[..., 8, None] * thrust_direction(x[..., 6], x[..., 7]) + x[..., W]
        out[..., 5] -= self.gravity
        out[..., 6] = (u[..., 0] - x[..., 6]) / self.tau_rp
        out[..., 7] = (u[..., 1] - x[..., 7]) / self.tau_rp
        out[..., 8] = (u[..., 2] - x[..., 8]) / self.tau_t
        return out

    def f_jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic (df/dx, df/du), shapes (..., 12, 12) and (..., 12, 3)."""
        x = np.asarray(x, float)
        lead = x.shape[:-1]
        A = np.zeros(lead + (NX, NX))
        B = np.zeros(lead + (NX, NU))
        A[..., 0, 3] = A[..., 1, 4] = A[..., 2, 5] = 1.0
        dphi, dtheta = thrust_direction_jacobian(x[..., 6], x[..., 7])
        A[..., V, 6] = x[..., 8, None] * dphi
        A[..., V, 7] = x[..., 8, None] * dtheta
        A[..., V, 8] = thrust_direction(x[..., 6], x[..., 7])
        A[..., 3, 9] = A[..., 4, 10] = A[..., 5, 11] = 1.0
        A[..., 6, 6] = A[..., 7, 7] = -1.0 / self.tau_rp
        A[..., 8, 8] = -1.0 / self.tau_t
        B[..., 6, 0] = B[..., 7, 1] = 1.0 / self.tau_rp
        B[..., 8, 2] = 1.0 / self.tau_t
        return A, B

    def rk4_step(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """One classical Runge-Kutta step of the continuous model (the 'truth' of reduced-model simulations)."""
        k1 = self.f(x, u)
        k2 = self.f(x + 0.5 * h * k1, u)
        k3 = self.f(x + 0.5 * h * k2, u)
        k4 = self.f(x + h * k3, u)
        return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    # ---------------------------------------------------------------- discrete map used by the SCP
    def step_mean(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Step-mean of the lag states [phi, theta, a_T] under a held command."""
        return u + self.beta * (s - u)

    def acceleration(self, m: np.ndarray, w: np.ndarray) -> np.ndarray:
        acc = m[..., 2, None] * thrust_direction(m[..., 0], m[..., 1]) + w
        acc[..., 2] -= self.gravity
        return acc

    def acceleration_and_jacobian(self, m: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(acceleration(m, w), acceleration_jacobian(m))`` with the four sines and cosines taken once instead
        of three times (the SCP's assemble needs both at the same step means): the same expressions on the same
        values, so bit-identical to the two calls (a unit test checks that)."""
        phi, theta, a_t = m[..., 0], m[..., 1], m[..., 2, None]
        sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        d = _stacked(st, -sp * ct, cp * ct)                                    # thrust_direction
        dphi = _stacked(np.zeros_like(sp), -cp * ct, -sp * ct)                 # thrust_direction_jacobian
        dtheta = _stacked(ct, sp * st, -cp * st)
        acc = a_t * d + w
        acc[..., 2] -= self.gravity
        return acc, _stacked(a_t * dphi, a_t * dtheta, d)

    def acceleration_jacobian(self, m: np.ndarray) -> np.ndarray:
        """d acc / d m, shape (..., 3, 3) (columns: phi, theta, a_T)."""
        dphi, dtheta = thrust_direction_jacobian(m[..., 0], m[..., 1])
        d = thrust_direction(m[..., 0], m[..., 1])
        return _stacked(m[..., 2, None] * dphi, m[..., 2, None] * dtheta, d)

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        acc = self.acceleration(self.step_mean(x[..., S], u), x[..., W])
        out = np.array(x, copy=True)
        out[..., P] = x[..., P] + self.dt * x[..., V] + 0.5 * self.dt**2 * acc
        out[..., V] = x[..., V] + self.dt * acc
        out[..., S] = self.alpha * x[..., S] + (1.0 - self.alpha) * u
        return out

    def step_jacobians(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Analytic (dF/dx, dF/du) of the discrete map, shapes (..., 12, 12) and (..., 12, 3)."""
        x = np.asarray(x, float)
        u = np.asarray(u, float)
        lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        dt = self.dt
        J = self.acceleration_jacobian(self.step_mean(x[..., S], u))  # (..., 3, 3)
        Jm_s = J * self.beta  # d acc / d s (column scaling)
        Jm_u = J * (1.0 - self.beta)
        Ad = np.zeros(lead + (NX, NX))
        Bd = np.zeros(lead + (NX, NU))
        eye3 = np.eye(3)
        Ad[..., P, P] = eye3
        Ad[..., P, V] = dt * eye3
        Ad[..., P, S] = 0.5 * dt**2 * Jm_s
        Ad[..., P, W] = 0.5 * dt**2 * eye3
        Ad[..., V, V] = eye3
        Ad[..., V, S] = dt * Jm_s
        Ad[..., V, W] = dt * eye3
        Ad[..., S, S] = np.diag(self.alpha)
        Ad[..., W, W] = eye3
        Bd[..., P, :] = 0.5 * dt**2 * Jm_u
        Bd[..., V, :] = dt * Jm_u
        Bd[..., S, :] = np.diag(1.0 - self.alpha)
        return Ad, Bd

    def _rollout_kernel(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """alpha^k (n+1, 3) and the lower-triangular lag convolution (n, n, 3), built once per horizon length."""
        cached = self._kernels.get(n)
        if cached is None:
            powers = self.alpha[None, :] ** np.arange(n + 1)[:, None]
            # s_k = alpha^k s_0 + sum_{j<k} alpha^(k-1-j) (1-alpha) u_j, as a lower-triangular convolution
            lag = np.arange(n)[:, None] - np.arange(n)[None, :]  # k-1-j for row k-1
            kernel = np.where((lag >= 0)[:, :, None], self.alpha ** np.maximum(lag, 0)[:, :, None], 0.0)
            cached = (powers, kernel * (1.0 - self.alpha))
            self._kernels[n] = cached
        return cached

    def rollout(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """States (N+1, 12) from x0 under inputs (N, 3); the lag part in closed form, no Python loop over knots."""
        x0 = np.asarray(x0, float)
        inputs = np.asarray(inputs, float)
        n = inputs.shape[0]
        X = np.empty((n + 1, NX))
        X[0] = x0
        powers, kernel = self._rollout_kernel(n)
        X[0:, S] = powers * x0[S]
        X[1:, S] += np.einsum("kjc,jc->kc", kernel, inputs)
        acc = self.acceleration(self.step_mean(X[:-1, S], inputs), x0[W])  # w broadcasts over the knots
        X[:, W] = x0[W]
        X[0, V] = x0[V]
        X[1:, V] = x0[V] + self.dt * np.cumsum(acc, axis=0)
        dp = self.dt * X[:-1, V] + 0.5 * self.dt**2 * acc
        X[0, P] = x0[P]
        X[1:, P] = x0[P] + np.cumsum(dp, axis=0)
        return X
