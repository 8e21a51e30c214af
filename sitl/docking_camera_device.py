"""The docking camera as its own MAVLink component, for a carrier whose autopilot is a real PX4.

On the emulated flight controller the camera's LANDING_TARGET goes out on the vehicle's own endpoint
(sitl/wire/endpoint.py). A PX4 vehicle's MAVLink ports belong to PX4, which knows nothing of the camera; on a real
vehicle the camera (or the vision computer behind it) is a device of its own on the vehicle's MAVLink network,
like the docking latch (sitl/docking_latch.py). This is that device: a component of the carrier's system with
MAV_COMP_ID_CAMERA (100) and MAV_TYPE_CAMERA, sending a HEARTBEAT at 1 Hz and every detection of the same camera
model (sitl/wire/docking_camera.py: rate, field of view, noise, dropouts, latency, the same noise stream as the
emulated endpoint's camera for the same seed and vehicle) as LANDING_TARGET, MAV_FRAME_BODY_FRD, position_valid 1.

Which link: the carrier's docking-latch link (one UDP socket per vehicle to the companion's latch port 14600 + i),
with its own component id. The latch port is the companion's window on the vehicle's devices (everything that is
not the autopilot), as one mavlink-router endpoint would be on a real vehicle: one socket, the components told
apart by their compid (the companion's listener takes 25 and 100 there). A port of its own would need a second
socket, command-line option and listener for no gain; the latch component's own id (25) would make the gripper
claim to be a camera.

Time base: ``time_usec`` is the exposure on the carrier's boot clock, as on the emulated endpoint, because the
companion puts the detections on the time axis of its telemetry (``time_boot_ms``). On PX4 that clock is PX4's:
in lockstep it is set by the HIL_SENSOR stamps, ``boot_offset_us + k * dt`` after k physics steps
(sitl/flight/px4/flight_controller.py, ``Px4RotorController.time_usec``). The device reads that clock at every
tick (``boot_clock_us``) and stamps an exposure ``now - exposure`` before it, so the stamp is PX4's clock at the
exposed state whatever the offset between simulation time and PX4's boot.
"""

from __future__ import annotations

import logging
from typing import Callable

import numpy as np

from sitl.config_realism import DockingCameraConfig
from sitl.physics.world import World
from sitl.wire.channel import MavlinkLink, VehicleIdentity
from sitl.wire.codec import mavlink2
from sitl.wire.docking_camera import CAMERA_NOISE_STREAM, DockingCamera, landing_target

log = logging.getLogger(__name__)
M = mavlink2

DOCKING_CAMERA_COMPONENT = M.MAV_COMP_ID_CAMERA
HEARTBEAT_PERIOD_S = 1.0


class DockingCameraDevice:
    """Owns the camera model and its MAVLink encoder on the latch link's transport (which it does not close).

    ``boot_clock_us``: the carrier's boot clock now, in microseconds (PX4: its lockstep clock)."""

    def __init__(self, cfg: DockingCameraConfig, world: World, link: MavlinkLink,
                 boot_clock_us: Callable[[], int], rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.world = world
        self.link = link
        self.boot_clock_us = boot_clock_us
        self.camera = DockingCamera(cfg, rng)
        self._last_heartbeat = -1e18
        self.last_stamp_lag_us: int | None = None   # boot clock now minus the last stamp sent (the latency)

    @classmethod
    def on_latch_link(cls, cfg: DockingCameraConfig, world: World, latch_link: MavlinkLink, sysid: int,
                      boot_clock_us: Callable[[], int], noise_seed: tuple[int, ...]) -> "DockingCameraDevice":
        identity = VehicleIdentity(name=cfg.carrier, sysid=sysid, compid=DOCKING_CAMERA_COMPONENT)
        link = MavlinkLink(f"{cfg.carrier}/camera", latch_link.transport, identity, {})
        log.info("%s: docking camera component %d/%d on the latch link (%s)", cfg.carrier, sysid,
                 DOCKING_CAMERA_COMPONENT, latch_link.transport.describe())
        return cls(cfg, world, link, boot_clock_us, np.random.default_rng([*noise_seed, CAMERA_NOISE_STREAM]))

    def tick(self, now_s: float) -> None:
        """After a physics chunk: the HEARTBEAT once a second, a frame if one is due (from truth now), and the
        detections whose latency has passed."""
        link, camera = self.link, self.camera
        if now_s - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
            self._last_heartbeat = now_s
            link.send(link.factory.heartbeat_encode(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                                    M.MAV_STATE_ACTIVE))
        ready = camera.advance(now_s, self.world.truth)
        if not ready:
            return
        boot_now_us = int(self.boot_clock_us())
        for det in ready:
            usec = boot_now_us - int(round((now_s - det.exposure_s) * 1e6))
            self.last_stamp_lag_us = boot_now_us - usec
            link.send(landing_target(link.factory, det, usec))

    def stats(self):  # noqa: ANN201 - LinkStats
        return self.link.stats()
