"""The shared place of one companion (DESIGN.md "Frames"): its vehicle's local frame -> the mission's ENU origin.

An autopilot's LOCAL_POSITION_NED is relative to its own estimator origin (GPS_GLOBAL_ORIGIN), which two vehicles
never share and which moves when the estimator resets. The mission names one ENU origin (``[world]`` home:
lat, lon, alt); this converts the vehicle's local ENU position and velocity through the global frame (WGS84,
ECEF via pymap3d) into it. Until the autopilot has told its origin there is no mission-frame position. A new
origin is followed: positions after it are converted with it. A malformed origin (NaN, out of range) is dropped
and counted.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
from pymap3d.mathfun import cos, radians, sin

log = logging.getLogger(__name__)

ORIGIN_TOLERANCE_DEG = 1e-7  # a sample's stated origin must equal the mission's to this (~1 cm) ...
ORIGIN_TOLERANCE_M = 0.01  # ... and this in altitude


@dataclass(frozen=True)
class GeoPoint:
    """WGS84 latitude, longitude (deg) and altitude (m AMSL, as MAVLink states origins)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def is_valid(self) -> bool:
        return (all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m))
                and abs(self.lat_deg) <= 90.0 and abs(self.lon_deg) <= 180.0 and abs(self.alt_m) < 1.0e5)

    def same_as(self, other: "GeoPoint") -> bool:
        return (abs(self.lat_deg - other.lat_deg) <= ORIGIN_TOLERANCE_DEG
                and abs(self.lon_deg - other.lon_deg) <= ORIGIN_TOLERANCE_DEG
                and abs(self.alt_m - other.alt_m) <= ORIGIN_TOLERANCE_M)

    def as_list(self) -> list[float]:
        return [float(self.lat_deg), float(self.lon_deg), float(self.alt_m)]


@dataclass
class VehiclePlace:
    """Owns the vehicle's current estimator origin and converts its local ENU states into the mission frame.
    Fed by the vehicle session; does no I/O."""

    mission_origin: GeoPoint
    origin: GeoPoint | None = None
    origin_changes: int = 0  # origins after the first (estimator resets)
    origins_dropped: int = 0  # malformed GPS_GLOBAL_ORIGIN
    _frames: tuple | None = field(default=None, init=False, repr=False, compare=False)  # to_mission's cache

    @property
    def valid(self) -> bool:
        return self.origin is not None

    @property
    def reason(self) -> str:
        return "" if self.valid else "no GPS_GLOBAL_ORIGIN from the autopilot yet: no position in the mission frame"

    def on_origin(self, point: GeoPoint) -> bool:
        """A GPS_GLOBAL_ORIGIN; True if the origin changed."""
        if not point.is_valid():
            self.origins_dropped += 1
            return False
        if self.origin is not None and self.origin.same_as(point):
            return False
        if self.origin is not None:
            self.origin_changes += 1
            log.warning("estimator origin changed %s -> %s: following it", self.origin, point)
        else:
            log.info("estimator origin %s", point)
        self.origin = point
        return True

    def reset(self) -> None:
        self.origin = None

    def to_mission(self, position_enu: np.ndarray, velocity_enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local ENU (about the vehicle's origin) -> mission ENU, through ECEF. Requires ``valid``.

        pymap3d's enu2ecef (about the origin), ecef2enu (about the mission origin), enu2uvw and uvw2enu, with
        the two points' sines, cosines and ECEF positions computed once per origin (the only transcendental
        parts); the per-sample arithmetic is pymap3d's, operation for operation, so bit-identical
        (``tests/test_time_place.py`` checks)."""
        assert self.origin is not None
        if self._frames is None or self._frames[0] is not self.origin:
            self._frames = (self.origin, _trig_and_ecef(self.origin), _trig_and_ecef(self.mission_origin))
        _, (ocl, osl, oco, oso, ox, oy, oz), (mcl, msl, mco, mso, mx, my, mz) = self._frames
        e, n, u = np.asarray(position_enu, dtype=float).tolist()
        ve, vn, vu = np.asarray(velocity_enu, dtype=float).tolist()
        # enu2uvw about the origin (+ its ECEF position for enu2ecef), then uvw2enu about the mission origin
        t, w = ocl * u - osl * n, osl * u + ocl * n
        dx, dy = oco * t - oso * e, oso * t + oco * e
        dx, dy, dz = ox + dx - mx, oy + dy - my, oz + w - mz
        t = mco * dx + mso * dy
        p = (-mso * dx + mco * dy, -msl * t + mcl * dz, mcl * t + msl * dz)
        t, w = ocl * vu - osl * vn, osl * vu + ocl * vn
        dx, dy = oco * t - oso * ve, oso * t + oco * ve
        t = mco * dx + mso * dy
        v = (-mso * dx + mco * dy, -msl * t + mcl * w, mcl * t + msl * w)
        return np.array(p, dtype=float), np.array(v, dtype=float)


def _trig_and_ecef(point: GeoPoint) -> tuple[float, ...]:
    """cos, sin of latitude and longitude, and the ECEF position, of one origin (as pymap3d computes them)."""
    lat, lon = radians(point.lat_deg), radians(point.lon_deg)
    x, y, z = pymap3d.geodetic2ecef(point.lat_deg, point.lon_deg, point.alt_m)
    return tuple(float(c) for c in (cos(lat), sin(lat), cos(lon), sin(lon), x, y, z))
