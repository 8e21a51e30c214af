"""The target's Kalman filter on the Zenoh samples, and its prediction over the planner's horizon.

Models (``estimator.target_model``):

- ``"cv"`` constant velocity, state [p, v] (6), driven by white acceleration of intensity
  ``target_process_accel_std**2`` (m^2/s^3): Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis (the continuous
  white-noise-acceleration model, exact for any dt, so the filter does not depend on the sample rate).
- ``"ca"`` constant acceleration, state [p, v, a] (9), driven by white jerk of the same intensity number
  (m^2/s^5). The prediction then curves; it suits accelerating targets and is noisier for steady ones.

Measurements: position (``estimator.position_noise_std``) and, when the sample carries it, velocity (the
target autopilot's own estimate, LOCAL_POSITION_NED vx/vy/vz; noise defaults to the same number in m/s).
Each update carries the sample's vehicle time: the filter predicts to it first, and a sample not newer than
the last one is dropped and counted. Position innovations are NIS-gated (gating.py).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from filterpy.kalman import KalmanFilter

from offboard.estimation.gating import FilterCounters, GatingSettings, NisMonitor

log = logging.getLogger(__name__)


def _cv_blocks(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    f = np.array([[1.0, dt], [0.0, 1.0]])
    qq = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    return f, qq


def _ca_blocks(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    f = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    qq = q * np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    return f, qq


class TargetFilter:
    def __init__(
        self,
        cfg: object,
        gating: GatingSettings = GatingSettings(),
        initial_velocity_std: float = 1.0,
        initial_accel_std: float = 1.0,
        velocity_noise_std: float | None = None,
    ) -> None:
        """``cfg`` is the ``EstimatorConfig`` (target_model, target_process_accel_std, position_noise_std)."""
        self.model: str = str(cfg.target_model)  # type: ignore[attr-defined]
        if self.model not in ("cv", "ca"):
            raise ValueError(f"TargetFilter: unknown target_model {self.model!r} (expected 'cv' or 'ca')")
        self._order = 2 if self.model == "cv" else 3  # derivatives per axis in the state
        self._blocks = _cv_blocks if self.model == "cv" else _ca_blocks
        self._q = float(cfg.target_process_accel_std) ** 2  # type: ignore[attr-defined]
        r_p = float(cfg.position_noise_std) ** 2  # type: ignore[attr-defined]
        r_v = (float(cfg.position_noise_std) if velocity_noise_std is None else velocity_noise_std) ** 2  # type: ignore[attr-defined]
        n = 3 * self._order
        # State ordering [p(3), v(3), (a(3))]: per-axis blocks are spread with kron(block, I3).
        self._h_p = np.hstack([np.eye(3), np.zeros((3, n - 3))])
        self._h_pv = np.hstack([np.eye(6), np.zeros((6, n - 6))])
        self._r_p = np.eye(3) * r_p
        self._r_pv = np.diag([r_p] * 3 + [r_v] * 3)
        self._p0 = np.diag(np.repeat([r_p, initial_velocity_std**2, initial_accel_std**2][: self._order], 3))
        self._kf = KalmanFilter(dim_x=n, dim_z=3)
        self._kf.H = self._h_p
        self._kf.R = self._r_p
        self.monitor = NisMonitor(3, gating)
        self.counters = FilterCounters()
        self.initialised = False
        self.time_s: float | None = None
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    # ---- state -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.initialised = False
        self.time_s = None
        self.monitor.reset()

    def _initialise(self, position: np.ndarray, velocity: np.ndarray | None, t: float) -> None:
        x = np.zeros(3 * self._order)
        x[0:3] = position
        if velocity is not None:
            x[3:6] = velocity
        self._kf.x = x.reshape(-1, 1)
        self._kf.P = self._p0.copy()
        self.time_s = t
        self.initialised = True

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) at the time of the last update (ENU)."""
        return self._kf.x[0:3, 0].copy(), self._kf.x[3:6, 0].copy()

    @property
    def acceleration(self) -> np.ndarray:
        return self._kf.x[6:9, 0].copy() if self._order == 3 else np.zeros(3)

    @property
    def covariance(self) -> np.ndarray:
        return self._kf.P.copy()

    @property
    def diverging(self) -> bool:
        return self.monitor.diverging

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(dt, 9)
        got = self._cache.get(key)
        if got is None:
            f, q = self._blocks(dt, self._q)
            got = (np.kron(f, np.eye(3)), np.kron(q, np.eye(3)))
            if len(self._cache) > 256:  # irregular sample spacing: keep the cache bounded
                self._cache.clear()
            self._cache[key] = got
        return got

    # ---- filter steps ---------------------------------------------------------------------------------------
    def update(self, position: np.ndarray, velocity: np.ndarray | None = None, t: float | None = None) -> bool:
        """Fuse one sample taken at vehicle time ``t`` (s); False if it was dropped (and counted)."""
        z = np.asarray(position, dtype=float).reshape(3)
        v = None if velocity is None else np.asarray(velocity, dtype=float).reshape(3)
        if t is None or not math.isfinite(t) or not np.all(np.isfinite(z)) or (
            v is not None and not np.all(np.isfinite(v))
        ):
            self.counters.non_finite += 1
            return False
        if not self.initialised:
            self._initialise(z, v, t)
            self.counters.updates += 1
            return True
        dt = t - self.time_s  # type: ignore[operator]
        if dt <= 0.0:
            self.counters.out_of_order += 1
            return False
        F, Q = self._transition(dt)
        self._kf.predict(F=F, Q=Q)
        self.time_s = t
        y = z.reshape(3, 1) - self._kf.x[0:3]
        s = self._kf.P[0:3, 0:3] + self._r_p
        nis = float((y.T @ np.linalg.solve(s, y))[0, 0])
        if not self.monitor.check(nis):
            self.counters.gated += 1
            if self.monitor.lost:
                log.warning("target filter lost the target (NIS %.1f): re-initialising", nis)
                self._initialise(z, v, t)
                self.monitor.recovered()
                self.counters.reinitialised += 1
            return False
        if v is None:
            self._kf.update(z.reshape(3, 1), R=self._r_p, H=self._h_p)
        else:
            self._kf.update(np.concatenate([z, v]).reshape(6, 1), R=self._r_pv, H=self._h_pv)
        self.counters.updates += 1
        return True

    def predict_trajectory(self, t0: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (positions (n+1, 3), velocities (n+1, 3)) at t0, t0 + dt, ..., t0 + n dt (closed form).

        t0 may lie after the last update (the planner runs at its own time); the model is extrapolated.
        """
        if not self.initialised:
            raise RuntimeError("TargetFilter.predict_trajectory: no sample yet")
        if not (math.isfinite(t0) and math.isfinite(dt) and dt > 0 and n >= 0):
            raise ValueError(f"TargetFilter.predict_trajectory: bad arguments t0={t0} dt={dt} n={n}")
        tau = (t0 - self.time_s) + dt * np.arange(n + 1)  # type: ignore[operator]
        p, v = self.state()
        a = self.acceleration
        tt = tau[:, None]
        positions = p + v * tt + 0.5 * a * tt * tt
        velocities = v + a * tt
        return positions, velocities
