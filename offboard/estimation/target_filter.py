"""The target's Kalman filter on the Zenoh samples, and its prediction over the planner's horizon.

Models (``estimator.target_model``):

- ``"cv"`` constant velocity, state [p, v] (6), driven by white acceleration of intensity
  ``target_process_accel_std**2`` (m^2/s^3): Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]] per axis (the continuous
  white-noise-acceleration model, exact for any dt, so the filter does not depend on the sample rate).
- ``"ca"`` constant acceleration, state [p, v, a] (9), driven by white jerk of the same intensity number
  (m^2/s^5). The prediction then curves; it suits accelerating targets and is noisier for steady ones.
- ``"imm"`` filterpy's interacting multiple model estimator over the two: a CV model (acceleration states held
  at zero) and a CA model with a stronger jerk (``imm_jerk_std``), Markov switching probability
  ``imm_switch_probability`` per update. Steady targets get the CV filter's smoothness, manoeuvres the CA's
  responsiveness; ``mode_probabilities`` says which one it believes.

Measurements: position (``estimator.position_noise_std``) and, when the sample carries it, velocity (the
target autopilot's own estimate, LOCAL_POSITION_NED vx/vy/vz; noise ``estimator.velocity_noise_std``).
Drift fit (``estimator.target_drift_window_s`` > 0): a target drifting in the wind accelerates (drag
k (w - v)), which the CV model, tuned smooth for a steady target, lags by a few cm/s, and its straight-line
prediction falls behind over the 2.5 s horizon. So when the samples carry velocity, a least-squares line through
the reported velocities of the last window gives the current velocity and acceleration, and the horizon
prediction uses those (position stays the filter's). Without velocity samples nothing changes.
Coordinated turn (``estimator.target_turn_window_s`` > 0): a target flying a curve (constant speed, constant turn
rate) leaves a straight-line (or fading-acceleration) prediction on the tangent: on a 0.8 m circle at 0.5 m/s that
is 12 cm off at 1 s and 85 cm at the horizon's 2.5 s, and the planner's cone, built on the predicted docking
points, holds the chaser outside the real one. The turn rate is the slope of a line through the heading of the
reported horizontal velocities of the window (d heading / dt = (v x a)_z / |v|^2, estimated from many samples
rather than from one noisy acceleration); it is used only where it means something: every sample of the window
at least ``target_turn_min_speed_mps``, the rate at most ``target_turn_max_rate_rad_s`` and at least
``target_turn_significance`` standard errors of the fit from zero. Then the prediction's horizontal velocity turns
at that rate (position its exact integral), and only the rest of the acceleration (the drift fit's minus the
turn's centripetal part) goes the straight-line way (fading with ``target_accel_decay_s``); otherwise nothing
changes.

Each update carries the sample's vehicle time: the filter predicts to it first, and a sample not newer than
the last one is dropped and counted. Position innovations are NIS-gated (gating.py); when the gate has
rejected ``max_consecutive_rejects`` samples in a row (a manoeuvre far outside the model, or a jump) the filter
restarts from the newest sample with the velocity of a straight-line fit through the rejected ones (and that
fit's variance), and reports ``diverging`` until a window of normal updates has passed.
"""

from __future__ import annotations

import logging
import math
from collections import deque

import numpy as np
from filterpy.kalman import IMMEstimator, KalmanFilter

from offboard.estimation.gating import FilterCounters, GatingSettings, NisMonitor, velocity_noise as _velocity_noise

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


