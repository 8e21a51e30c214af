"""The SITL's vehicles over one World: per vehicle a flight controller and, for the emulated one, its MAVLink
endpoint. A PX4 vehicle has no endpoint here: PX4 owns its MAVLink ports, and what the stack would say on an
endpoint (capture, world events) goes only to the EVENT lines (``on_event``) and the truth log for it.

:class:`SitlStack` is what both clocks drive (the real-time runtime and the lockstep API): one :meth:`tick`
reads every link, runs the flight controllers' time logic, steps physics by one chunk, forwards world events as
STATUSTEXT and sends whatever telemetry is due. Transports are handed in, so UDP and in-memory pipes share every
line of this.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sitl.config import SitlConfig
from sitl.flight.emulated.commander import ArmingChanged, ModeChanged
from sitl.flight.base import FlightController, FlightEvent
from sitl.flight.factory import build_flight_controllers, close_flight_controllers
from sitl.physics.truth import EventKind
from sitl.physics.world import World
from sitl.wire.channel import LinkStats, MavlinkLink, VehicleIdentity
from sitl.wire.codec import mavlink2
from sitl.wire.endpoint import EndpointSettings, VehicleEndpoint
from sitl.wire.telemetry import TelemetrySettings
from sitl.wire.time_place import GeodeticPoint, OriginReset, UtcStep, VehicleTimePlace
from sitl.wire.transport import Transport

log = logging.getLogger(__name__)
M = mavlink2

COM_OBL_RC_ACT_HOLD = 5.0  # PX4's enum value for "Hold mode"
CAPTURE_REPEAT_S = 1.0  # re-announce the capture latch this often


@dataclass(frozen=True)
class LinkSpec:
    """One link to build for a vehicle: its name ("offboard", "gcs"), transport and default stream rates."""

    name: str
    transport: Transport
    streams_hz: dict[int, float]
    signing_secret: bytes | None = None  # MAVLink 2 signing on this link (the companion link only)


def vehicle_time_place(cfg: SitlConfig, name: str, unix_epoch_us: int) -> VehicleTimePlace:
    """One emulated vehicle's boot clock, UTC and estimator origin from ``[vehicles.<name>]`` and its
    ``[[sitl.faults]]``."""
    vcfg = cfg.vehicle(name)
    w = cfg.world
    faults = [f for f in cfg.sitl.faults if f.vehicle == name]
    return VehicleTimePlace(
        GeodeticPoint(w.home_lat_deg, w.home_lon_deg, w.home_alt_m),
        boot_offset_s=vcfg.boot_offset_s,
        origin_offset_m=tuple(vcfg.origin_offset_m),
        utc_epoch_us=unix_epoch_us,
        utc_valid=vcfg.utc == "gps",
        utc_steps=tuple(UtcStep(f.at_s, f.utc_step_s, f.duration_s) for f in faults if f.kind == "utc_step"),
        origin_resets=tuple(OriginReset(f.at_s, tuple(f.origin_shift_m))
                            for f in sorted(faults, key=lambda f: f.at_s) if f.kind == "origin_reset"),
    )


class SitlStack:
    """The composition of one SITL: the World, a flight controller per vehicle, an endpoint per emulated vehicle.

    Owns the order of things in a tick; must not hold vehicle state of its own."""

    def __init__(
        self,
        cfg: SitlConfig,
        world: World,
        links: dict[str, list[LinkSpec]],
        *,
        seed: int,
        chunk_steps: int,
        run_dir: Path | None = None,
        unix_epoch_us: int = 0,
        pace_factor: float = 1.0,
    ) -> None:
        self.cfg = cfg
        self.world = world
        self.chunk_steps = chunk_steps
        self.physics_dt = float(cfg.sitl.physics_dt)
        # pace_factor: how fast a PX4 that has not answered yet (booting) is fed sensor steps, sim s per wall s
        self.controllers: dict[str, FlightController] = build_flight_controllers(
            cfg, world, run_dir=run_dir, pace_factor=pace_factor)
        self.endpoints: dict[str, VehicleEndpoint] = {}
        # Orchestrators (the CLI's EVENT lines) subscribe here: {"kind", "t", "vehicle"?, "text", ...}.
        self.on_event: Callable[[dict[str, Any]], None] | None = None
        self._last_capture_announce = -1e18
        # The docking latch's own MAVLink component for PX4 vehicles (sitl/docking_latch.py); set by the runtime.
        self.latch: Any = None
        # A PX4 carrier's docking camera, its own component on the latch link (sitl/docking_camera_device.py)
        self.camera_device: Any = None
        self._seed = int(seed)
        telemetry = TelemetrySettings(
            position_noise_std=cfg.sitl.position_noise_std,
            velocity_noise_std=cfg.sitl.velocity_noise_std,
            home_lat_deg=cfg.world.home_lat_deg,
            home_lon_deg=cfg.world.home_lon_deg,
            home_alt_m=cfg.world.home_alt_m,
            unix_epoch_us=unix_epoch_us,
            sensors=cfg.sitl.sensors,
        )
        try:
            for index, (name, fc) in enumerate(self.controllers.items()):
                vcfg = cfg.vehicle(name)
                if vcfg.autopilot != "emulated":   # PX4 owns its MAVLink ports; index still counts it (noise seeds)
                    if cfg.sitl.docking_camera.enabled and cfg.sitl.docking_camera.carrier == name:
                        log.info("%s: the docking camera reports as its own component on the %s vehicle's latch "
                                 "link (attach_devices)", name, vcfg.autopilot)
                    for spec in links.get(name, []):
                        log.warning("%s: no SITL endpoint for a %s vehicle; link %s not used", name, vcfg.autopilot,
                                    spec.name)
                    world.record_mode(name, getattr(fc, "mode_label", vcfg.autopilot))
                    continue
                identity = VehicleIdentity(name=name, sysid=vcfg.sysid)
                camera = cfg.sitl.docking_camera
                settings = EndpointSettings(
                    telemetry=telemetry,
                    time_place=vehicle_time_place(cfg, name, unix_epoch_us),
                    camera=camera if camera.enabled and camera.carrier == name else None,
                    params=(
                        ("COM_OF_LOSS_T", cfg.sitl.com_of_loss_t),
                        ("COM_OBL_RC_ACT", COM_OBL_RC_ACT_HOLD),
                        ("COM_DISARM_PRFLT", cfg.sitl.com_disarm_prflt),
                        ("MPC_THR_HOVER", vcfg.hover_thrust),
                        ("MAV_SYS_ID", float(vcfg.sysid)),
                    ),
                )
                mav_links = [
                    MavlinkLink(
                        f"{name}/{spec.name}",
                        spec.transport,
                        identity,
                        spec.streams_hz,
                        tlog_path=(run_dir / f"{name}_{spec.name}.tlog") if run_dir is not None else None,
                        unix_epoch_us=unix_epoch_us,
                        signing_secret=spec.signing_secret,
                    )
                    for spec in links.get(name, [])
                ]
                self.endpoints[name] = VehicleEndpoint(identity, settings, fc, world, mav_links,
                                                       noise_seed=(int(seed), 0x5117, index))
                errors = self.endpoints[name].telemetry.errors
                if cfg.sitl.sensors.flight_controller_on_estimate and errors is not None:
                    fc.fly_on_estimate(errors)   # the estimate it reports is the one it flies on
                world.record_mode(name, fc.mode.label)
        except BaseException:
            close_flight_controllers(self.controllers)   # no PX4 may outlive a stack that failed to build
            raise

    def attach_devices(self, latch: Any) -> None:
        """The devices of PX4 vehicles on their latch links (``latch``: sitl/docking_latch.py's links): the latch
        itself, and the docking camera when its carrier is one of them (its own component on the same link)."""
        self.latch = latch
        camera = self.cfg.sitl.docking_camera
        if not camera.enabled or camera.carrier not in latch.links:
            return
        from sitl.docking_camera_device import DockingCameraDevice

        names = list(self.controllers)
        rotor = getattr(self.controllers[camera.carrier], "rotor", None)
        if rotor is None:   # only a PX4 carrier has a latch link (and its lockstep clock)
            raise ValueError(f"{camera.carrier}: a docking camera device needs a PX4 flight controller")
        self.camera_device = DockingCameraDevice.on_latch_link(
            camera, self.world, latch.links[camera.carrier], self.cfg.vehicle(camera.carrier).sysid,
            lambda: rotor.time_usec, (self._seed, 0x5117, names.index(camera.carrier)))

    @property
    def time_s(self) -> float:
        return float(self.world.time_s)

    def poll(self) -> None:
        """Read and act on every link now (between physics chunks)."""
        now = self.time_s
        for endpoint in self.endpoints.values():
            endpoint.poll(now)
        self._run_controllers(now)

    def tick(self, steps: int | None = None) -> None:
        """One chunk: inputs, flight-controller time logic, physics, world events, telemetry."""
        self.poll()
        self.world.step(self.chunk_steps if steps is None else steps)
        now = self.time_s
        self._run_controllers(now)
        self._forward_world_events()
        self._repeat_capture(now)
        if self.latch is not None:
            self.latch.tick(now)
        if self.camera_device is not None:
            self.camera_device.tick(now)
        for endpoint in self.endpoints.values():
            endpoint.emit(now)

    def _repeat_capture(self, now: float) -> None:
        """While latched, say so again once a second: a STATUSTEXT lost on a lossy link must not leave the
        companion believing it is still approaching (the latch is a state, not only an event)."""
        capture = self.world.capture_time_s
        if capture is None:
            return
        if now - self._last_capture_announce >= CAPTURE_REPEAT_S:
            if self._last_capture_announce > -1e9:
                text = f"Docking captured t={capture:.3f} (latched)"
                for endpoint in self.endpoints.values():
                    endpoint.announce(text, M.MAV_SEVERITY_NOTICE)
                if self.latch is not None:
                    self.latch.announce(text, M.MAV_SEVERITY_NOTICE)
            self._last_capture_announce = now

    def _run_controllers(self, now: float) -> None:
        for name, fc in self.controllers.items():
            fc.update(now)
            for event in fc.pop_events():
                self._report(name, self.endpoints.get(name), event)

    def _report(self, name: str, endpoint: VehicleEndpoint | None,
                event: ModeChanged | ArmingChanged | FlightEvent) -> None:
        """A flight controller's decision, already applied: into the truth log, the EVENT lines and STATUSTEXT."""
        world = self.world
        if isinstance(event, FlightEvent):
            world.record_event(event.text)
            self._notify({"kind": event.kind, "t": event.time_s, "vehicle": name, "text": event.text})
            return
        say = endpoint.announce if endpoint is not None else (lambda text, severity=None: None)
        if isinstance(event, ModeChanged):
            world.record_mode(name, event.new.label)
            if event.old is not event.new:
                self._notify(
                    {"kind": "mode", "t": event.time_s, "vehicle": name, "mode": event.new.label,
                     "reason": event.reason, "failsafe": event.failsafe}
                )
                if event.failsafe:
                    world.record_event(f"{name}: failsafe: {event.reason} -> {event.new.label}")
                    say(f"Failsafe: {event.reason}, {event.new.label}", M.MAV_SEVERITY_CRITICAL)
                else:
                    say(f"Mode {event.new.label}")
        else:
            say("Armed" if event.armed else f"Disarmed ({event.reason})")
            world.record_event(f"{name}: {'armed' if event.armed else 'disarmed'} ({event.reason})")
            self._notify({"kind": "armed" if event.armed else "disarmed", "t": event.time_s, "vehicle": name,
                          "reason": event.reason})

    def _forward_world_events(self) -> None:
        for event in self.world.pop_events():
            for endpoint in self.endpoints.values():
                endpoint.announce(event.text, M.MAV_SEVERITY_NOTICE)
            if self.latch is not None and event.kind is EventKind.CAPTURE:
                self.latch.announce(event.text, M.MAV_SEVERITY_NOTICE)
            # "captured" is the word orchestrators wait for (dock-demo's is_capture).
            kind = "captured" if event.kind is EventKind.CAPTURE else event.kind.value
            self._notify({"kind": kind, "t": float(event.time_s), "text": event.text})

    def _notify(self, payload: dict[str, Any]) -> None:
        if self.on_event is not None:
            self.on_event(payload)

    def link_stats(self) -> list[LinkStats]:
        latch = [] if self.latch is None else self.latch.stats()
        if self.camera_device is not None:
            latch.append(self.camera_device.stats())
        return [s for endpoint in self.endpoints.values() for s in endpoint.stats()] + latch

    def close(self) -> None:
        try:
            for endpoint in self.endpoints.values():
                endpoint.close()
            if self.latch is not None:
                self.latch.close()
        finally:
            close_flight_controllers(self.controllers)   # stops every PX4 this stack started
