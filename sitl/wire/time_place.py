"""One simulated autopilot's time and place (DESIGN.md "Clocks and rates", "Frames"): its own boot clock, its
simulated UTC, its own estimator origin, and the conversions of world truth into what it reports.

The world frame is ENU about the mission origin (``[world]`` home). Each vehicle boots at its own instant
(``boot_offset_s``: its ``time_boot_ms`` at simulation time 0) and has its own local origin (``origin_offset_m``
from the mission origin, reported as GPS_GLOBAL_ORIGIN and HOME_POSITION); its LOCAL_POSITION_NED is relative to
that origin, and its GLOBAL_POSITION_INT / GPS_RAW_INT are the world position in WGS84, all through pymap3d.
Simulated UTC is an epoch plus simulation time (so speed factors still work), with the configured faults applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
from pymap3d.ellipsoid import Ellipsoid
from pymap3d.mathfun import atan, atan2, cos, degrees, hypot, radians, sin, sqrt, tan

__all__ = ["GeodeticPoint", "UtcStep", "VehicleTimePlace"]



_WGS84 = Ellipsoid.from_name("wgs84")
_A, _B = _WGS84.semimajor_axis, _WGS84.semiminor_axis
_E = sqrt(_A**2 - _B**2)
_LIM_PI2 = math.pi / 2 - np.finfo(np.float64).eps


def _ecef2geodetic_wgs84(x: float, y: float, z: float):  # noqa: ANN202 - numpy float64 (lat_deg, lon_deg, alt_m)
    """``pymap3d.ecef2geodetic(x, y, z)`` (WGS84, degrees): its expressions on the same numpy 0-d arrays, without
    its per-call ellipsoid lookup, ``isclose`` and masked assignment (~0.1 ms of the ~0.11 ms a call); the
    degenerate cases it masks (on the axis, at the centre) go to pymap3d itself. Bit-identical
    (tests/test_time_place.py checks)."""
    x, y, z = np.asarray(x), np.asarray(y), np.asarray(z)
    r = sqrt(x**2 + y**2 + z**2)
    E = _E
    u = sqrt(0.5 * (r**2 - E**2) + 0.5 * hypot(r**2 - E**2, 2 * E * z))   # eqn. 4a
    hxy = hypot(x, y)
    if not (abs(u) > 1e-8 and abs(hxy) > 1e-8):   # np.isclose(., 0) of either: pymap3d's special cases
        return pymap3d.ecef2geodetic(x, y, z)
    huE = hypot(u, E)
    beta = atan(huE / u * z / hxy)                                          # eqn. 4b
    beta = beta + ((_B * u - _A * huE + E**2) * sin(beta)) / (_A * huE * 1 / cos(beta) - E**2 * cos(beta))
    lat = atan(_A / _B * tan(beta))
    lat = np.where(beta >= _LIM_PI2, math.pi / 2, lat)
    lat = np.where(beta <= -_LIM_PI2, -math.pi / 2, lat)
    lon = atan2(y, x)
    cos_beta = cos(beta)
    cos_beta = np.where(beta >= _LIM_PI2, 0, cos_beta)
    cos_beta = np.where(beta <= -_LIM_PI2, 0, cos_beta)
    alt = hypot(z - _B * sin(beta), hxy - _A * cos_beta)                   # eqn. 7
    if x**2 / _A**2 + y**2 / _A**2 + z**2 / _B**2 < 1:                    # inside the ellipsoid
        alt = -alt
    return degrees(lat), degrees(lon), alt

@dataclass(frozen=True)
class GeodeticPoint:
    """WGS84 latitude and longitude (deg) and altitude (m, taken as the height pymap3d works with)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class UtcStep:
    """A jump of the simulated UTC by ``step_s`` from ``at_s`` for ``duration_s`` (0 = for good)."""

    at_s: float
    step_s: float
    duration_s: float = 0.0

    def offset_s(self, sim_s: float) -> float:
        if sim_s < self.at_s or (self.duration_s > 0 and sim_s >= self.at_s + self.duration_s):
            return 0.0
        return self.step_s


@dataclass(frozen=True)
class OriginReset:
    """At ``at_s`` the estimator origin moves by ``shift_m`` (ENU m, from the origin before)."""

    at_s: float
    shift_m: tuple[float, float, float]


