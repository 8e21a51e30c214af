"""A docking camera: a relative position sensor on one vehicle that sees a fiducial on the other
(``[sitl.docking_camera]``, off by default).

Why: each vehicle's reported position carries its own slowly wandering bias (``[sitl.sensors]``, GNSS/vision-like,
3 cm in ``configs/realistic.toml``), and the two biases are independent, so the relative position the chaser
computes from the two estimates is off by several centimetres: about the docking cone's width at capture height,
and more than a 5 cm capture sphere. Docking and precision-landing systems close the last metre on a relative
sensor instead: a camera and a fiducial (AprilTag, ArUco, IR beacon), as PX4's precision landing does with
LANDING_TARGET.

The model: a camera at the carrier's centre looking along its body down axis, a fiducial at the seen vehicle's
centre (real extrinsics are calibrated offsets; they cancel out of the relative position the companion wants).
Every 1 / ``rate_hz`` of simulation it exposes; the fiducial is detected when it lies inside the field of view
(``fov_half_angle_deg`` about body down) between ``min_range_m`` and ``max_range_m``, except in a ``dropout``
fraction of frames. A detection is the seen vehicle's centre relative to the carrier's in the carrier's body FRD
frame, from truth at the exposure, with white noise per axis of std ``noise_std_m + noise_per_m * range`` (a pixel
error grows with range). It is sent ``latency_s`` after the exposure as MAVLink LANDING_TARGET: frame
MAV_FRAME_BODY_FRD, x/y/z the position, position_valid 1, type LANDING_TARGET_TYPE_VISION_FIDUCIAL, time_usec the
exposure on the carrier's boot clock; angle_x = atan2(x, z) and angle_y = atan2(y, z) are the image offsets of a
camera looking down. It has no bias of its own: the relative geometry is what it measures.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sitl.config_realism import DockingCameraConfig
from sitl.physics.truth import VehicleTruth
from sitl.wire.codec import mavlink2

__all__ = ["CAMERA_NOISE_STREAM", "DockingCamera", "Detection", "landing_target", "relative_body_frd"]

# the camera's own noise stream under the carrier's noise seed (the same on the emulated endpoint and a PX4 device)
CAMERA_NOISE_STREAM = 0xCA3E


@dataclass(frozen=True)
class Detection:
    exposure_s: float        # simulation time of the exposure
    position_frd: tuple[float, float, float]   # seen vehicle's centre relative to the carrier's, body FRD, m

    @property
    def distance(self) -> float:
        return math.sqrt(sum(c * c for c in self.position_frd))

    @property
    def angles(self) -> tuple[float, float]:
        x, y, z = self.position_frd
        return math.atan2(x, z), math.atan2(y, z)


def relative_body_frd(carrier: VehicleTruth, seen: VehicleTruth) -> np.ndarray:
    """The seen vehicle's centre relative to the carrier's, in the carrier's body FRD frame."""
    w, x, y, z = (float(c) for c in carrier.quaternion)
    r = np.asarray(seen.position, dtype=float) - np.asarray(carrier.position, dtype=float)
    # R^T r with R the body FLU -> world ENU rotation of q (w, x, y, z)
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    flu = rot.T @ r
    return np.array([flu[0], -flu[1], -flu[2]])


class DockingCamera:
    """Exposes at its rate, decides visibility, adds noise, and holds each detection for its latency."""

    def __init__(self, cfg: DockingCameraConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self._period = 1.0 / cfg.rate_hz
        self._next_exposure: float | None = None
        self._cos_fov = math.cos(math.radians(cfg.fov_half_angle_deg))
        self._pending: deque[Detection] = deque()
        self.exposures = 0
        self.detections = 0

    def due(self, now_s: float) -> bool:
        return self._next_exposure is None or now_s >= self._next_exposure - 1e-9

    def expose(self, now_s: float, carrier: VehicleTruth, seen: VehicleTruth) -> None:
        """One frame at ``now_s`` (call when :meth:`due`)."""
        self._next_exposure = (now_s if self._next_exposure is None else self._next_exposure) + self._period
        if self._next_exposure <= now_s:   # a long gap (a paused stack): the next frame one period from now
            self._next_exposure = now_s + self._period
        self.exposures += 1
        cfg = self.cfg
        n = self._rng.standard_normal(4)   # always 4 draws: the stream does not depend on visibility
        r = relative_body_frd(carrier, seen)
        dist = float(np.linalg.norm(r))
        if not (cfg.min_range_m <= dist <= cfg.max_range_m) or r[2] < self._cos_fov * dist:
            return
        if cfg.dropout > 0 and 0.5 * (1.0 + math.erf(n[3] / math.sqrt(2.0))) < cfg.dropout:
            return
        sigma = cfg.noise_std_m + cfg.noise_per_m * dist
        meas = r + sigma * n[:3]
        self.detections += 1
        self._pending.append(Detection(now_s, (float(meas[0]), float(meas[1]), float(meas[2]))))

    def advance(self, now_s: float, truth) -> list[Detection]:  # noqa: ANN001 - name -> VehicleTruth
        """One tick of whoever carries the camera: a frame if one is due (from truth now), then the detections
        whose latency has passed (``truth``: the world's truth by vehicle name)."""
        if self.due(now_s):
            self.expose(now_s, truth(self.cfg.carrier), truth(self.cfg.target))
        return self.ready(now_s)

    def ready(self, now_s: float) -> list[Detection]:
        """Detections whose latency has passed, oldest first."""
        out: list[Detection] = []
        while self._pending and self._pending[0].exposure_s + self.cfg.latency_s <= now_s + 1e-9:
            out.append(self._pending.popleft())
        return out


def landing_target(factory, det: Detection, time_usec: int):  # noqa: ANN001, ANN201 - pymavlink encoder, message
    """A detection as MAVLink LANDING_TARGET: body FRD position (valid), its angles and distance, vision fiducial,
    ``time_usec`` the exposure on the carrier's boot clock."""
    angle_x, angle_y = det.angles
    x, y, z = det.position_frd
    return factory.landing_target_encode(time_usec, 0, mavlink2.MAV_FRAME_BODY_FRD, angle_x, angle_y, det.distance,
                                         0.0, 0.0, x, y, z, (1.0, 0.0, 0.0, 0.0),
                                         mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL, 1)
