"""Frame conversions (world ENU / body FLU <-> MAVLink NED / FRD), the planner's tilt angles, and thrust scaling.

Conventions (DESIGN.md, "Frames"):

- World ENU (x east, y north, z up), body FLU (x forward, y left, z up). MAVLink uses NED and FRD.
  A vector in NED is (y_enu, x_enu, -z_enu); a body vector in FRD is (x_flu, -y_flu, -z_flu).
- Quaternions are (w, x, y, z), Hamilton product, and a quaternion ``q_a_b`` rotates vectors from frame b into
  frame a (v_a = q_a_b * v_b * q_a_b^-1).  So q_ned_frd = q_ned_enu * q_enu_flu * q_flu_frd, which is what
  SET_ATTITUDE_TARGET / ATTITUDE_QUATERNION carry.
- The planner's tilt angles (paper eq. 4): the thrust direction in the world is
  d = [sin(pitch), -sin(roll) cos(pitch), cos(roll) cos(pitch)], independent of yaw; the attitude for
  (roll, pitch, yaw) is R = Rx(roll) Ry(pitch) Rz(yaw) (body FLU -> world ENU), so R e3 == d.
  ``yaw_from_attitude`` is the yaw of that same decomposition, so attitude_from_tilt round-trips exactly.

Rotations use ``scipy.spatial.transform.Rotation`` (scalar-last internally; ``_rotation`` / ``_wxyz`` convert),
except the per-message wire conversions (``quat_ned_frd_to_enu_flu``, ``quat_enu_flu_to_ned_frd``,
``quat_from_euler_zyx``): they run on every telemetry sample and setpoint (50-100 Hz per link), and a profile of a
lockstep trial shows them as the most-called rotation code, where scipy's per-call overhead makes each about 1.7x
slower (85 us vs 51 us for ``quat_ned_frd_to_enu_flu``). Those keep the small Hamilton product below.
Vector functions accept (..., 3) arrays and quaternion functions (..., 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

try:
    # scipy's compiled kernels, which Rotation itself calls for one numpy rotation: its Python-level dispatch
    # costs ~25 us a call, paid three times per control cycle by the per-sample conversions below. They call the
    # same kernels on the same arrays (bit-identical; tests/test_frames.py checks), and fall back to the public
    # API when a scipy without them is installed.
    from scipy.spatial.transform import _rotation_cy as _ROT_KERNELS

    _ROT_KERNELS.from_quat, _ROT_KERNELS.apply, _ROT_KERNELS.from_euler, _ROT_KERNELS.as_quat  # noqa: B018
except (ImportError, AttributeError):  # pragma: no cover - other scipy versions
    _ROT_KERNELS = None

_SQRT_HALF = math.sqrt(0.5)

# q_ned_enu: a 180 deg rotation about the axis (1, 1, 0)/sqrt(2) swaps x/y and flips z.
Q_NED_ENU = np.array([0.0, _SQRT_HALF, _SQRT_HALF, 0.0])
# q_flu_frd: a 180 deg rotation about body x flips y and z.
Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])

UNIT_QUATERNION_TOLERANCE = 1e-3  # PROTOCOL.md: the vehicle rejects quaternions further than this from unit

_E3 = np.array([0.0, 0.0, 1.0])
_ENU_NED_PERMUTATION = np.array([1, 0, 2])
_ENU_NED_SIGNS = np.array([1.0, 1.0, -1.0])
_FLU_FRD_SIGNS = np.array([1.0, -1.0, -1.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector(s) ENU -> NED: (x, y, z) -> (y, x, -z)."""
    v = np.asarray(v, dtype=float)
    return v[..., _ENU_NED_PERMUTATION] * _ENU_NED_SIGNS


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """World vector(s) NED -> ENU; the map is its own inverse."""
    return enu_to_ned(v)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector(s) (or body rates) FLU -> FRD: (x, y, z) -> (x, -y, -z)."""
    return np.asarray(v, dtype=float) * _FLU_FRD_SIGNS


def frd_to_flu(v: np.ndarray) -> np.ndarray:
    """Body vector(s) FRD -> FLU; the map is its own inverse."""
    return flu_to_frd(v)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions (broadcasts over leading axes)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_canonical(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with w >= 0 (q and -q are the same rotation; one sign keeps logs and tests comparable)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def is_unit_quaternion(q: np.ndarray, tol: float = UNIT_QUATERNION_TOLERANCE) -> bool:
    q = np.asarray(q, dtype=float)
    return bool(q.shape == (4,) and np.isfinite(q).all() and abs(math.sqrt(q.dot(q)) - 1.0) <= tol)


def _rotation(q: np.ndarray) -> Rotation:
    """scipy Rotation of (w, x, y, z) quaternion(s), shape (4,) or (N, 4)."""
    q = np.asarray(q, dtype=float)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])


def _wxyz(r: Rotation) -> np.ndarray:
    """(w, x, y, z) quaternion(s) of a scipy Rotation, canonical sign w >= 0."""
    return quat_canonical(r.as_quat()[..., [3, 0, 1, 2]])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) or (N, 3, 3) of unit quaternion(s) (w, x, y, z)."""
    return _rotation(q).as_matrix()


