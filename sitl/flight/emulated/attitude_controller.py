"""PX4-like attitude controller at physics rate, in ENU/FLU.

Quaternion error -> body-rate setpoint (P on the error's vector part, rate-limited) -> body torque
(PID on the rate error, scaled by the inertia, plus the gyroscopic term). Offboard body-rate setpoints
(SET_ATTITUDE_TARGET with the attitude ignored) enter the same rate loop directly (``update_rates``), as PX4's
offboard body-rate mode bypasses its attitude controller. Scalar float arithmetic on purpose: for 3-vectors it
is several times faster than numpy calls in the 1 kHz hot loop.
"""

from __future__ import annotations

import math

from sitl.config import AttitudeGains


class AttitudeController:
    """PX4-like attitude and rate loops of one rigid quadrotor (ENU/FLU). Owns the rate integrators; computes body
    torques only (the mixer turns them into rotor thrusts)."""

    def __init__(self, gains: AttitudeGains, inertia: tuple[float, float, float], dt: float) -> None:
        # time_scale k divides every pole of the cascade's characteristic polynomial
        # s^3 + kp s^2 + (kp kq + ki) s + ki kq, which takes kq / k, kp / k, ki / k^2 (rate_d's term is
        # dimensionless and stays; the motors' own lag is physics and stays too)
        ts = gains.time_scale
        self._kq = tuple(2.0 * k / ts for k in gains.angle_p)   # 2 * vector part ~ rotation vector for small errors
        self._max_rate = tuple(math.radians(r) for r in gains.max_rate_deg_s)
        self._kp = tuple(k / ts for k in gains.rate_p)
        self._ki = tuple(k / ts**2 for k in gains.rate_i)
        self._kd = tuple(g / dt for g in gains.rate_d)
        self._ilim = tuple(gains.rate_i_limit)
        self._j = tuple(inertia)
        self._dt = dt
        self.reset()

    def reset(self) -> None:
        self._ix = self._iy = self._iz = 0.0
        self._prev = (0.0, 0.0, 0.0)

    def update(self, q, omega, q_sp, integrate: bool = True) -> tuple[float, float, float]:
        """Torque (FLU, N m) driving attitude ``q`` (w, x, y, z; body FLU -> world ENU) to ``q_sp``."""
        w, x, y, z = q
        b0, b1, b2, b3 = q_sp
        # error in the body frame: conj(q) * q_sp (inlined: this runs at 1 kHz)
        ew = w * b0 + x * b1 + y * b2 + z * b3
        ex = w * b1 - x * b0 - y * b3 + z * b2
        ey = w * b2 + x * b3 - y * b0 - z * b1
        ez = w * b3 - x * b2 + y * b1 - z * b0
        if ew < 0.0:                                        # shortest rotation
            ex, ey, ez = -ex, -ey, -ez
        kq, mr = self._kq, self._max_rate
        # clamps as conditionals: cheaper than min(max()) calls in the hot loop
        rx, m = kq[0] * ex, mr[0]
        rx = rx if -m <= rx <= m else (m if rx > 0.0 else -m)
        ry, m = kq[1] * ey, mr[1]
        ry = ry if -m <= ry <= m else (m if ry > 0.0 else -m)
        rz, m = kq[2] * ez, mr[2]
        rz = rz if -m <= rz <= m else (m if rz > 0.0 else -m)
        return self._rate_loop(rx, ry, rz, omega, integrate)

    def update_rates(self, omega, rates_sp, integrate: bool = True) -> tuple[float, float, float]:
        """Torque (FLU, N m) tracking the body-rate setpoint ``rates_sp`` (FLU rad/s), limited to the max rates."""
        mr = self._max_rate
        rx, ry, rz = rates_sp
        rx = rx if -mr[0] <= rx <= mr[0] else (mr[0] if rx > 0.0 else -mr[0])
        ry = ry if -mr[1] <= ry <= mr[1] else (mr[1] if ry > 0.0 else -mr[1])
        rz = rz if -mr[2] <= rz <= mr[2] else (mr[2] if rz > 0.0 else -mr[2])
        return self._rate_loop(rx, ry, rz, omega, integrate)

    def _rate_loop(self, rx: float, ry: float, rz: float, omega, integrate: bool) -> tuple[float, float, float]:
        wx, wy, wz = omega
        exr, eyr, ezr = rx - wx, ry - wy, rz - wz
        if integrate:
            ki, lim, dt = self._ki, self._ilim, self._dt
            v, m = self._ix + ki[0] * exr * dt, lim[0]
            self._ix = v if -m <= v <= m else (m if v > 0.0 else -m)
            v, m = self._iy + ki[1] * eyr * dt, lim[1]
            self._iy = v if -m <= v <= m else (m if v > 0.0 else -m)
            v, m = self._iz + ki[2] * ezr * dt, lim[2]
            self._iz = v if -m <= v <= m else (m if v > 0.0 else -m)
        kp, kd, j = self._kp, self._kd, self._j
        px, py, pz = self._prev
        self._prev = (wx, wy, wz)
        ax = kp[0] * exr + self._ix - kd[0] * (wx - px)
        ay = kp[1] * eyr + self._iy - kd[1] * (wy - py)
        az = kp[2] * ezr + self._iz - kd[2] * (wz - pz)
        jx, jy, jz = j
        # tau = J alpha + omega x (J omega)
        return (
            jx * ax + (wy * jz * wz - wz * jy * wy),
            jy * ay + (wz * jx * wx - wx * jz * wz),
            jz * az + (wx * jy * wy - wy * jx * wx),
        )
