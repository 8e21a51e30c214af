"""PX4-like position controller for Hold and Land, in ENU: position P -> velocity PID -> acceleration ->
attitude (body z along the specific-thrust vector, start heading kept) + normalised collective thrust.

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
    def __init__(self, gains: PositionGains, gravity: float, max_thrust_per_mass: float, dt: float) -> None:
        self._g = gains
        self._kp = tuple(gains.pos_p)
        self._kv = tuple(gains.vel_p)
        self._ki = tuple(gains.vel_i)
        self._grav = gravity
        self._amax = max_thrust_per_mass
        self._tan_tilt = math.tan(math.radians(gains.max_tilt_deg))
        self._dt = dt
        self.reset()

    def reset(self) -> None:
        self._ix = self._iy = self._iz = 0.0

    def update(self, p, v, p_sp, yaw: float, descend: bool = False) -> tuple[tuple[float, float, float, float], float]:
        """(q_sp, thrust_norm) that holds ``p_sp`` (or, with ``descend``, its x/y while sinking at land speed)."""
        g = self._g
        kp, kv, ki = self._kp, self._kv, self._ki
        vx = kp[0] * (p_sp[0] - p[0])
        vy = kp[1] * (p_sp[1] - p[1])
        sp = math.hypot(vx, vy)
        if sp > g.max_speed_xy:
            vx, vy = vx * g.max_speed_xy / sp, vy * g.max_speed_xy / sp
        if descend:
            vz = -g.land_speed
        else:
            vz = min(max(kp[2] * (p_sp[2] - p[2]), -g.max_speed_z), g.max_speed_z)
        ex, ey, ez = vx - v[0], vy - v[1], vz - v[2]
        dt, lim = self._dt, g.vel_i_limit
        self._ix = min(max(self._ix + ki[0] * ex * dt, -lim), lim)
        self._iy = min(max(self._iy + ki[1] * ey * dt, -lim), lim)
        self._iz = min(max(self._iz + ki[2] * ez * dt, -lim), lim)
        fx = kv[0] * ex + self._ix
        fy = kv[1] * ey + self._iy
        fz = kv[2] * ez + self._iz + self._grav
        fz = max(fz, 0.1 * self._grav)               # never command thrust downward
        fh = math.hypot(fx, fy)
        fh_max = fz * self._tan_tilt
        if fh > fh_max:
            fx, fy = fx * fh_max / fh, fy * fh_max / fh
        thrust = math.sqrt(fx * fx + fy * fy + fz * fz) / self._amax
        return attitude_from_thrust_dir(fx, fy, fz, yaw), min(max(thrust, 0.0), 1.0)
