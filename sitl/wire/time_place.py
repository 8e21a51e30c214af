"""One simulated autopilot's time and place (DESIGN.md "Clocks and rates", "Frames"): its own boot clock, its
simulated UTC, its own estimator origin, and the conversions of world truth into what it reports.

The world frame is ENU about the mission origin (``[world]`` home). Each vehicle boots at its own instant
(``boot_offset_s``: its ``time_boot_ms`` at simulation time 0) and has its own local origin (``origin_offset_m``
from the mission origin, reported as GPS_GLOBAL_ORIGIN and HOME_POSITION); its LOCAL_POSITION_NED is relative to
that origin, and its GLOBAL_POSITION_INT / GPS_RAW_INT are the world position in WGS84, all through pymap3d.
Simulated UTC is an epoch plus simulation time (so speed factors still work), with the configured faults applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d

__all__ = ["GeodeticPoint", "UtcStep", "VehicleTimePlace"]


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
        m = self.mission_origin
        lat, lon, alt = pymap3d.enu2geodetic(float(enu[0]), float(enu[1]), float(enu[2]), m.lat_deg, m.lon_deg,
                                             m.alt_m)
        return GeodeticPoint(float(lat), float(lon), float(alt))

    def local_ned(self, position_world: np.ndarray, velocity_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ENU position/velocity -> NED about this vehicle's own origin, through ECEF (WGS84)."""
        m, o = self.mission_origin, self.origin
        p = np.asarray(position_world, dtype=float)
        v = np.asarray(velocity_world, dtype=float)
        x, y, z = pymap3d.enu2ecef(p[0], p[1], p[2], m.lat_deg, m.lon_deg, m.alt_m)
        n, e, d = pymap3d.ecef2ned(x, y, z, o.lat_deg, o.lon_deg, o.alt_m)
        u, vv, w = pymap3d.enu2uvw(v[0], v[1], v[2], m.lat_deg, m.lon_deg)
        ve, vn, vu = pymap3d.uvw2enu(u, vv, w, o.lat_deg, o.lon_deg)
        return np.array([n, e, d], dtype=float), np.array([vn, ve, -vu], dtype=float)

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
