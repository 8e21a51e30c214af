"""Errors a real estimator's output has, on the emulated vehicle's telemetry (``[sitl.sensors]``; off by default).

- Bias drift: a first-order Gauss-Markov process per axis, b' = -b / tau + sqrt(2 sigma^2 / tau) eta, sampled
  exactly at the telemetry instants, b_k+1 = a b_k + sigma sqrt(1 - a^2) n, a = exp(-dt / tau) (stationary std
  sigma, correlation time tau: the standard model of slowly wandering navigation errors; Maybeck, *Stochastic
  Models, Estimation and Control* vol. 1, 1979, sec. 4.11; Farrell, *Aided Navigation*, 2008, sec. 4.9). It starts
  drawn from its stationary distribution. Position and velocity biases are in world ENU; the attitude bias is a
  small body rotation (rotation vector, FLU).
- Filter error: a second, faster Gauss-Markov process per axis on position and velocity (``filter_error_std``,
  ``filter_error_tau_s``, its 1/e time), of second order (a first-order process through a lag of the same time
  constant; Maybeck vol. 1 sec. 4.11): a navigation filter's output is smooth, its error the filter's lag behind
  what the IMU and the aiding sensor tell it, not white noise per message and not a first-order process's steps.
  Measured on PX4 EKF2 in our PX4 SITL against truth (``experiments/estimate_errors.py``, moderate turbulence):
  position and velocity errors of about 1 cm and 1 cm/s with 1/e times of 1.3-1.8 s over whole flights, and a
  white part under 0.1 mm and 0.25 mm/s per 8 ms sample.
- White noise per message: on position and velocity the existing ``sitl.position_noise_std`` /
  ``velocity_noise_std`` (per link, unchanged); on attitude ``attitude.noise_deg`` per axis as a body rotation.
- Latency: every message carries the state of ``latency_s`` ago (:class:`DelayLine`, a short ring of truth
  samples taken each telemetry tick; resolution one tick, 5 ms at the default chunk).

Body rates are reported exact (a gyro is far better than the attitude estimate at these time scales).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from sitl.config_realism import SensorsConfig

__all__ = ["DelayLine", "SensorErrors", "rotate_body"]

_BLOCK = 1024


class _GaussMarkov3:
    def __init__(self, std: float, tau: float, rng: np.random.Generator) -> None:
        self.std, self.tau = float(std), float(tau)
        self.value = rng.standard_normal(3) * self.std if self.std > 0 else np.zeros(3)

    def advance(self, dt: float, n) -> None:  # noqa: ANN001 - three standard normals
        if self.std <= 0 or dt <= 0:
            return
        a = math.exp(-dt / self.tau)
        c = self.std * math.sqrt(1.0 - a * a)
        # a b + c n per axis on Python floats: numpy's element-wise operations, without its per-call cost
        v0, v1, v2 = self.value.tolist()
        self.value = np.array((a * v0 + c * n[0], a * v1 + c * n[1], a * v2 + c * n[2]))


class _SmoothGaussMarkov3:
    """A second-order Gauss-Markov error per axis: a first-order one passed through a first-order lag of the same
    time constant T. Unlike the first-order process its path is smooth (no white part step to step), as a
    filter's output error is. Correlation (1 + t/T) exp(-t/T); ``tau`` is its 1/e time, T = tau / 2.1462."""

    _ONE_OVER_E = 2.1462       # x with (1 + x) exp(-x) = exp(-1)

    def __init__(self, std: float, tau: float, rng: np.random.Generator) -> None:
        self.std = float(std)
        self._T = float(tau) / self._ONE_OVER_E
        # equal time constants: the lag's output has the input's variance / 2, and covariance with it of the same
        # size, so it starts drawn from the stationary joint distribution: half the input plus std / sqrt(2)
        self._drive = _GaussMarkov3(self.std * math.sqrt(2.0), self._T, rng)
        self.value = (self._drive.value / 2.0 + rng.standard_normal(3) * (self.std / math.sqrt(2.0))
                      if self.std > 0 else np.zeros(3))

    def advance(self, dt: float, n) -> None:  # noqa: ANN001 - three standard normals
        if self.std <= 0 or dt <= 0:
            return
        self._drive.advance(dt, n)
        self.value = self.value + (self._drive.value - self.value) * (1.0 - math.exp(-dt / self._T))


