"""The SITL's flight-controller side over one World: per vehicle a commander and a MAVLink endpoint.

:class:`SitlStack` is what both clocks drive (the real-time runtime and the lockstep API): one :meth:`tick`
reads every link, runs the commanders, steps physics by one chunk, forwards world events as STATUSTEXT and sends
whatever telemetry is due. Transports are handed in, so UDP and in-memory pipes share every line of this.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from sitl.commander import ArmingChanged, Commander, CommanderParams, FlightMode, ModeChanged
from sitl.mavlink_endpoint import (
    EndpointSettings,
    LinkStats,
    MavlinkLink,
    VehicleEndpoint,
    VehicleIdentity,
    mavlink2,
)
from sitl.transport import Transport

log = logging.getLogger(__name__)
M = mavlink2

VEHICLE_NAMES = ("chaser", "target")
COM_OBL_RC_ACT_HOLD = 5.0  # PX4's enum value for "Hold mode"


CAPTURE_REPEAT_S = 1.0  # re-announce the capture latch this often


@dataclass(frozen=True)
class LinkSpec:
    """One link to build for a vehicle: its name ("offboard", "gcs"), transport and default stream rates."""

    name: str
    transport: Transport
    streams_hz: dict[int, float]
    signing_secret: bytes | None = None  # MAVLink 2 signing on this link (the companion link only)


class SitlStack:
    def __init__(
        self,
        cfg: Any,
        world: Any,
        links: dict[str, list[LinkSpec]],
        *,
        seed: int,
        chunk_steps: int,
        run_dir: Path | None = None,
        unix_epoch_us: int = 0,
    ) -> None:
        self.cfg = cfg
        self.world = world
        self.chunk_steps = chunk_steps
        self.physics_dt = float(cfg.sitl.physics_dt)
        self.endpoints: dict[str, VehicleEndpoint] = {}
        # Orchestrators (the CLI's EVENT lines) subscribe here: {"kind", "t", "vehicle"?, "text", ...}.
        self.on_event: Callable[[dict[str, Any]], None] | None = None
        self._last_capture_announce = -1e18
        params = CommanderParams(
            com_of_loss_t=cfg.sitl.com_of_loss_t,
            hold_land_after_s=cfg.sitl.hold_land_after_s,
            com_disarm_prflt=cfg.sitl.com_disarm_prflt,
        )
        for index, name in enumerate(VEHICLE_NAMES):
            vcfg = cfg.vehicle(name)
            identity = VehicleIdentity(name=name, sysid=vcfg.sysid)
            settings = EndpointSettings(
                hover_thrust=vcfg.hover_thrust,
                position_noise_std=cfg.sitl.position_noise_std,
                velocity_noise_std=cfg.sitl.velocity_noise_std,
                home_lat_deg=cfg.world.home_lat_deg,
                home_lon_deg=cfg.world.home_lon_deg,
                home_alt_m=cfg.world.home_alt_m,
                params=(
                    ("COM_OF_LOSS_T", cfg.sitl.com_of_loss_t),
                    ("COM_OBL_RC_ACT", COM_OBL_RC_ACT_HOLD),
                    ("COM_DISARM_PRFLT", cfg.sitl.com_disarm_prflt),
                    ("MPC_THR_HOVER", vcfg.hover_thrust),
                    ("MAV_SYS_ID", float(vcfg.sysid)),
                ),
                unix_epoch_us=unix_epoch_us,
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
            commander = Commander(params, armed=True, mode=FlightMode.HOLD)
            self.endpoints[name] = VehicleEndpoint(
                identity,
                settings,
                commander,
                world,
                mav_links,
                noise_seed=(int(seed), 0x5117, index),
                landed=lambda n=name: bool(self.world.truth(n).landed),
            )
            # Boot armed in Hold at the start pose (the World places the vehicle; this anchors the hold there).
            world.command_hold(name)
            world.record_mode(name, FlightMode.HOLD.label)

    @property
    def time_s(self) -> float:
        return float(self.world.time_s)

    def poll(self) -> None:
        """Read and act on every link now (between physics chunks)."""
        now = self.time_s
        for endpoint in self.endpoints.values():
            endpoint.poll(now)
        self._run_commanders(now)

    def tick(self, steps: int | None = None) -> None:
        """One chunk: inputs, commanders, physics, world events, telemetry."""
        self.poll()
        self.world.step(self.chunk_steps if steps is None else steps)
        now = self.time_s
        self._run_commanders(now)
        self._forward_world_events()
        self._repeat_capture(now)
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
            self._last_capture_announce = now

    def _run_commanders(self, now: float) -> None:
        for name, endpoint in self.endpoints.items():
            commander = endpoint.commander
            commander.update(now, landed=bool(self.world.truth(name).landed))
            for event in commander.pop_events():
                self._apply(name, endpoint, event)

    def _apply(self, name: str, endpoint: VehicleEndpoint, event: ModeChanged | ArmingChanged) -> None:
        world = self.world
        if isinstance(event, ModeChanged):
            if event.new is FlightMode.HOLD:
                world.command_hold(name)
            elif event.new is FlightMode.LAND:
                world.command_land(name)
            elif event.new is FlightMode.OFFBOARD:
                endpoint.apply_setpoint()
            world.record_mode(name, event.new.label)
            if event.old is not event.new:
                self._notify(
                    {"kind": "mode", "t": event.time_s, "vehicle": name, "mode": event.new.label,
                     "reason": event.reason, "failsafe": event.failsafe}
                )
                if event.failsafe:
                    world.record_event(f"{name}: failsafe: {event.reason} -> {event.new.label}")
                    endpoint.announce(f"Failsafe: {event.reason}, {event.new.label}", M.MAV_SEVERITY_CRITICAL)
                else:
                    endpoint.announce(f"Mode {event.new.label}")
        else:
            if event.armed:
                world.arm(name)
                world.command_hold(name)
                endpoint.announce("Armed")
            else:
                world.disarm(name)
                endpoint.announce(f"Disarmed ({event.reason})")
            world.record_event(f"{name}: {'armed' if event.armed else 'disarmed'} ({event.reason})")
            self._notify({"kind": "armed" if event.armed else "disarmed", "t": event.time_s, "vehicle": name,
                          "reason": event.reason})

    def _forward_world_events(self) -> None:
        for event in self.world.pop_events():
            text = str(getattr(event, "text", event))
            kind = str(getattr(event, "kind", "note"))
            for endpoint in self.endpoints.values():
                endpoint.announce(text, M.MAV_SEVERITY_NOTICE)
            # "captured" is the word orchestrators wait for (dock-demo's is_capture).
            self._notify({"kind": "captured" if kind == "capture" else kind,
                          "t": float(getattr(event, "time_s", self.time_s)), "text": text})

    def _notify(self, payload: dict[str, Any]) -> None:
        if self.on_event is not None:
            self.on_event(payload)

    def link_stats(self) -> list[LinkStats]:
        return [s for endpoint in self.endpoints.values() for s in endpoint.stats()]

    def close(self) -> None:
        for endpoint in self.endpoints.values():
            endpoint.close()
