"""Simulated sensors for PX4's simulator MAVLink API: HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION.

Input: a rigid-body state in the project's frames (world ENU, body FLU; quaternion (w, x, y, z) body -> world).
Output: pymavlink message objects in PX4's frames (NED / FRD) and units, as PX4's ``SimulatorMavlink.cpp`` reads
them: accel = specific force m/s^2 FRD (at rest z = -g), gyro rad/s FRD, mag gauss FRD, abs_pressure hPa,
pressure_alt m, temperature degC; HIL_GPS lat/lon 1e-7 deg, alt mm AMSL, eph/epv cm, velocities cm/s NED,
cog cdeg (65535 = unknown), time_usec = UTC microseconds.

Noise: white noise plus a slowly drifting bias (random walk) per IMU axis, from a seeded numpy Generator, so a
(seed, trajectory) gives the same readings. PX4 needs *some* noise: with exact readings its EKF2 never reported
a stable heading (see /work/shared/px4/README.md).

The 250 Hz path (``hil_sensor``) uses plain numpy (a 3x3 matrix from the quaternion); scipy's Rotation is used
where the rate is low (HIL_STATE_QUATERNION's NED/FRD quaternion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d
from scipy.spatial.transform import Rotation

# PX4 HIL_SENSOR fields_updated bits (SimulatorMavlink.hpp SensorSource)
ACCEL = 0b111
GYRO = 0b111000
MAG = 0b111000000
BARO = 0b1101000000000            # abs pressure, pressure alt, temperature
DIFF_PRESS = 0b10000000000

# ENU <-> NED (involution) and FLU <-> FRD (involution)
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])

# ISA troposphere (the same constants PX4 uses to turn pressure into altitude with BARO_QNH = 1013.25 hPa)
P0_PA = 101325.0
T0_K = 288.15
LAPSE_K_PER_M = 0.0065
G0 = 9.80665
R_AIR = 287.05287


def isa_pressure_pa(alt_m: float) -> float:
    return P0_PA * (1.0 - LAPSE_K_PER_M * alt_m / T0_K) ** (G0 / (R_AIR * LAPSE_K_PER_M))


def isa_temperature_c(alt_m: float) -> float:
    return T0_K - LAPSE_K_PER_M * alt_m - 273.15


def quat_to_matrix(q) -> np.ndarray:
    """(w, x, y, z) -> 3x3 rotation matrix (vector in body -> vector in world)."""
    w, x, y, z = q
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return np.array([
        [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
    ])


def quat_mul(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


# ENU_TO_NED is a proper rotation (180 deg about (1, 1, 0)/sqrt 2), FLU_TO_FRD 180 deg about x
_Q_ENU_TO_NED = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])
_Q_FLU_TO_FRD = np.array([0.0, 1.0, 0.0, 0.0])


def q_enu_flu_to_ned_frd(q_wxyz) -> np.ndarray:
    """Quaternion (w, x, y, z) body FLU -> world ENU  ==>  body FRD -> world NED (what MAVLink carries).

    R_ned_frd = ENU_TO_NED @ R_enu_flu @ FLU_TO_FRD, as a quaternion product (checked against scipy's
    Rotation in :func:`q_enu_flu_to_ned_frd_scipy`)."""
    q = quat_mul(quat_mul(_Q_ENU_TO_NED, np.asarray(q_wxyz, dtype=float)), _Q_FLU_TO_FRD)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def q_enu_flu_to_ned_frd_scipy(q_wxyz) -> np.ndarray:
    r = ENU_TO_NED @ quat_to_matrix(q_wxyz) @ FLU_TO_FRD
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


@dataclass(frozen=True)
class SensorNoise:
    """Sensor error levels (the defaults are ``[sitl.px4.noise]``'s; a test keeps them equal)."""

    accel_std: float = 0.05           # m/s^2 white, per sample
    accel_bias_rw: float = 0.001      # m/s^2 per sqrt(s) random walk
    gyro_std: float = 0.003           # rad/s
    gyro_bias_rw: float = 0.0001      # rad/s per sqrt(s)
    mag_std: float = 0.002            # gauss
    baro_std_m: float = 0.05          # m of altitude
    baro_bias_rw_m: float = 0.002     # m per sqrt(s)
    gps_pos_std_h: float = 0.02       # m
    gps_pos_std_v: float = 0.04       # m
    gps_vel_std: float = 0.02         # m/s
    gps_bias_std_m: float = 0.0       # m, a slowly wandering GNSS offset per axis (first-order Gauss-Markov) ...
    gps_bias_tau_s: float = 60.0      # ... over this correlation time
    gps_eph_m: float = 0.3            # reported accuracy (EKF2 reads these)
    gps_epv_m: float = 0.4
    satellites: int = 16


def earth_field_ned_gauss(lat_deg: float, lon_deg: float, alt_m: float, decimal_year: float) -> np.ndarray:
    """World Magnetic Model field (north, east, down) in gauss at a place, via pygeomag."""
    from pygeomag import GeoMag
    r = GeoMag().calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=decimal_year)
    return np.array([r.x, r.y, r.z]) * 1e-5     # nT -> gauss


