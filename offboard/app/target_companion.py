"""The target's companion process (`dock-target`): reads its own flight controller's telemetry over MAVLink and
shares the target's state on Zenoh (`<prefix>/<name>/state`) with a liveliness token (`<prefix>/<name>/alive`).

It publishes what its autopilot reports (LOCAL_POSITION_NED + attitude), rate-limited in vehicle time to
`zenoh.publish_rate_hz`; the chaser does the filtering. Samples are in the mission frame (the session converts
through the autopilot's GPS_GLOBAL_ORIGIN) and stamped in the shared time base (UTC from the autopilot, or the host
clock when configured); without a time base nothing is published and the status says why.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import asdict
from collections.abc import Callable

import numpy as np

from offboard.app.preflight import Preflight, PreflightSettings
from offboard.app.target_flight import TargetMotionCommander
from offboard.config import OffboardConfig
from offboard.link.timebase import TimeBase
from offboard.sharing.target_state import SCHEMA_VERSION, TargetState, encode, new_epoch, sealer
from offboard.link.session import VehicleSession
from offboard.link.vehicle_link import Attitude, LocalPosition, VehicleLink, VehicleRestart
from offboard.sharing.zenoh_link import ZenohLink

log = logging.getLogger(__name__)

# What the target publishes: its position and attitude, at the chaser's telemetry rate.
STREAMS_HZ = {"LOCAL_POSITION_NED": 50.0, "ATTITUDE_QUATERNION": 50.0}


class TargetPublisher:
    """Turns the vehicle's telemetry into TargetState samples; `publish` is any bytes sink (a Zenoh publisher or
    a lockstep channel). Owns the sequence number, the epoch and the publish rate limit; does no filtering (the
    chaser does) and never talks to the autopilot."""

    def __init__(self, cfg: OffboardConfig, name: str, publish: Callable[[bytes], None]) -> None:
        self.cfg = cfg
        self.name = name
        self._publish = publish
        self._seal = sealer(cfg, name)  # HMAC seal when zenoh.auth_key is set, else the bare payload
        self._period = 1.0 / cfg.zenoh.publish_rate_hz
        self._last_t = -np.inf
        self._quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.seq = 0
        self.epoch = new_epoch()  # a restarted companion is told apart from a replay
        self.vehicle_time_s: float | None = None
        self.time_base: TimeBase | None = None  # the session's; None: the vehicle clock is taken as the shared one
        w = cfg.world
        self._origin = np.array([w.home_lat_deg, w.home_lon_deg, w.home_alt_m])
        self.withheld = 0  # samples not published: no shared time base
        self._said_why = False

    def handle(self, item: object) -> None:
        if isinstance(item, VehicleRestart):
            self._last_t = -np.inf  # autopilot rebooted: its clock restarted
        elif isinstance(item, Attitude):
            self._quaternion = np.asarray(item.quaternion_enu_flu, dtype=float)
        elif isinstance(item, LocalPosition):
            t = item.time_boot_s
            self.vehicle_time_s = t
            if t - self._last_t < self._period - 1e-6:
                return
            self._last_t = t
            utc = t if self.time_base is None else self.time_base.utc_from_boot(t)
            if utc is None:
                self.withheld += 1
                if not self._said_why:
                    log.warning("not publishing target samples: %s", self.time_base.reason)
                    self._said_why = True
                return
            self.seq += 1
            state = TargetState(
                schema=SCHEMA_VERSION,
                vehicle=self.name,
                frame=self.cfg.world.frame,
                seq=self.seq,
                time_utc_s=utc,
                position=np.asarray(item.position_enu, dtype=float),
                velocity=np.asarray(item.velocity_enu, dtype=float),
                quaternion=self._quaternion,
                origin=self._origin,
                time_base=self.cfg.zenoh.time_base,
                epoch=self.epoch,
            )
            self._publish(self._seal(encode(state)))


class TargetCompanion:
    """One cycle at a time: the vehicle session (heartbeat, stream requests, renewed after a link loss or an
    autopilot reboot), the preflight (a vehicle found on the ground is flown to its start pose first; one found
    airborne is not touched), telemetry -> published samples (world frame; none while the preflight flies), and,
    once handed over, the scenario's motion if it has one. Clock-agnostic (wall or sim). Owns the session and
    the preflight; the link and the publisher's sink belong to the caller."""

    def __init__(self, link: VehicleLink, publisher: TargetPublisher,
                 clock: Callable[[], float] = time.monotonic, preflight: Preflight | None = None,
                 motion: TargetMotionCommander | None = None, fly_when_found_airborne: bool = False) -> None:
        self.link = link
        self.publisher = publisher
        self.session = VehicleSession.for_config(publisher.cfg, link, STREAMS_HZ, clock=clock)
        publisher.time_base = self.session.time_base
        cfg = publisher.cfg
        self.preflight = preflight or Preflight(
            link, PreflightSettings.for_vehicle(cfg, publisher.name), place=self.session.place)
        self.motion = motion
        # A vehicle found airborne is someone's to fly (a kinematic target moved by the simulator, a user's hover):
        # its motion is flown only if it flew up itself, unless the caller owns the vehicle (the lockstep trial's
        # rigid target, which starts in the air at its start pose).
        self.fly_when_found_airborne = fly_when_found_airborne

    def step(self) -> None:
        newest: LocalPosition | None = None
        for item in self.session.step():
            if isinstance(item, VehicleRestart):
                self.preflight.reset()
            elif isinstance(item, LocalPosition):
                item = newest = self.preflight.to_world(item)
            if not self.preflight.phase.flying:
                self.publisher.handle(item)
        if not self.preflight.done:
            self.preflight.update(newest)
        elif (self.motion is not None and (self.preflight.flew or self.fly_when_found_airborne)
              and newest is not None):
            self.motion.step(newest, self.preflight, self.session)


def run_target(
    cfg: OffboardConfig,
    connection: str,
    stop: threading.Event,
    name: str = "target",
    target_system: int | None = None,
    vehicle_clock=None,
    health=None,
    chaser_name: str = "chaser",
) -> dict[str, object]:
    link = VehicleLink(
        connection,
        source_system=cfg.link.source_system,
        source_component=cfg.link.source_component,
        target_system=target_system or cfg.vehicles.target.sysid,
        signing_key=cfg.link.signing_key,
    )
    zenoh = ZenohLink(cfg.zenoh)
    try:
        zenoh.open()
        zenoh.declare_liveliness(zenoh.alive_key(name))
        publisher = TargetPublisher(cfg, name, zenoh.publisher(zenoh.state_key(name)))
        motion = None
        if cfg.scenario.target_motion != "stationary":
            # A moving target starts its motion once the chaser says it is ready (its liveliness token), so that a
            # chaser still climbing to its own start does not find the target metres away.
            chaser_ready = zenoh.liveliness_watch(zenoh.alive_key(chaser_name))
            motion = TargetMotionCommander.for_config(cfg, link, lambda: chaser_ready.alive)
        companion = TargetCompanion(link, publisher, preflight=None, motion=motion)
        while not stop.is_set():
            companion.step()
            if health is not None:
                health.beat(time.monotonic())
            if vehicle_clock is not None:
                vehicle_clock.time_s = link.vehicle_time_s  # also while the preflight flies (nothing published)
            time.sleep(0.001)
        return {"published": publisher.seq, "withheld": publisher.withheld,
                "sharing": companion.session.sharing_status, "link": asdict(link.counters),
                "preflight": companion.preflight.phase.value,
                "keepout_samples": 0 if motion is None else motion.keepout_samples}
    finally:
        link.close()
        zenoh.close()