def rotate_body(q: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """q (w, x, y, z) composed with the body rotation ``rotvec`` (rad): q * exp(rotvec / 2)."""
    rotvec = np.asarray(rotvec, dtype=float)
    angle = math.sqrt(rotvec.dot(rotvec))   # np.linalg.norm's own expression, without its dispatch
    if angle == 0.0:
        return np.asarray(q, dtype=float)
    axis = rotvec / angle
    s = math.sin(angle / 2)
    dw, dx, dy, dz = math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s
    w, x, y, z = q
    out = np.array([w * dw - x * dx - y * dy - z * dz, w * dx + x * dw + y * dz - z * dy,
                    w * dy - x * dz + y * dw + z * dx, w * dz + x * dy - y * dx + z * dw])
    return out / math.sqrt(out.dot(out))


class SensorErrors:
    """Bias states of one vehicle's reported estimate, advanced to each telemetry instant; attitude noise draws."""

    def __init__(self, cfg: SensorsConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self.position = _GaussMarkov3(cfg.position.bias_std, cfg.position.bias_tau_s, rng)
        self.velocity = _GaussMarkov3(cfg.velocity.bias_std, cfg.velocity.bias_tau_s, rng)
        self.attitude = _GaussMarkov3(math.radians(cfg.attitude.bias_deg), cfg.attitude.bias_tau_s, rng)
        self.position_filter = _SmoothGaussMarkov3(cfg.position.filter_error_std, cfg.position.filter_error_tau_s,
                                                   rng)
        self.velocity_filter = _SmoothGaussMarkov3(cfg.velocity.filter_error_std, cfg.velocity.filter_error_tau_s,
                                                   rng)
        # drawn only when on, so a profile without them keeps its noise sequence
        self._filtered = cfg.position.filter_error_std > 0 or cfg.velocity.filter_error_std > 0
        self._att_noise = math.radians(cfg.attitude.noise_deg)
        self._t: float | None = None
        # This stream's normals drawn a block at a time and handed out in order: numpy's generator yields the same
        # sequence whether drawn 9 and 3 at a time or 1024 at once (one call per block, not two per message).
        self._normals: list[float] = []
        self._next = 0

    def _draw(self, k: int) -> list[float]:
        i = self._next
        if i + k > len(self._normals):
            self._normals = self._normals[i:] + self._rng.standard_normal(_BLOCK).tolist()
            i = 0
        self._next = i + k
        return self._normals[i:i + k]

    @staticmethod
    def active(cfg: SensorsConfig) -> bool:
        return (cfg.position.bias_std > 0 or cfg.velocity.bias_std > 0 or cfg.attitude.bias_deg > 0
                or cfg.attitude.noise_deg > 0 or cfg.position.filter_error_std > 0
                or cfg.velocity.filter_error_std > 0)

    def advance(self, now_s: float) -> None:
        if self._t is not None:
            dt = now_s - self._t
            if dt > 0:
                n = self._draw(15 if self._filtered else 9)
                self.position.advance(dt, n[0:3])
                self.velocity.advance(dt, n[3:6])
                self.attitude.advance(dt, n[6:9])
                if self._filtered:
                    self.position_filter.advance(dt, n[9:12])
                    self.velocity_filter.advance(dt, n[12:15])
        self._t = now_s

    def position_error(self) -> np.ndarray:
        """The reported position's error now (world ENU, m): bias + filter error."""
        return self.position.value + self.position_filter.value if self._filtered else self.position.value

    def velocity_error(self) -> np.ndarray:
        """The reported velocity's error now (world ENU, m/s): bias + filter error."""
        return self.velocity.value + self.velocity_filter.value if self._filtered else self.velocity.value

    def attitude_error(self) -> np.ndarray:
        """This message's attitude error (bias + white noise), body rotation vector, rad."""
        err = self.attitude.value
        if self._att_noise > 0:
            err = err + self._att_noise * np.array(self._draw(3))
        return err


class DelayLine:
    """Truth samples of the last ``latency_s`` (plus one); :meth:`get` gives the newest at least that old."""

    def __init__(self, latency_s: float) -> None:
        self.latency_s = float(latency_s)
        self._buf: deque = deque()

    def push(self, t: float, sample) -> None:
        self._buf.append((t, sample))
        cutoff = t - self.latency_s - 1e-9
        while len(self._buf) > 1 and self._buf[1][0] <= cutoff:
            self._buf.popleft()

    def get(self, now_s: float):
        want = now_s - self.latency_s + 1e-9
        best = self._buf[0][1]
        for t, sample in self._buf:
            if t <= want:
                best = sample
            else:
                break
        return best