class HilSensors:
    """Turns rigid-body states into PX4's simulator messages. One instance per vehicle: owns the bias states and
    the noise stream; must not send anything (it returns message objects made by the encoder it is handed)."""

    def __init__(self, home_lat_deg: float, home_lon_deg: float, home_alt_m: float, rng: np.random.Generator,
                 noise: SensorNoise = SensorNoise(), utc_epoch_us: int = 1_767_225_600_000_000,
                 gravity: float = 9.81, mag_field_ned_gauss: np.ndarray | None = None) -> None:
        self.lat0, self.lon0, self.alt0 = home_lat_deg, home_lon_deg, home_alt_m
        self.rng = rng
        self.noise = noise
        self.utc_epoch_us = int(utc_epoch_us)   # simulated UTC at sim time 0 (default 2026-01-01T00:00:00Z)
        self.g = gravity
        if mag_field_ned_gauss is None:
            year = 1970.0 + self.utc_epoch_us / 1e6 / (365.25 * 86400.0)
            mag_field_ned_gauss = earth_field_ned_gauss(home_lat_deg, home_lon_deg, home_alt_m, year)
        self.mag_ned = np.asarray(mag_field_ned_gauss, dtype=float)
        self.mag_enu = ENU_TO_NED @ self.mag_ned
        self._accel_bias = np.zeros(3)
        self._gyro_bias = np.zeros(3)
        self._baro_bias = 0.0
        self._last_t: float | None = None
        # drawn only when on, so a world without it keeps its noise sequence; starts from its stationary law
        self._gps_bias = rng.normal(0.0, noise.gps_bias_std_m, 3) if noise.gps_bias_std_m > 0 else np.zeros(3)
        self._gps_t: float | None = None

    # --------------------------------------------------------------- 250 Hz
    def _drift(self, t: float) -> None:
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        if dt > 0.0:
            n = self.noise
            sq = math.sqrt(dt)
            self._accel_bias += self.rng.normal(0.0, n.accel_bias_rw * sq, 3)
            self._gyro_bias += self.rng.normal(0.0, n.gyro_bias_rw * sq, 3)
            self._baro_bias += float(self.rng.normal(0.0, n.baro_bias_rw_m * sq))

    def imu_frd(self, state) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(accel m/s^2 FRD, gyro rad/s FRD, mag gauss FRD, altitude AMSL m), noise-free."""
        r = quat_to_matrix(state.quat)                  # FLU -> ENU
        f_enu = np.asarray(state.acceleration, dtype=float) + np.array([0.0, 0.0, self.g])
        accel = FLU_TO_FRD @ (r.T @ f_enu)
        gyro = FLU_TO_FRD @ np.asarray(state.rates_flu, dtype=float)
        mag = FLU_TO_FRD @ (r.T @ self.mag_enu)
        return accel, gyro, mag, self.alt0 + float(state.position[2])

    def hil_sensor(self, mav, time_usec: int, state, with_mag: bool = True, with_baro: bool = True):
        self._drift(state.time_s)
        n = self.noise
        accel, gyro, mag, alt = self.imu_frd(state)
        rnd = self.rng.normal(0.0, 1.0, 10)
        accel = accel + self._accel_bias + n.accel_std * rnd[0:3]
        gyro = gyro + self._gyro_bias + n.gyro_std * rnd[3:6]
        mag = mag + n.mag_std * rnd[6:9]
        alt_meas = alt + self._baro_bias + n.baro_std_m * rnd[9]
        fields = ACCEL | GYRO | (MAG if with_mag else 0) | (BARO if with_baro else 0)
        return mav.hil_sensor_encode(
            int(time_usec), float(accel[0]), float(accel[1]), float(accel[2]),
            float(gyro[0]), float(gyro[1]), float(gyro[2]), float(mag[0]), float(mag[1]), float(mag[2]),
            isa_pressure_pa(alt_meas) / 100.0, 0.0, float(alt_meas), isa_temperature_c(alt), fields, 0)

    # --------------------------------------------------------------- GPS, 5-10 Hz
    def geodetic(self, position_enu) -> tuple[float, float, float]:
        e, nn, u = (float(x) for x in position_enu)
        lat, lon, h = pymap3d.enu2geodetic(e, nn, u, self.lat0, self.lon0, self.alt0)
        return float(lat), float(lon), float(h)

    def _advance_gps_bias(self, t: float) -> None:
        n = self.noise
        if n.gps_bias_std_m <= 0.0:
            return
        if self._gps_t is not None and t > self._gps_t:
            a = math.exp(-(t - self._gps_t) / n.gps_bias_tau_s)
            step = n.gps_bias_std_m * math.sqrt(1.0 - a * a)
            self._gps_bias = a * self._gps_bias + step * self.rng.normal(0.0, 1.0, 3)
        self._gps_t = t

    def hil_gps(self, mav, state):
        n = self.noise
        self._advance_gps_bias(state.time_s)
        rnd = self.rng.normal(0.0, 1.0, 6)
        p = np.asarray(state.position, dtype=float) + self._gps_bias + np.array(
            [n.gps_pos_std_h * rnd[0], n.gps_pos_std_h * rnd[1], n.gps_pos_std_v * rnd[2]])
        lat, lon, alt = self.geodetic(p)
        v_ned = ENU_TO_NED @ (np.asarray(state.velocity, dtype=float) + n.gps_vel_std * rnd[3:6])
        ground = math.hypot(v_ned[0], v_ned[1])
        cog = int(round(math.degrees(math.atan2(v_ned[1], v_ned[0])) % 360.0 * 100)) % 36000 if ground > 0.2 \
            else 65535
        utc = self.utc_epoch_us + int(round(state.time_s * 1e6))
        return mav.hil_gps_encode(
            utc, 3, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(n.gps_eph_m * 100)), int(round(n.gps_epv_m * 100)), int(round(ground * 100)),
            int(round(v_ned[0] * 100)), int(round(v_ned[1] * 100)), int(round(v_ned[2] * 100)),
            cog, int(n.satellites), 0, 0)

    # --------------------------------------------------------------- ground truth
    def hil_state_quaternion(self, mav, time_usec: int, state):
        q = q_enu_flu_to_ned_frd(state.quat)
        rates = FLU_TO_FRD @ np.asarray(state.rates_flu, dtype=float)
        lat, lon, alt = self.geodetic(state.position)
        v = ENU_TO_NED @ np.asarray(state.velocity, dtype=float)
        a_frd, _, _, _ = self.imu_frd(state)
        def i16(x):
            return int(max(-32768, min(32767, round(x))))
        speed = float(np.linalg.norm(v))
        return mav.hil_state_quaternion_encode(
            int(time_usec), [float(x) for x in q], float(rates[0]), float(rates[1]), float(rates[2]),
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            i16(v[0] * 100), i16(v[1] * 100), i16(v[2] * 100), i16(speed * 100), i16(speed * 100),
            i16(a_frd[0] / self.g * 1000), i16(a_frd[1] / self.g * 1000), i16(a_frd[2] / self.g * 1000))