def _cv_in_ca_blocks(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """The CV model in the 9-state layout of the IMM: acceleration reset to zero each step (tiny variance keeps
    the covariance positive definite for the mixing)."""
    f2, q2 = _cv_blocks(dt, q)
    f = np.zeros((3, 3))
    f[:2, :2] = f2
    qq = np.zeros((3, 3))
    qq[:2, :2] = q2
    qq[2, 2] = 1e-8
    return f, qq


class TargetFilter:
    """Owns the estimate of the target's motion (CV, CA or IMM, filterpy) in the shared ENU frame and vehicle time,
    with innovation gating and its counters; predicts its trajectory over the planner's horizon.

    Sees only validated samples (position, velocity, time); never the Zenoh payload, the link or the planner."""

    def __init__(
        self,
        cfg: object,
        gating: GatingSettings = GatingSettings(),
        initial_velocity_std: float = 1.0,
        initial_accel_std: float = 1.0,
        velocity_noise_std: float | None = None,
        imm_jerk_std: float = 0.5,
        imm_switch_probability: float = 0.01,
    ) -> None:
        """``cfg`` is the ``EstimatorConfig`` (target_model, target_process_accel_std, position_noise_std)."""
        self.model: str = str(cfg.target_model)  # type: ignore[attr-defined]
        if self.model not in ("cv", "ca", "imm"):
            raise ValueError(f"TargetFilter: unknown target_model {self.model!r} (expected 'cv', 'ca' or 'imm')")
        self._order = 2 if self.model == "cv" else 3  # derivatives per axis in the state
        self._q = float(cfg.target_process_accel_std) ** 2  # type: ignore[attr-defined]
        self._drift_window = float(getattr(cfg, "target_drift_window_s", 0.0) or 0.0)
        self._accel_decay = float(getattr(cfg, "target_accel_decay_s", 0.0) or 0.0)
        self._turn_window = float(getattr(cfg, "target_turn_window_s", 0.0) or 0.0)
        self._turn_min_speed = float(getattr(cfg, "target_turn_min_speed_mps", 0.2))
        self._turn_max_rate = float(getattr(cfg, "target_turn_max_rate_rad_s", 1.5))
        self._turn_significance = float(getattr(cfg, "target_turn_significance", 3.0))
        # reported velocities of the longer of the drift and turn windows; 40 Hz samples, bounded generously
        self._history_s = max(self._drift_window, self._turn_window)
        self._velocities: deque[tuple[float, np.ndarray]] = deque(maxlen=1024)
        self._drift_cache: tuple | None = None   # (window key, drift_fit result)
        self._turn_cache: tuple | None = None    # (window key, turn_rate result)
        # (block function, noise intensity) per model; one entry except for the IMM
        if self.model == "cv":
            self._models = [(_cv_blocks, self._q)]
        elif self.model == "ca":
            self._models = [(_ca_blocks, self._q)]
        else:
            self._models = [(_cv_in_ca_blocks, self._q), (_ca_blocks, float(imm_jerk_std) ** 2)]
        r_p = float(cfg.position_noise_std) ** 2  # type: ignore[attr-defined]
        r_v = _velocity_noise(cfg, velocity_noise_std) ** 2  # type: ignore[attr-defined]
        n = 3 * self._order
        # State ordering [p(3), v(3), (a(3))]: per-axis blocks are spread with kron(block, I3).
        self._h_p = np.hstack([np.eye(3), np.zeros((3, n - 3))])
        self._h_pv = np.hstack([np.eye(6), np.zeros((6, n - 6))])
        self._r_p = np.eye(3) * r_p
        self._r_pv = np.diag([r_p] * 3 + [r_v] * 3)
        self._p0 = np.diag(np.repeat([r_p, initial_velocity_std**2, initial_accel_std**2][: self._order], 3))
        self._filters = [KalmanFilter(dim_x=n, dim_z=3) for _ in self._models]
        self._kf = self._filters[0]
        self._imm: IMMEstimator | None = None
        self._switch = float(imm_switch_probability)
        self.monitor = NisMonitor(3, gating)
        self.counters = FilterCounters()
        self.initialised = False
        self.time_s: float | None = None
        self._cache: dict[float, list[tuple[np.ndarray, np.ndarray]]] = {}
        # the samples rejected in a row: if the filter is lost, it restarts from a line fitted through them
        self._rejected: deque[tuple[float, np.ndarray]] = deque(maxlen=gating.max_consecutive_rejects)

    # ---- state -----------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.initialised = False
        self.time_s = None
        self.monitor.reset()
        self._rejected.clear()
        self._velocities.clear()

    def _initialise(self, position: np.ndarray, velocity: np.ndarray | None, t: float,
                    velocity_var: float | None = None) -> None:
        x = np.zeros(3 * self._order)
        x[0:3] = position
        if velocity is not None:
            x[3:6] = velocity
        p0 = self._p0.copy()
        if velocity_var is not None:
            p0[3:6, 3:6] = np.eye(3) * velocity_var
        for f in self._filters:
            f.x = x.reshape(-1, 1).copy()
            f.P = p0.copy()
        if self.model == "imm":
            p = self._switch
            self._imm = IMMEstimator(self._filters, np.array([0.9, 0.1]), np.array([[1 - p, p], [p, 1 - p]]))
        self.time_s = t
        self.initialised = True
        self._velocities.clear()
        if velocity is not None and velocity_var is None:
            self._remember_velocity(t, velocity)

    @property
    def _est(self):
        """What holds the combined estimate: the single filter, or the IMM's mixture."""
        return self._imm if self._imm is not None else self._kf

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) at the time of the last update (ENU)."""
        x = self._est.x
        return x[0:3, 0].copy(), x[3:6, 0].copy()

    @property
    def acceleration(self) -> np.ndarray:
        return self._est.x[6:9, 0].copy() if self._order == 3 else np.zeros(3)

    @property
    def covariance(self) -> np.ndarray:
        return self._est.P.copy()

    @property
    def mode_probabilities(self) -> np.ndarray:
        """IMM: probabilities of (CV, CA); single-model filters: [1.0]."""
        return self._imm.mu.copy() if self._imm is not None else np.array([1.0])

    @property
    def diverging(self) -> bool:
        return self.monitor.diverging

    def _transition(self, dt: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """(F, Q) per model for a step of dt."""
        key = round(dt, 9)
        got = self._cache.get(key)
        if got is None:
            got = []
            for blocks, q in self._models:
                f, qq = blocks(dt, q)
                got.append((np.kron(f, np.eye(3)), np.kron(qq, np.eye(3))))
            if len(self._cache) > 256:  # irregular sample spacing: keep the cache bounded
                self._cache.clear()
            self._cache[key] = got
        return got

    # ---- filter steps ---------------------------------------------------------------------------------------
    def update(self, position: np.ndarray, velocity: np.ndarray | None = None, t: float | None = None) -> bool:
        """Fuse one sample taken at vehicle time ``t`` (s); False if it was dropped (and counted)."""
        z = np.asarray(position, dtype=float).reshape(3)
        v = None if velocity is None else np.asarray(velocity, dtype=float).reshape(3)
        if t is None or not math.isfinite(t) or not np.isfinite(z).all() or (
            v is not None and not np.isfinite(v).all()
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
        for f, (F, Q) in zip(self._filters, self._transition(dt)):
            f.F, f.Q = F, Q
        if self._imm is not None:
            self._imm.predict()
        else:
            self._kf.predict()
        self.time_s = t
        y = z.reshape(3, 1) - self._est.x[0:3]
        s = self._est.P[0:3, 0:3] + self._r_p
        nis = float((y.T @ np.linalg.solve(s, y))[0, 0])
        if not self.monitor.check(nis):
            self.counters.gated += 1
            self._rejected.append((t, z))
            if self.monitor.lost:
                v_var = None
                if v is None:
                    v, v_var = self._fit_velocity()
                log.warning("target filter lost the target (NIS %.1f): re-initialising", nis)
                self._initialise(z, v, t, v_var)
                self.monitor.recovered()
                self._rejected.clear()
                self.counters.reinitialised += 1
            return False
        self._rejected.clear()
        if v is None:
            zz, H, R = z.reshape(3, 1), self._h_p, self._r_p
        else:
            zz, H, R = np.concatenate([z, v]).reshape(6, 1), self._h_pv, self._r_pv
        for f in self._filters:
            # the IMM calls each filter's update(z) with the filter's own H/R, so set them per call
            f.H, f.R, f.dim_z = H, R, H.shape[0]
        if self._imm is not None:
            self._imm.update(zz)
        else:
            self._kf.update(zz)
        if v is not None:
            self._remember_velocity(t, v)
        self.counters.updates += 1
        return True

    def _remember_velocity(self, t: float, v: np.ndarray) -> None:
        if self._history_s <= 0.0:
            return
        self._velocities.append((t, v.copy()))
        while self._velocities and self._velocities[0][0] < t - self._history_s:
            self._velocities.popleft()

    def _window(self, span_s: float) -> list[tuple[float, np.ndarray]]:
        """The remembered (time, velocity) samples of the last ``span_s`` up to the newest (as the history is kept:
        with one window, all of it)."""
        start = self._velocities[-1][0] - span_s
        return [tv for tv in self._velocities if tv[0] >= start]

    def drift_fit(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(velocity at the last update, acceleration) from the line through the reported velocities of the drift
        window; None when the fit is off or the window holds too few samples (under half its span)."""
        fit = self._drift_fit_shared()
        return None if fit is None else (fit[0].copy(), fit[1].copy())

    def _drift_fit_shared(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``drift_fit`` without the copies: the cached arrays themselves, for callers that only read them."""
        if self._drift_window <= 0.0 or len(self._velocities) < 5 or self.time_s is None:
            return None
        # one fit per window: the planner's prediction and the companion's checks ask several times per sample
        key = (self.time_s, self._velocities[0][0], len(self._velocities))
        if self._drift_cache is not None and self._drift_cache[0] == key:
            return self._drift_cache[1]
        window = self._window(self._drift_window)
        ts = np.fromiter((t for t, _ in window), float, len(window)) - self.time_s
        if len(window) < 5 or -ts[0] < 0.5 * self._drift_window:
            self._drift_cache = (key, None)
            return None
        vs = np.array([v for _, v in window])
        tc = ts - ts.mean()
        a = (tc @ (vs - vs.mean(axis=0))) / float(tc @ tc)
        v0 = vs.mean(axis=0) - a * ts.mean()
        self._drift_cache = (key, (v0, a))
        return v0, a

    def turn_rate(self) -> float | None:
        """The target's turn rate (rad/s, positive counter-clockwise seen from above: about ENU up) from the heading
        of its reported horizontal velocities over the turn window; None when the turn model is off, the window
        holds too few samples (under half its span), the target is too slow for its heading to mean anything, or
        the rate is implausible or not significant (module docstring): the prediction is then the straight one."""
        if self._turn_window <= 0.0 or len(self._velocities) < 5 or self.time_s is None:
            return None
        key = (self.time_s, self._velocities[0][0], len(self._velocities))
        if self._turn_cache is not None and self._turn_cache[0] == key:
            return self._turn_cache[1]
        self._turn_cache = (key, self._fit_turn_rate())
        return self._turn_cache[1]

    def _fit_turn_rate(self) -> float | None:
        window = self._window(self._turn_window)
        if len(window) < 5:
            return None
        ts = np.fromiter((t for t, _ in window), float, len(window)) - self.time_s  # type: ignore[operator]
        if -ts[0] < 0.5 * self._turn_window:
            return None
        vh = np.array([v[:2] for _, v in window])
        if float(np.min(np.hypot(vh[:, 0], vh[:, 1]))) < self._turn_min_speed:
            return None
        heading = np.unwrap(np.arctan2(vh[:, 1], vh[:, 0]))
        tc = ts - ts.mean()
        sxx = float(tc @ tc)
        rate = float(tc @ (heading - heading.mean())) / sxx
        residual = heading - heading.mean() - rate * tc
        # standard error of the slope from the residuals (the turbulence's heading wobble, not the sensor's noise)
        se = math.sqrt(float(residual @ residual) / max(len(ts) - 2, 1) / sxx)
        if abs(rate) > self._turn_max_rate or abs(rate) < max(self._turn_significance * se, 1e-6):
            return None
        return rate

    def _fit_velocity(self) -> tuple[np.ndarray | None, float | None]:
        """Least-squares velocity through the rejected samples and its variance (None if too few)."""
        if len(self._rejected) < 3:
            return None, None
        ts = np.array([t for t, _ in self._rejected])
        zs = np.array([z for _, z in self._rejected])
        tc = ts - ts.mean()
        denom = float(tc @ tc)
        if denom <= 0.0:
            return None, None
        # slope variance of a straight-line fit; doubled because the target was manoeuvring, not on a line
        return (tc @ (zs - zs.mean(axis=0))) / denom, 2.0 * float(self._r_p[0, 0]) / denom

    def predict_trajectory(self, t0: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Predicted (positions (n+1, 3), velocities (n+1, 3)) at t0, t0 + dt, ..., t0 + n dt (closed form).

        t0 may lie after the last update (the planner runs at its own time); the model is extrapolated.
        """
        if not self.initialised:
            raise RuntimeError("TargetFilter.predict_trajectory: no sample yet")
        if not (math.isfinite(t0) and math.isfinite(dt) and dt > 0 and n >= 0):
            raise ValueError(f"TargetFilter.predict_trajectory: bad arguments t0={t0} dt={dt} n={n}")
        tau = (t0 - self.time_s) + dt * np.arange(n + 1)  # type: ignore[operator]
        # read-only views of the state and the cached fit (every result below is a new array; the turn copies a
        # before changing it): the copies state() and drift_fit() make for their callers are not needed here
        x = self._est.x
        p, v = x[0:3, 0], x[3:6, 0]
        a = self.acceleration
        fit = self._drift_fit_shared()
        if fit is not None:
            v, a = fit
        tt = tau[:, None]
        rate = self.turn_rate()
        turn_p = turn_v = None
        if rate is not None:
            # coordinated turn: the horizontal velocity rotates at ``rate``; what of the acceleration is not the
            # turn's centripetal part (rate z x v) goes on as below. Position: the exact integral of the rotation.
            a = a.copy()
            a[0] += rate * v[1]
            a[1] -= rate * v[0]
            c, s_ = np.cos(rate * tau), np.sin(rate * tau)
            turn_p = np.column_stack([(s_ * v[0] - (1.0 - c) * v[1]) / rate,
                                      ((1.0 - c) * v[0] + s_ * v[1]) / rate, v[2] * tau])
            turn_v = np.column_stack([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1], np.full(len(tau), v[2])])
        # the straight-line part: the velocity (unless the turn carries it) and the acceleration
        lin_p = v * tt if turn_p is None else turn_p
        lin_v = v if turn_v is None else turn_v   # v broadcasts over the knots in the sums below, as before
        if self._accel_decay > 0.0:
            # a(t) = a exp(-t / T): the acceleration of a vehicle that holds its own position is a transient, not
            # a trend; integrated exactly: v + a T (1 - e), p + v t + a T (t - T (1 - e)), e = exp(-t / T)
            T = self._accel_decay
            grow = T * (1.0 - np.exp(-np.maximum(tt, 0.0) / T))
            return p + lin_p + a * T * (tt - grow), lin_v + a * grow
        positions = p + lin_p + 0.5 * a * tt * tt
        velocities = lin_v + a * tt
        return positions, velocities
