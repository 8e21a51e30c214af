"""PX4-like position controller for Hold and Land, in ENU: position P -> velocity PID -> acceleration ->
attitude (body z along the specific-thrust vector, start heading kept) + normalised collective thrust.

PX4's structure (PositionControl: P on position, PI on velocity, D on the measured velocity's low-passed
derivative); its default gains are MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P/I/D_ACC 1.8 / 0.4 / 0.2, MPC_Z_VEL_P/I/D
4.0 / 2.0 / 0 (read from our PX4 build's ULog). ``configs/realistic.toml`` flies them; ``paper.toml`` keeps the stiffer
gains its reproduction ran with.

Land = the same loops with the vertical position loop replaced by a constant descent speed; touchdown is
detected by the world (ground contact, low speed) and then the thrust is cut.
"""

from __future__ import annotations

import math

from sitl.config import PositionGains


def attitude_from_thrust_dir(fx: float, fy: float, fz: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) whose body z is along f and whose heading is ``yaw`` (PX4 bodyzToAttitude)."""
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    zx, zy, zz = fx / n, fy / n, fz / n
    # y_C = (-sin yaw, cos yaw, 0), the heading's horizontal left axis; x_B = y_C x z_B
    lx, ly = -math.sin(yaw), math.cos(yaw)
    xx = ly * zz
    xy = -lx * zz
    xz = lx * zy - ly * zx
    nx = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / nx, xy / nx, xz / nx
    # y_B = z_B x x_B
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    # rotation matrix columns x_B, y_B, z_B -> quaternion (Shepperd)
    m00, m01, m02 = xx, yx, zx
    m10, m11, m12 = xy, yy, zy
    m20, m21, m22 = xz, yz, zz
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        return (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    if m00 > m11 and m00 > m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2.0
        return ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    if m11 > m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2.0
        return ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    s = math.sqrt(1.0 + m22 - m00 - m11) * 2.0
    return ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)


class PositionController:
    """Position hold and land descent: position P -> velocity PID -> thrust vector -> attitude + thrust.
    Owns the velocity integrators; outputs references for the attitude loop only."""

    def __init__(self, gains: PositionGains, gravity: float, max_thrust_per_mass: float, dt: float) -> None:
        self._kp = tuple(gains.pos_p)
        self._kv = tuple(gains.vel_p)
        self._ki = tuple(gains.vel_i)
        self._kd = tuple(gains.vel_d)
        self._d_on = any(k > 0.0 for k in self._kd)
        self._d_alpha = 1.0 - math.exp(-2.0 * math.pi * gains.vel_d_lp_hz * dt)   # first-order low-pass per step
        self._inv_dt = 1.0 / dt
        self._grav = gravity
        self._amax = max_thrust_per_mass
        self._tan_tilt = math.tan(math.radians(gains.max_tilt_deg))
        self._vmax_xy = gains.max_speed_xy
        self._vmax_z = gains.max_speed_z
        self._land_speed = gains.land_speed
        self._ilim = gains.vel_i_limit
        self._fz_min = 0.1 * gravity
        self._dt = dt
        self.reset()

    def reset(self) -> None:
        self._ix = self._iy = self._iz = 0.0
        self._v_prev: tuple[float, float, float] | None = None
        self._ax = self._ay = self._az = 0.0   # the velocity's low-passed derivative, for the D term

    def _velocity_derivative(self, v) -> tuple[float, float, float]:
        prev = self._v_prev
        v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
        self._v_prev = (v0, v1, v2)
        if prev is not None:
            a, k = self._d_alpha, self._inv_dt
            self._ax += a * ((v0 - prev[0]) * k - self._ax)
            self._ay += a * ((v1 - prev[1]) * k - self._ay)
            self._az += a * ((v2 - prev[2]) * k - self._az)
        return self._ax, self._ay, self._az

    def update(self, p, v, p_sp, yaw: float, descend: bool = False,
               v_ff: tuple[float, float, float] | None = None) -> tuple[tuple[float, float, float, float], float]:
        """(q_sp, thrust_norm) that holds ``p_sp`` (or, with ``descend``, its x/y while sinking at land speed);
        ``v_ff``: a velocity feed-forward added to the position loop's output before the limits (as PX4's)."""
        kp, kv, ki = self._kp, self._kv, self._ki
        vx = kp[0] * (p_sp[0] - p[0])
        vy = kp[1] * (p_sp[1] - p[1])
        if v_ff is not None:
            vx, vy = vx + v_ff[0], vy + v_ff[1]
        sp2, vmax = vx * vx + vy * vy, self._vmax_xy
        if sp2 > vmax * vmax:
            k = vmax / math.sqrt(sp2)
            vx, vy = vx * k, vy * k
        if descend:
            vz = -self._land_speed
        else:
            vz, m = kp[2] * (p_sp[2] - p[2]), self._vmax_z
            if v_ff is not None:
                vz += v_ff[2]
            vz = vz if -m <= vz <= m else (m if vz > 0.0 else -m)
        ex, ey, ez = vx - v[0], vy - v[1], vz - v[2]
        dt, m = self._dt, self._ilim
        # integrators clamped with conditionals: cheaper than min(max()) calls at 1 kHz
        i = self._ix + ki[0] * ex * dt
        self._ix = i = i if -m <= i <= m else (m if i > 0.0 else -m)
        fx = kv[0] * ex + i
        i = self._iy + ki[1] * ey * dt
        self._iy = i = i if -m <= i <= m else (m if i > 0.0 else -m)
        fy = kv[1] * ey + i
        i = self._iz + ki[2] * ez * dt
        self._iz = i = i if -m <= i <= m else (m if i > 0.0 else -m)
        fz = kv[2] * ez + i + self._grav
        if self._d_on:
            # PX4's D acts on the measured velocity's derivative, not on the error (no kick on a setpoint step)
            kd = self._kd
            ax, ay, az = self._velocity_derivative(v)
            fx, fy, fz = fx - kd[0] * ax, fy - kd[1] * ay, fz - kd[2] * az
        if fz < self._fz_min:                        # never command thrust downward
            fz = self._fz_min
        fh2 = fx * fx + fy * fy
        fh_max = fz * self._tan_tilt
        if fh2 > fh_max * fh_max:
            k = fh_max / math.sqrt(fh2)
            fx, fy = fx * k, fy * k
            fh2 = fh_max * fh_max
        thrust = math.sqrt(fh2 + fz * fz) / self._amax
        return attitude_from_thrust_dir(fx, fy, fz, yaw), (thrust if thrust < 1.0 else 1.0)
