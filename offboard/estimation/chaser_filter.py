"""The chaser's Kalman filter on [p, v, w] (9 states, world ENU) from noisy position telemetry.

Model (the paper's reduced model with the wind state): p_dot = v, v_dot = a_cmd + w, w_dot = white noise,
where ``a_cmd`` is the acceleration the commanded attitude and thrust produce *including gravity*
(a_T * R e3 - g e3, from the modelled thrust and the measured attitude) and ``w`` is the disturbance
acceleration (m/s^2) that the planner holds constant over its horizon. Choosing w as an acceleration (not a wind
velocity acting through drag) keeps the model linear and makes w absorb every unmodelled force: drag, thrust
mismatch, a wrong hover thrust.

Process covariance: Table I's diag(0.05 I3, 0.2 I3, 0.5 I3) is read as a continuous-time noise intensity per
second for p, v and w, so Q = diag(...) * dt, which keeps the filter's behaviour independent of the telemetry
rate. Measurement noise: ``estimator.position_noise_std``. Measurements are gated on the NIS (see gating.py).
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numpy import dot
from filterpy.kalman import KalmanFilter

from offboard.estimation.gating import FilterCounters, GatingSettings, NisMonitor, velocity_noise as _velocity_noise

log = logging.getLogger(__name__)

_I3 = np.eye(3)
_I9 = np.eye(9)
_Z3 = np.zeros((3, 3))
_H = np.hstack([_I3, _Z3, _Z3])
_H_PV = np.vstack([np.hstack([_I3, _Z3, _Z3]), np.hstack([_Z3, _I3, _Z3])])


class ChaserFilter:
    """Estimate of the chaser's position, velocity and disturbance acceleration.

    ``predict(dt, accel_world)`` then ``update(position)`` per telemetry sample. The filter initialises itself on
    the first finite measurement; ``reset()`` forgets everything (e.g. after a vehicle reboot).
    """

    def __init__(
        self,
        cfg: object,
        gating: GatingSettings = GatingSettings(),
        initial_velocity_std: float = 1.0,
        initial_disturbance_std: float = 1.0,
        velocity_noise_std: float | None = None,
    ) -> None:
        """``cfg`` is the ``EstimatorConfig`` (chaser_process_cov, position_noise_std, velocity_noise_std; the
        velocity noise is only used when ``update`` gets a velocity)."""
        q_p, q_v, q_w = (float(x) for x in cfg.chaser_process_cov)  # type: ignore[attr-defined]
        self._q_diag = np.repeat([q_p, q_v, q_w], 3)
        self._r = float(cfg.position_noise_std) ** 2  # type: ignore[attr-defined]
        self._r_v = _velocity_noise(cfg, velocity_noise_std) ** 2  # type: ignore[attr-defined]
        self._p0_diag = np.repeat([self._r, initial_velocity_std**2, initial_disturbance_std**2], 3)
        self._kf = KalmanFilter(dim_x=9, dim_z=3)
        self._kf.H = _H.copy()
        self._kf.R = _I3 * self._r
        self._R_pv = np.diag([self._r] * 3 + [self._r_v] * 3)   # with a velocity measurement (read-only, shared)
        self._R_pv.setflags(write=False)
        self._gating = gating
        self.monitor = NisMonitor(3, gating)
        self.counters = FilterCounters()
        self.initialised = False
        self._cached_dt: float | None = None
        self._by_dt: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._F = np.eye(9)
        self._B = np.zeros((9, 3))
        self._Q = np.zeros((9, 9))

    # ---- state ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.initialised = False
        self.monitor.reset()

    def initialise(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        x = np.zeros(9)
        x[0:3] = position
        if velocity is not None:
            x[3:6] = velocity
        self._kf.x = x.reshape(9, 1)
        self._kf.P = np.diag(self._p0_diag)
        self.initialised = True

    @property
    def position(self) -> np.ndarray:
        return self._kf.x[0:3, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._kf.x[3:6, 0].copy()

    @property
    def disturbance(self) -> np.ndarray:
        """Estimated disturbance acceleration w (m/s^2), world ENU."""
        return self._kf.x[6:9, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        return self._kf.P.copy()

    @property
    def diverging(self) -> bool:
        return self.monitor.diverging

    @property
    def last_nis(self) -> float | None:
        return self.monitor.last_nis

    # ---- filter steps ---------------------------------------------------------------------------------------
    def _matrices(self, dt: float) -> None:
        if dt == self._cached_dt:
            return
        # the telemetry's millisecond stamps give a few distinct steps (19, 20, 21 ms ...): each one's matrices
        # are built once (a pure function of dt; the cache is bounded)
        cached = self._by_dt.get(dt)
        if cached is None:
            h = 0.5 * dt * dt
            cached = (np.block([[_I3, dt * _I3, h * _I3], [_Z3, _I3, dt * _I3], [_Z3, _Z3, _I3]]),
                      np.vstack([h * _I3, dt * _I3, _Z3]), np.diag(self._q_diag * dt))
            for m in cached:
                m.setflags(write=False)         # shared by every step of this dt
            if len(self._by_dt) >= 64:
                self._by_dt.clear()
            self._by_dt[dt] = cached
        self._F, self._B, self._Q = cached
        self._cached_dt = dt

    def predict(self, dt: float, accel_world: np.ndarray) -> None:
        """Propagate by ``dt`` seconds under the commanded acceleration (ENU, m/s^2, gravity included).

        dt == 0 and an uninitialised filter are no-ops; a negative or non-finite dt, or a non-finite
        acceleration, is refused with ValueError (the caller's bug, never silently integrated).
        """
        dt = float(dt)
        if not math.isfinite(dt) or dt < 0.0:
            raise ValueError(f"ChaserFilter.predict: dt must be finite and >= 0 (got {dt})")
        a = np.asarray(accel_world, dtype=float).reshape(3)
        if not np.isfinite(a).all():
            raise ValueError(f"ChaserFilter.predict: acceleration is not finite ({a})")
        if dt == 0.0 or not self.initialised:
            return
        self._matrices(dt)
        # filterpy's KalmanFilter.predict(u, B, F, Q), its arithmetic in its order (alpha 1: the product by 1.0 is
        # exact), without its prior copies nobody reads: ~3x cheaper at 50 Hz
        kf, F = self._kf, self._F
        kf.x = dot(F, kf.x) + dot(self._B, a.reshape(3, 1))
        kf.P = dot(dot(F, kf.P), F.T) + self._Q

    def update(self, position: np.ndarray, velocity: np.ndarray | None = None) -> bool:
        """Correct with a position (and optionally velocity) measurement; False if it was dropped.

        Non-finite measurements are dropped and counted; outliers beyond the NIS gate are dropped and counted;
        after too many in a row the filter re-initialises at the measurement and reports ``diverging`` until a
        window of normal updates has passed.
        """
        z = np.asarray(position, dtype=float).reshape(3)
        v = None if velocity is None else np.asarray(velocity, dtype=float).reshape(3)
        if not np.isfinite(z).all() or (v is not None and not np.isfinite(v).all()):
            self.counters.non_finite += 1
            return False
        if not self.initialised:
            self.initialise(z, v)
            self.counters.updates += 1
            return True
        if v is None:
            H, zz, R = _H, z.reshape(3, 1), self._kf.R
        else:
            H, zz, R = _H_PV, np.concatenate([z, v]).reshape(6, 1), self._R_pv
        # Gate on the position innovation only: the monitor's chi-square has 3 degrees of freedom.
        y = z.reshape(3, 1) - self._kf.x[0:3]
        s = self._kf.P[0:3, 0:3] + self._kf.R
        nis = float((y.T @ np.linalg.solve(s, y))[0, 0])
        if not self.monitor.check(nis):
            self.counters.gated += 1
            if self.monitor.lost:
                log.warning("chaser filter lost the vehicle (NIS %.1f > %.1f x%d): re-initialising",
                            nis, self.monitor.gate, self.monitor.consecutive_rejects)
                self.initialise(z, v if v is not None else self.velocity)
                self.monitor.recovered()
                self.counters.reinitialised += 1
            return False
        self._kf_update(zz, R, H)
        self.counters.updates += 1
        return True

    def _kf_update(self, z: np.ndarray, R: np.ndarray, H: np.ndarray) -> None:
        """filterpy's KalmanFilter.update(z, R, H) (Joseph form), its arithmetic in its order, without the deep
        copy of z and the posterior copies nobody reads."""
        kf = self._kf
        x, P = kf.x, kf.P
        y = z - dot(H, x)
        PHT = dot(P, H.T)
        S = dot(H, PHT) + R
        K = dot(PHT, np.linalg.inv(S))
        kf.x = x + dot(K, y)
        I_KH = _I9 - dot(K, H)
        kf.P = dot(dot(I_KH, P), I_KH.T) + dot(dot(K, R), K.T)
