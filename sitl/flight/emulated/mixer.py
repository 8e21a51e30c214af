"""Quad-X mixer: collective thrust + body torques -> 4 rotor thrusts within [0, T_max].

Allocation (FLU, rotor i at (x_i, y_i), yaw sign s_i, drag torque k per newton):
  T = sum T_i, tau_x = sum y_i T_i, tau_y = -sum x_i T_i, tau_z = sum s_i k T_i.
Saturation is resolved like PX4's mixer: roll/pitch first (scaled down only if their spread alone exceeds the
range), the collective shifted to fit, then as much yaw as still fits; a final clip guards the bounds.
"""

from __future__ import annotations

import numpy as np


class QuadMixer:
    """Collective thrust + body torques -> 4 rotor thrusts of a quad X, saturating like PX4's mixer. Stateless
    but for the saturation counter."""

    def __init__(self, rotor_xy: np.ndarray, yaw_signs, yaw_torque_per_thrust: float, max_thrust: float) -> None:
        alloc = np.vstack([
            np.ones(4),
            rotor_xy[:, 1],
            -rotor_xy[:, 0],
            np.asarray(yaw_signs, dtype=float) * yaw_torque_per_thrust,
        ])
        inv = np.linalg.inv(alloc)
        self._rp = [(float(inv[i, 1]), float(inv[i, 2])) for i in range(4)]
        self._yaw = [float(inv[i, 3]) for i in range(4)]
        self.max_thrust = float(max_thrust)
        self.saturated_steps = 0

    def mix(self, collective: float, tx: float, ty: float, tz: float) -> list[float]:
        tmax = self.max_thrust
        c = collective * 0.25
        # unrolled over the four rotors (the 1 kHz loop): the same products and sums as the list forms below
        (a0, b0), (a1, b1), (a2, b2), (a3, b3) = self._rp
        k0, k1, k2, k3 = self._yaw
        r0, r1, r2, r3 = a0 * tx + b0 * ty, a1 * tx + b1 * ty, a2 * tx + b2 * ty, a3 * tx + b3 * ty
        y0, y1, y2, y3 = k0 * tz, k1 * tz, k2 * tz, k3 * tz
        out = [c + r0 + y0, c + r1 + y1, c + r2 + y2, c + r3 + y3]
        if min(out) >= 0.0 and max(out) <= tmax:
            return out
        rp, yaw = [r0, r1, r2, r3], [y0, y1, y2, y3]
        self.saturated_steps += 1
        rlo, rhi = min(rp), max(rp)
        spread = rhi - rlo
        if spread > tmax:
            scale = tmax / spread
            rp = [r * scale for r in rp]
            rlo, rhi = rlo * scale, rhi * scale
        c = min(max(c, -rlo), tmax - rhi)          # collective shifted so roll/pitch fit
        base = [c + r for r in rp]
        ys = 1.0
        for b, y in zip(base, yaw):                 # largest yaw fraction that still fits
            if y > 0.0:
                ys = min(ys, (tmax - b) / y)
            elif y < 0.0:
                ys = min(ys, (0.0 - b) / y)
        ys = max(ys, 0.0)
        return [min(max(b + ys * y, 0.0), tmax) for b, y in zip(base, yaw)]
