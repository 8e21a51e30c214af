"""Dryden turbulence with a mean wind and discrete 1-cosine gusts: the realistic alternative to the paper's random
walk (``[wind] model = "dryden"``; the random walk of :mod:`sitl.physics.air` stays the default).

Model (MIL-F-8785C section 3.7 and MIL-HDBK-1797 appendix A, low altitude h < 1000 ft; h in ft):

- intensity: sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, with W20 the wind speed at
  20 ft: 15 / 30 / 45 kt for light / moderate / severe;
- length scales: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (the MIL-F-8785C form; MIL-HDBK-1797 writes
  2 L_w = h, L_u = 2 L_v and uses 2 L in its filters: the same spectra). Below 10 ft the handbook's formulas are
  not defined; h is clamped to 10 ft (as MATLAB's Dryden blocks do);
- shaping filters on unit white noise (V the speed the frozen turbulence is carried past the vehicle: Taylor's
  hypothesis, max(|mean wind|, ``min_advection_speed_mps``) for a hovering vehicle):
  H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s),
  H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v/V) s) / (1 + (L_v/V) s)^2, H_w likewise with L_w;
  discretised exactly (zero-order hold of the state space, scipy), then scaled so each component's stationary
  variance is exactly sigma^2 (discrete Lyapunov equation): the statistics do not depend on the physics step;
- axes: u along the mean wind (downwind), v horizontal crosswind, w vertical (up), in world ENU;
- mean wind: constant horizontal speed from ``mean_from_deg`` (meteorological: the direction it blows FROM,
  clockwise from north); no shear with height (the vehicles fly within a few metres of one altitude);
- discrete gusts (MIL-F-8785C 3.7.5): v = A/2 (1 - cos(2 pi t / T)) for 0 <= t <= T, horizontal, in a uniformly
  random direction, arriving as a Poisson process (``gust_rate_per_min``), one at a time.

The draws come from the world's random stream for the wind (``World.make_rng``), in blocks like ``air.py``'s, so
a run is a function of (config, seed) only. One turbulence field for the whole world: the vehicles dock within a
metre of each other, well inside the shortest length scale (L_w = 3 m at 10 ft).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.signal import cont2discrete, tf2ss

from sitl.config import WindConfig
from sitl.config_realism import W20_KNOTS, DrydenConfig

__all__ = ["DrydenWind", "dryden_parameters", "KNOT", "FOOT"]

KNOT = 0.514444   # m/s
FOOT = 0.3048     # m
_BLOCK = 4096


def dryden_parameters(cfg: DrydenConfig) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(sigma_u, sigma_v, sigma_w) m/s and (L_u, L_v, L_w) m at ``cfg.altitude_m`` (low-altitude model)."""
    w20 = cfg.w20_mps if cfg.w20_mps is not None else W20_KNOTS[cfg.intensity] * KNOT
    h_ft = max(cfg.altitude_m / FOOT, 10.0)
    base = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / base ** 0.4
    l_w = h_ft * FOOT
    l_uv = h_ft / base ** 1.2 * FOOT
    return (sigma_uv, sigma_uv, sigma_w), (l_uv, l_uv, l_w)


def _shaping_filter(order: int, tau: float, sigma: float, dt: float):
    """Discrete (A, B, C, D) of the Dryden filter with time constant tau = L/V, output variance sigma^2."""
    if order == 1:
        num, den = [1.0], [tau, 1.0]
    else:
        num, den = [math.sqrt(3.0) * tau, 1.0], [tau * tau, 2.0 * tau, 1.0]
    a, b, c, d = tf2ss(num, den)
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), dt, method="zoh")
    p = solve_discrete_lyapunov(ad, bd @ bd.T)
    var = float((cd @ p @ cd.T)[0, 0] + dd[0, 0] ** 2)
    k = sigma / math.sqrt(var) if var > 0 else 0.0
    return ad, bd[:, 0] * k, cd[0], float(dd[0, 0]) * k, p * k * k