class _TangentFrame:
    """pymap3d's ENU <-> ECEF about one WGS84 point with its trigonometry and ECEF origin computed once.

    Telemetry converts every position twice through ECEF (several hundred times a simulated second); in pymap3d
    only the origin's sines and cosines are transcendental, and they are the same every call. The per-sample
    arithmetic below is pymap3d's (``enu2uvw``, ``uvw2enu``, ``enu2ecef``, ``ecef2enu``), operation for operation
    on the same doubles, so the results are bit-identical (``tests/test_time_place.py`` checks)."""

    def __init__(self, point: GeodeticPoint) -> None:
        self.point = point
        lat, lon = radians(point.lat_deg), radians(point.lon_deg)
        self.cl, self.sl, self.co, self.so = float(cos(lat)), float(sin(lat)), float(cos(lon)), float(sin(lon))
        x0, y0, z0 = pymap3d.geodetic2ecef(point.lat_deg, point.lon_deg, point.alt_m)
        self.x0, self.y0, self.z0 = float(x0), float(y0), float(z0)

    def enu_to_uvw(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        t = self.cl * u - self.sl * n
        w = self.sl * u + self.cl * n
        return self.co * t - self.so * e, self.so * t + self.co * e, w

    def uvw_to_enu(self, u: float, v: float, w: float) -> tuple[float, float, float]:
        t = self.co * u + self.so * v
        return -self.so * u + self.co * v, -self.sl * t + self.cl * w, self.cl * t + self.sl * w

    def enu_to_ecef(self, e: float, n: float, u: float) -> tuple[float, float, float]:
        du, dv, dw = self.enu_to_uvw(e, n, u)
        return self.x0 + du, self.y0 + dv, self.z0 + dw

    def ecef_to_enu(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        return self.uvw_to_enu(x - self.x0, y - self.y0, z - self.z0)


@dataclass
class VehicleTimePlace:
    """Owns one vehicle's boot offset, UTC source and faults, and its current estimator origin (moved by the
    origin resets as simulation time passes). Reads no physics; converts what it is given."""

    mission_origin: GeodeticPoint
    boot_offset_s: float = 0.0
    origin_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    utc_epoch_us: int = 0
    utc_valid: bool = True
    utc_steps: tuple[UtcStep, ...] = ()
    origin_resets: tuple[OriginReset, ...] = ()
    origin_changes: int = field(default=0, init=False)
    _applied_resets: int = field(default=0, init=False, repr=False)
    _origin: GeodeticPoint | None = field(default=None, init=False, repr=False)
    _origin_enu: np.ndarray = field(default_factory=lambda: np.zeros(3), init=False, repr=False)

    def __post_init__(self) -> None:
        self._mission_frame = _TangentFrame(self.mission_origin)
        self._origin_frame: _TangentFrame | None = None
        self._origin_enu = np.asarray(self.origin_offset_m, dtype=float).copy()
        self._origin = self._geodetic(self._origin_enu)

    # ---- time --------------------------------------------------------------------------------------------
    def time_boot_ms(self, sim_s: float) -> int:
        return int((sim_s + self.boot_offset_s) * 1000.0) & 0xFFFFFFFF

    def time_boot_ns(self, sim_s: float) -> int:
        return int(round((sim_s + self.boot_offset_s) * 1e9))

    def unix_us(self, sim_s: float) -> int:
        """SYSTEM_TIME.time_unix_usec: 0 without GPS time, else epoch + simulation time (+ any UTC step)."""
        if not self.utc_valid:
            return 0
        step = sum(s.offset_s(sim_s) for s in self.utc_steps)
        return int(self.utc_epoch_us + round((sim_s + step) * 1e6))

    # ---- place -------------------------------------------------------------------------------------------
    def update(self, sim_s: float) -> bool:
        """Apply the origin resets due by ``sim_s``; True if the origin moved (announce GPS_GLOBAL_ORIGIN)."""
        moved = False
        while self._applied_resets < len(self.origin_resets) and self.origin_resets[self._applied_resets].at_s <= sim_s:
            self._origin_enu = self._origin_enu + np.asarray(self.origin_resets[self._applied_resets].shift_m)
            self._origin = self._geodetic(self._origin_enu)
            self._applied_resets += 1
            self.origin_changes += 1
            moved = True
        return moved

    @property
    def origin(self) -> GeodeticPoint:
        assert self._origin is not None
        return self._origin

    def _geodetic(self, enu: np.ndarray) -> GeodeticPoint:
        # pymap3d.enu2geodetic about the mission origin: enu2ecef (cached frame), then ecef2geodetic
        x, y, z = self._mission_frame.enu_to_ecef(float(enu[0]), float(enu[1]), float(enu[2]))
        lat, lon, alt = _ecef2geodetic_wgs84(x, y, z)
        return GeodeticPoint(float(lat), float(lon), float(alt))

    def local_ned(self, position_world: np.ndarray, velocity_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ENU position/velocity -> NED about this vehicle's own origin, through ECEF (WGS84)."""
        m, o = self._mission_frame, self._origin_frame
        if o is None or o.point is not self.origin:
            o = self._origin_frame = _TangentFrame(self.origin)
        p0, p1, p2 = np.asarray(position_world, dtype=float).tolist()
        v0, v1, v2 = np.asarray(velocity_world, dtype=float).tolist()
        e, n, u = o.ecef_to_enu(*m.enu_to_ecef(p0, p1, p2))       # pymap3d.ecef2ned: (n, e, -u)
        ve, vn, vu = o.uvw_to_enu(*m.enu_to_uvw(v0, v1, v2))
        return np.array([n, e, -u], dtype=float), np.array([vn, ve, -vu], dtype=float)

    def world_from_local_ned(self, position_ned, velocity_ned) -> tuple[np.ndarray, np.ndarray]:
        """The inverse of :meth:`local_ned`: a local NED setpoint about this vehicle's origin -> world ENU."""
        m, o = self.mission_origin, self.origin
        n, e, d = (float(x) for x in position_ned)
        vn, ve, vd = (float(x) for x in velocity_ned)
        x, y, z = pymap3d.ned2ecef(n, e, d, o.lat_deg, o.lon_deg, o.alt_m)
        pe, pn, pu = pymap3d.ecef2enu(x, y, z, m.lat_deg, m.lon_deg, m.alt_m)
        u, vv, w = pymap3d.enu2uvw(ve, vn, -vd, o.lat_deg, o.lon_deg)
        we, wn, wu = pymap3d.uvw2enu(u, vv, w, m.lat_deg, m.lon_deg)
        return np.array([pe, pn, pu], dtype=float), np.array([we, wn, wu], dtype=float)

    def geodetic(self, position_world: np.ndarray) -> GeodeticPoint:
        """World ENU -> WGS84 (GLOBAL_POSITION_INT, GPS_RAW_INT)."""
        return self._geodetic(np.asarray(position_world, dtype=float))