def quat_from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w >= 0) of a 3x3 rotation matrix."""
    return _wxyz(Rotation.from_matrix(np.asarray(m, dtype=float)))


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) v by unit quaternion q (v' = R(q) v)."""
    v = np.asarray(v, dtype=float)
    if v.shape == (3,):
        return _rotate_one(q, v)    # one rotation, one vector (each detection): Rotation's kernels, undispatched
    return _rotation(q).apply(v)


# The per-message conversions of one quaternion run on Python floats: the same products and sums as
# quat_multiply / quat_canonical (element-wise float64 arithmetic is the same IEEE operation either way, and
# numpy's norm over the last axis adds the squares in order), at a tenth of numpy's per-call cost.
_Q_NED_ENU_T = tuple(Q_NED_ENU.tolist())
_Q_FLU_FRD_T = tuple(Q_FLU_FRD.tolist())
_Q_NED_ENU_CONJ_T = tuple(quat_conjugate(Q_NED_ENU).tolist())   # signed zeros kept as numpy makes them
_Q_FLU_FRD_CONJ_T = tuple(quat_conjugate(Q_FLU_FRD).tolist())


def _qmul(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _canonical4_floats(q) -> tuple[float, float, float, float]:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (-w, -x, -y, -z) if w < 0.0 else (w, x, y, z)


def _canonical4(q) -> np.ndarray:
    return np.array(_canonical4_floats(q))


def _single(q) -> list[float] | None:
    """q as 4 Python floats when it is one quaternion (else None: the broadcasting numpy path)."""
    arr = np.asarray(q, dtype=float)
    return arr.tolist() if arr.shape == (4,) else None


def quat_enu_flu_to_ned_frd(q_enu_flu: np.ndarray) -> np.ndarray:
    """Attitude ENU/FLU -> NED/FRD (the MAVLink quaternion), canonical sign w >= 0."""
    one = _single(q_enu_flu)
    if one is not None:
        return _canonical4(_qmul(_qmul(_Q_NED_ENU_T, one), _Q_FLU_FRD_T))
    return quat_canonical(quat_multiply(quat_multiply(Q_NED_ENU, q_enu_flu), Q_FLU_FRD))


def quat_ned_frd_to_enu_flu_floats(q_ned_frd) -> tuple[float, float, float, float]:
    """:func:`quat_ned_frd_to_enu_flu` of one quaternion given as four floats, as four floats (the link's decode)."""
    return _canonical4_floats(_qmul(_qmul(_Q_NED_ENU_CONJ_T, q_ned_frd), _Q_FLU_FRD_CONJ_T))


def quat_ned_frd_to_enu_flu(q_ned_frd: np.ndarray) -> np.ndarray:
    """Attitude NED/FRD -> ENU/FLU; both fixed rotations are their own inverses (180 deg turns)."""
    one = _single(q_ned_frd)
    if one is not None:
        return np.array(quat_ned_frd_to_enu_flu_floats(one))
    return quat_canonical(quat_multiply(quat_multiply(quat_conjugate(Q_NED_ENU), q_ned_frd), quat_conjugate(Q_FLU_FRD)))


def quat_from_euler_zyx_floats(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """:func:`quat_from_euler_zyx` as four floats (the link's decode)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return _canonical4_floats((cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                               cr * cp * sy - sr * sp * cy))


def quat_from_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Aerospace Z-Y-X Euler angles (as MAVLink ATTITUDE reports them in NED/FRD) -> quaternion."""
    return np.array(quat_from_euler_zyx_floats(roll, pitch, yaw))


def euler_zyx_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of the aerospace Z-Y-X convention; used to read NED/FRD attitudes in tests and logs."""
    yaw, pitch, roll = (float(a) for a in _rotation(q).as_euler("ZYX"))
    return roll, pitch, yaw


def thrust_direction(roll: float, pitch: float) -> np.ndarray:
    """The paper's thrust direction in world ENU for the planner's tilt angles (independent of yaw)."""
    cp = math.cos(pitch)
    return np.array([math.sin(pitch), -math.sin(roll) * cp, math.cos(roll) * cp])


def _rotate_one(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``_rotation(q).apply(v)`` for one quaternion (w, x, y, z) and one vector, as Rotation computes it."""
    q = np.asarray(q, dtype=float)
    if _ROT_KERNELS is None or q.shape != (4,):
        return _rotation(q).apply(np.asarray(v, dtype=float))
    quat = _ROT_KERNELS.from_quat(q[[1, 2, 3, 0]][None, :], normalize=True, copy=True, scalar_first=False)
    return _ROT_KERNELS.apply(quat, np.asarray(v, dtype=float)[None, :], inverse=False)[0]


def attitude_from_tilt(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """q_enu_flu of R = Rx(roll) Ry(pitch) Rz(yaw); its body z axis is ``thrust_direction(roll, pitch)``."""
    for name, value in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
        if not math.isfinite(value):
            raise ValueError(f"attitude_from_tilt: {name} is not finite ({value})")
    if _ROT_KERNELS is None:
        return _wxyz(Rotation.from_euler("XYZ", [roll, pitch, yaw]))  # intrinsic X-Y-Z: Rx(roll) Ry(pitch) Rz(yaw)
    raw = _ROT_KERNELS.from_euler("XYZ", np.array([roll, pitch, yaw], dtype=float), degrees=False)
    xyzw = _ROT_KERNELS.as_quat(raw[None, :], canonical=False, scalar_first=False)[0]
    return _canonical4(xyzw[[3, 0, 1, 2]].tolist())                  # _wxyz of the same quaternion


def tilt_from_attitude(q_enu_flu: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) of the planner's model, read from the body z axis in the world (inverse of thrust_direction)."""
    d = _rotate_one(q_enu_flu, _E3)
    pitch = math.atan2(d[0], math.hypot(d[1], d[2]))
    roll = math.atan2(-d[1], d[2])
    return roll, pitch


def yaw_from_attitude(q_enu_flu: np.ndarray) -> float:
    """Yaw of the R = Rx(roll) Ry(pitch) Rz(yaw) decomposition (ENU, 0 = facing east, counter-clockwise).

    That is the third angle of scipy's intrinsic "XYZ" Euler decomposition: the first row of Rx Ry Rz is
    [cos p cos y, -cos p sin y, sin p], so yaw = atan2(-R01, R00). For small tilt this equals the heading of the
    body x axis.
    """
    return float(_rotation(q_enu_flu).as_euler("XYZ")[2])


def thrust_accel_world(q_enu_flu: np.ndarray, thrust_accel: float) -> np.ndarray:
    """World ENU acceleration (m/s^2) that collective thrust ``thrust_accel`` produces at attitude q (no gravity)."""
    return _rotate_one(q_enu_flu, _E3) * float(thrust_accel)


@dataclass(frozen=True)
class ThrustMap:
    """Normalised collective thrust n (0..1, 1 = maximum) <-> thrust acceleration a_T (m/s^2).

    a_T = n * max_thrust_per_mass, linear as PX4 maps it; hover_thrust * max_thrust_per_mass = g is checked by
    the config loader. Values outside the range are clipped (the planner bounds thrust anyway; clipping is the
    last line of defence); NaN/inf is an error, never a command.
    """

    max_thrust_per_mass: float
    hover_thrust: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_thrust_per_mass) and self.max_thrust_per_mass > 0):
            raise ValueError(f"ThrustMap: max_thrust_per_mass must be finite and > 0 (got {self.max_thrust_per_mass})")
        if not (math.isfinite(self.hover_thrust) and 0.0 < self.hover_thrust < 1.0):
            raise ValueError(f"ThrustMap: hover_thrust must be in (0, 1) (got {self.hover_thrust})")

    @classmethod
    def from_vehicle(cls, vehicle: object) -> "ThrustMap":
        """From a ``VehicleConfig`` (``vehicles.<name>`` in the TOML)."""
        return cls(float(vehicle.max_thrust_per_mass), float(vehicle.hover_thrust))  # type: ignore[attr-defined]

    @property
    def hover_accel(self) -> float:
        """a_T at the hover thrust (equals g for a consistent config)."""
        return self.hover_thrust * self.max_thrust_per_mass

    def to_normalised(self, thrust_accel: float) -> float:
        a = float(thrust_accel)
        if not math.isfinite(a):
            raise ValueError(f"ThrustMap.to_normalised: thrust acceleration is not finite ({a})")
        return min(1.0, max(0.0, a / self.max_thrust_per_mass))

    def to_accel(self, thrust_norm: float) -> float:
        n = float(thrust_norm)
        if not math.isfinite(n):
            raise ValueError(f"ThrustMap.to_accel: normalised thrust is not finite ({n})")
        return min(1.0, max(0.0, n)) * self.max_thrust_per_mass
