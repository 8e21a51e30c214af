"""The target's position and velocity relative to the chaser, tracked from a docking camera.

Why: each vehicle's reported estimate carries its own errors: a slowly wandering bias (independent on the two
vehicles, several centimetres apart) and white noise per message. The relative position the chaser computes from
the two estimates is then off by the biases' difference, about the docking cone's width at capture height, and
noisy by a centimetre or two after filtering, which the final approach turns into attitude chatter. A camera on the
chaser that sees a fiducial on the target measures the relative position directly, to millimetres at docking range
(LANDING_TARGET, body FRD, rotated to the world with the chaser's attitude estimate).

The track: per world axis a constant-velocity Kalman filter of (r, r') with white relative acceleration
(``accel_std``), on the vehicles' truth time axis (a detection is stamped with its exposure; an estimate's stamp
runs ``telemetry_latency_s`` behind the state it carries). It fuses
- the camera's relative positions, noise ``sensor_noise_m + sensor_noise_per_m * range`` per axis, gated at
  ``gate_sigma`` (a false detection must not move the docking point; rejections are counted), and
- the relative velocity of the two vehicles' estimates (the target's reported velocity, or its filter's, minus the
  chaser filter's; ``target_velocity``), noise ``velocity_noise_mps``: the
  camera alone would give a relative velocity too noisy for a 5 cm/s capture; the vehicles' velocity biases
  (0.01 m/s each in configs/realistic.toml) are a fifth of that.
Measurements are fused in time order: the camera's latency is longer than the telemetry's, so velocity
measurements wait in a queue until a detection at least as late has arrived. No detection for ``max_age_s``: the
track is lost (and restarts at the next detection); the chaser then plans on the estimates alone.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from offboard.config import RelativeTrackConfig

__all__ = ["RelativeTrack", "RelativeTrackCounters"]


@dataclass
class RelativeTrackCounters:
    detections: int = 0
    rejected: int = 0   # beyond the gate, or not finite
    stale: int = 0      # older than what the track has already fused
    restarts: int = 0   # the track (re)started from a detection


class RelativeTrack:
    def __init__(self, cfg: RelativeTrackConfig) -> None:
        self.cfg = cfg
        self.counters = RelativeTrackCounters()
        # the velocity measurement's bias: a first-order Gauss-Markov process of std sigma_b and time constant tau
        self._bias_var = cfg.velocity_bias_std ** 2
        self._bias_tau = cfg.velocity_bias_tau_s
        self.reset()

    def reset(self) -> None:
        # per world axis (r, r', b), b the velocity measurement's bias; one covariance (3x3, rows of floats) for the
        # three axes: same noise, same updates. Python floats: a handful of 3x3 operations per measurement, where
        # numpy's per-call cost would dominate
        self._r: list[float] | None = None
        self._v = [0.0, 0.0, 0.0]
        self._b = [0.0, 0.0, 0.0]
        self._p = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._t = -math.inf                 # truth time of the state
        self._last_detection = -math.inf
        self._velocities: deque = deque(maxlen=64)   # (time, relative velocity) waiting for a later detection
        self._reference: tuple[float, list[float]] | None = None   # the newest velocity measurement taken off the queue

    @property
    def velocity_bias(self) -> tuple[float, float, float]:
        """The estimated bias of the estimates' relative velocity, per world axis, m/s."""
        return (self._b[0], self._b[1], self._b[2])

    def active(self, t: float) -> bool:
        """A detection was fused within ``max_age_s`` of truth time t."""
        return self._r is not None and t - self._last_detection <= self.cfg.max_age_s

    def _predict(self, t: float) -> None:
        dt = t - self._t
        if dt <= 0:
            return
        q = self.cfg.accel_std ** 2
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self._p
        # F P F^T + Q, F = [[1, dt, 0], [0, 1, 0], [0, 0, phi]], Q: white acceleration (dt^4/4, dt^3/2, dt^2) q on
        # (r, r') and the Gauss-Markov bias's sigma_b^2 (1 - phi^2)
        phi = math.exp(-dt / self._bias_tau)
        a00 = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt ** 4 / 4.0
        a01 = p01 + dt * p11 + q * dt ** 3 / 2.0
        a02 = phi * (p02 + dt * p12)
        a11 = p11 + q * dt * dt
        a12 = phi * p12
        a22 = phi * phi * p22 + self._bias_var * (1.0 - phi * phi)
        self._p = ((a00, a01, a02), (a01, a11, a12), (a02, a12, a22))
        r, v = self._r, self._v
        self._r = [r[0] + dt * v[0], r[1] + dt * v[1], r[2] + dt * v[2]]
        self._b = [phi * b for b in self._b]
        self._t = t

    def _update(self, row: int, z, noise: float) -> None:
        """Scalar-measurement update on every axis: row 0 a position (H = [1, 0, 0]), row 1 a velocity
        measurement (H = [0, 1, 1]: the relative velocity plus the estimates' bias)."""
        p = self._p
        ph = (p[0][0], p[1][0], p[2][0]) if row == 0 else (p[0][1] + p[0][2], p[1][1] + p[1][2], p[2][1] + p[2][2])
        s = (ph[0] if row == 0 else ph[1] + ph[2]) + noise
        k = (ph[0] / s, ph[1] / s, ph[2] / s)
        # P - K (H P), with H P = ph^T (P symmetric)
        self._p = tuple(tuple(p[i][j] - k[i] * ph[j] for j in range(3)) for i in range(3))
        if row == 0:
            innovation = [z[i] - self._r[i] for i in range(3)]
        else:
            innovation = [z[i] - self._v[i] - self._b[i] for i in range(3)]
        self._r = [self._r[i] + k[0] * innovation[i] for i in range(3)]
        self._v = [self._v[i] + k[1] * innovation[i] for i in range(3)]
        self._b = [self._b[i] + k[2] * innovation[i] for i in range(3)]

    def add_velocity(self, t: float, v_rel) -> None:  # noqa: ANN001 - three floats
        """The two estimates' relative velocity, for truth time t (fused once a detection as late has come)."""
        v = [float(c) for c in v_rel]
        if all(math.isfinite(c) for c in v):
            self._velocities.append((t, v))

    def add_detection(self, t: float, r_world) -> bool:  # noqa: ANN001 - three floats
        """A camera detection at truth time t (the target relative to the chaser, world axes). Returns whether it
        was fused."""
        z = [float(c) for c in r_world]
        if not all(math.isfinite(c) for c in z):
            self.counters.rejected += 1
            return False
        if t < self._t:
            self.counters.stale += 1
            return False
        cfg = self.cfg
        rng = math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
        r_pos = (cfg.sensor_noise_m + cfg.sensor_noise_per_m * rng) ** 2
        if not self.active(t):
            self._start(t, z, r_pos)
            return True
        r_vel = cfg.velocity_noise_mps ** 2
        while self._velocities and self._velocities[0][0] <= t:
            tv, v = self._velocities.popleft()
            self._reference = (tv, v)
            if tv >= self._t:
                self._predict(tv)
                self._update(1, v, r_vel)
        self._predict(t)
        bound = cfg.gate_sigma * math.sqrt(self._p[0][0] + r_pos)
        if max(abs(z[i] - self._r[i]) for i in range(3)) > bound:
            self.counters.rejected += 1
            return False
        self._update(0, z, r_pos)
        self._last_detection = t
        self.counters.detections += 1
        return True

    def _start(self, t: float, z: list[float], r_pos: float) -> None:
        # the relative velocity from the newest estimates at hand, else at rest
        v = list(self._velocities[-1][1]) if self._velocities else [0.0, 0.0, 0.0]
        older = [(tv, vv) for tv, vv in self._velocities if tv <= t]
        self._reference = older[-1] if older else None
        self._velocities = deque(((tv, vv) for tv, vv in self._velocities if tv > t), maxlen=64)
        # the bias estimate survives a restart (it belongs to the two estimates, not to the track)
        self._r, self._v = list(z), [v[i] - self._b[i] for i in range(3)]
        self._p = ((r_pos, 0.0, 0.0), (0.0, self.cfg.velocity_noise_mps ** 2, 0.0),
                   (0.0, 0.0, self._bias_var))
        self._t = t
        self._last_detection = t
        self.counters.detections += 1
        self.counters.restarts += 1

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(relative position, relative velocity) at truth time t; call when :meth:`active`.

        The fused state stands at the last detection, one camera latency and up to a frame behind t, and is
        carried to t at constant velocity. The velocity measurements since then wait for a later detection (so
        that every measurement is fused in time order); with ``fuse_newest_velocity`` they are first applied to a
        copy, so the answer is as recent as the newest of them (fresher, and noisier: off in
        configs/realistic.toml, see the config key). With ``carry_velocity_increments`` the state is carried to t
        by the change of the measured relative velocity since the last measurement fused instead of at constant
        velocity (see :meth:`_increment`)."""
        assert self._r is not None
        if not self.cfg.fuse_newest_velocity:
            dt = t - self._t
            r, v = self._r, self._v
            if self.cfg.carry_velocity_increments:
                dv, dr = self._increment(t)
                return (np.array([r[0] + v[0] * dt + dr[0], r[1] + v[1] * dt + dr[1], r[2] + v[2] * dt + dr[2]]),
                        np.array([v[0] + dv[0], v[1] + dv[1], v[2] + dv[2]]))
            return np.array([r[0] + v[0] * dt, r[1] + v[1] * dt, r[2] + v[2] * dt]), np.array(v)
        saved = (self._r, self._v, self._b, self._p, self._t)
        try:
            r_vel = self.cfg.velocity_noise_mps ** 2
            for tv, v in self._velocities:
                if tv > t:
                    break
                if tv >= self._t:
                    self._predict(tv)
                    self._update(1, v, r_vel)
            dt = t - self._t
            r, v = self._r, self._v
            return np.array([r[0] + v[0] * dt, r[1] + v[1] * dt, r[2] + v[2] * dt]), np.array(v)
        finally:
            self._r, self._v, self._b, self._p, self._t = saved

    def _increment(self, t: float) -> tuple[list[float], list[float]]:
        """(velocity change, position change beyond constant velocity) from the track's time to t, read off the
        measured relative velocities waiting for the next detection.

        Why: the fused state stands one camera latency and up to a frame (40-73 ms) behind t. Carried at constant
        velocity over that, it misses what the pair's relative acceleration did meanwhile: a target rebounding in the
        wash at 1 m/s^2 is 7 cm/s off by the time the planner reads it (the relative velocity then leads the chaser
        below its hold height). The estimates' relative velocity has seen that change already; its increment since
        the last measurement fused is nearly free of the estimates' errors (their bias and filter error are
        correlated over seconds, the interval is tens of milliseconds), unlike the measurement itself, which
        ``fuse_newest_velocity`` fuses with its noise. The increment is a line through the measurements (zero at the
        reference), held after the newest; its integral from the track's time gives the position's share."""
        dv = [0.0, 0.0, 0.0]
        dr = [0.0, 0.0, 0.0]
        if self._reference is None:
            return dv, dr
        t_prev, v0 = self._reference
        d_prev = [0.0, 0.0, 0.0]
        start = self._t
        for tv, v in self._velocities:
            if tv > t:
                break
            d = [v[0] - v0[0], v[1] - v0[1], v[2] - v0[2]]
            a = max(t_prev, start)
            if tv > a:
                # the line from (t_prev, d_prev) to (tv, d), integrated over [a, tv]
                w = (a - t_prev) / (tv - t_prev)
                for i in range(3):
                    da = d_prev[i] + w * (d[i] - d_prev[i])
                    dr[i] += 0.5 * (da + d[i]) * (tv - a)
            t_prev, d_prev = tv, d
        tail = t - max(t_prev, start)
        if tail > 0.0:
            for i in range(3):
                dr[i] += d_prev[i] * tail
        return d_prev, dr