class DrydenWind:
    """The world's air with ``wind.model = "dryden"``: mean + Dryden turbulence + gusts. Same interface as
    :class:`sitl.physics.air.RandomWalkWind` (``step``, ``wx/wy/wz``, ``velocity``, ``drag_per_mass``)."""

    def __init__(self, cfg: WindConfig, dt: float, rng: np.random.Generator) -> None:
        d = cfg.dryden
        self.cfg = d
        self.drag_per_mass = cfg.drag_per_mass
        self._dt = dt
        self._rng = rng
        toward = math.radians(d.mean_from_deg + 180.0)
        self._ex, self._ey = math.sin(toward), math.cos(toward)      # downwind unit vector (ENU)
        self._mx, self._my = d.mean_speed_mps * self._ex, d.mean_speed_mps * self._ey
        self.sigmas, self.lengths = dryden_parameters(d)
        speed = max(d.mean_speed_mps, d.min_advection_speed_mps)
        self.time_constants = tuple(length / speed for length in self.lengths)
        # u: first order (exact AR(1)); v, w: second order, two states each. The filter states start drawn from
        # their stationary distribution (no spin-up transient, no calm first minute).
        au, bu, cu, du, pu = _shaping_filter(1, self.time_constants[0], self.sigmas[0], dt)
        self._u = (float(au[0, 0]), float(bu[0]), float(cu[0]), du)
        self._xu = float(math.sqrt(max(pu[0, 0], 0.0)) * rng.standard_normal())
        self._vw = []
        states = []
        for k in (1, 2):
            a, b, c, dd, p = _shaping_filter(2, self.time_constants[k], self.sigmas[k], dt)
            self._vw.append((a.tolist(), b.tolist(), c.tolist(), dd))
            chol = np.linalg.cholesky(p + 1e-18 * np.eye(2))
            states.append((chol @ rng.standard_normal(2)).tolist())
        self._xv, self._xw = states
        self._fv, self._fw = ((a[0][0], a[0][1], a[1][0], a[1][1], b[0], b[1], c[0], c[1], dd)
                              for a, b, c, dd in self._vw)
        self._gust_p = d.gust_rate_per_min / 60.0 * dt
        self._gust_t = -1.0          # time into the current gust; < 0 = none
        self._gust_dir = (1.0, 0.0)
        self._normals: list[list[float]] = []
        self._uniforms: list[list[float]] = []
        self._next = _BLOCK
        self.turbulence = (0.0, 0.0, 0.0)
        self.gust = (0.0, 0.0)
        self.wx, self.wy, self.wz = self._mx, self._my, 0.0
        self.step()

    @property
    def velocity(self) -> np.ndarray:
        return np.array((self.wx, self.wy, self.wz))

    def step(self) -> None:
        if self._next >= _BLOCK:
            self._normals = self._rng.standard_normal((_BLOCK, 3)).tolist()
            self._uniforms = self._rng.random((_BLOCK, 2)).tolist()
            self._next = 0
        nu, nv, nw = self._normals[self._next]
        g_arrive, g_dir = self._uniforms[self._next]
        self._next += 1
        au, bu, cu, du = self._u
        self._xu = xu = au * self._xu + bu * nu
        u = cu * xu + du * nu
        # the two second-order filters (v, w), unrolled: y = c x + d n, x <- A x + b n (the 1 kHz loop)
        (a00, a01, a10, a11, b0, b1, c0, c1, d), x = self._fv, self._xv
        x0, x1 = x
        v = c0 * x0 + c1 * x1 + d * nv
        x[0] = a00 * x0 + a01 * x1 + b0 * nv
        x[1] = a10 * x0 + a11 * x1 + b1 * nv
        (a00, a01, a10, a11, b0, b1, c0, c1, d), x = self._fw, self._xw
        x0, x1 = x
        w = c0 * x0 + c1 * x1 + d * nw
        x[0] = a00 * x0 + a01 * x1 + b0 * nw
        x[1] = a10 * x0 + a11 * x1 + b1 * nw
        ex, ey = self._ex, self._ey
        tx, ty = u * ex - v * ey, u * ey + v * ex          # v is 90 deg left of downwind
        self.turbulence = (tx, ty, w)
        gx = gy = 0.0
        d = self.cfg
        if self._gust_t < 0.0 and self._gust_p > 0.0 and g_arrive < self._gust_p:
            self._gust_t = 0.0
            ang = 2.0 * math.pi * g_dir
            self._gust_dir = (math.cos(ang), math.sin(ang))
        if self._gust_t >= 0.0:
            s = 0.5 * d.gust_amplitude_mps * (1.0 - math.cos(2.0 * math.pi * self._gust_t / d.gust_duration_s))
            gx, gy = s * self._gust_dir[0], s * self._gust_dir[1]
            self._gust_t += self._dt
            if self._gust_t > d.gust_duration_s:
                self._gust_t = -1.0
        self.gust = (gx, gy)
        self.wx, self.wy, self.wz = self._mx + tx + gx, self._my + ty + gy, w
