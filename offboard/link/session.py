"""The companion's session with its own autopilot: the policy both companions (chaser and target) share.

What a companion must do on any MAVLink link to keep it useful (PROTOCOL.md): send its HEARTBEAT at 1 Hz, ask for
the telemetry streams it needs (by message name) once the autopilot is there, and ask again whenever the autopilot
may have forgotten them: after a link loss (nothing from it for the link timeout) and after a reboot (its clock,
``time_boot_ms`` of LOCAL_POSITION_NED, went backwards), since a restarted autopilot streams only its own defaults.
It also carries the mode requests (OFFBOARD, rate-limited in vehicle time; Hold, once) so that a reboot forgets
them too.

Who flies the vehicle: once a heartbeat has shown the OFFBOARD we asked for, a later heartbeat in another mode that
we did not ask for (a pilot's switch, a ground station's command, PX4's offboard-loss failsafe with our link
still up) releases the vehicle: ``released`` says why, and OFFBOARD is never asked for again until the autopilot
restarts. A companion that asked again would take the vehicle back from whoever just took it (PX4 grants OFFBOARD
to any client whose setpoints stream). A mode change during a link loss is not a release: nothing was heard, and
the failsafe that PX4 flies then is the one the mission re-enters from when the link is back.

Time and place (DESIGN.md): the session feeds the vehicle's ``TimeBase`` (SYSTEM_TIME, TIMESYNC at 1 Hz) and
``VehiclePlace`` (GPS_GLOBAL_ORIGIN, asked for until it comes and after a reboot), and hands on every position
already converted into the mission frame; positions before the autopilot has told its origin are withheld
(counted in ``positions_withheld``).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping

from offboard.link.place import GeoPoint, VehiclePlace
from offboard.link.telemetry import GlobalOrigin, LinkEvent, LocalPosition, SystemTime, TimesyncReply, VehicleRestart
from offboard.link.timebase import TimeBase
from offboard.link.vehicle_link import MAV_CMD_DO_SET_MODE, VehicleLink

log = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 1.0
TIMESYNC_PERIOD_S = 1.0
ORIGIN_REQUEST_PERIOD_S = 1.0
TIME_PLACE_STREAMS_HZ = {"SYSTEM_TIME": 1.0}


class VehicleSession:
    """Owns the companion's side of the conversation with one autopilot over one ``VehicleLink``: heartbeat,
    stream requests and their renewal, and the mode requests.

    It does not interpret telemetry beyond noticing a reboot, and does not own the link (the caller opens and
    closes it). ``step()`` must be the only reader of ``link.poll()``; it returns what the poll decoded, with a
    ``VehicleRestart`` record just before the first position sample on a restarted clock.
    """

    def __init__(self, link: VehicleLink, streams_hz: Mapping[str, float],
                 clock: Callable[[], float] = time.monotonic, time_base: TimeBase | None = None,
                 mission_origin: GeoPoint | None = None) -> None:
        self.link = link
        self.streams_hz = {**TIME_PLACE_STREAMS_HZ, **dict(streams_hz)}
        self._clock = clock
        self.time_base = time_base or TimeBase()
        # without a mission origin (tests of the session alone) positions pass through in the vehicle's own frame
        self.place = None if mission_origin is None else VehiclePlace(mission_origin)
        self._last_timesync = -math.inf
        self._last_origin_request = -math.inf
        self.positions_withheld = 0  # positions before the autopilot told its origin
        self._last_heartbeat = -math.inf
        self._streams_requested = False
        self._last_position_t: float | None = None
        self._last_offboard_request_t = -math.inf
        self._offboard_request_wall: float | None = None   # the link's clock when OFFBOARD was last asked for
        self._hold_requested = False
        self._flew_offboard = False   # a heartbeat after our OFFBOARD request showed OFFBOARD (since the link came up)
        self.released: str | None = None   # why the vehicle is no longer ours to fly (None: it is)
        self.stream_requests = 0  # times the streams were (re-)requested
        self.restarts_seen = 0  # autopilot reboots noticed (its clock went backwards)

    @classmethod
    def for_config(cls, cfg, link: VehicleLink, streams_hz: Mapping[str, float],  # noqa: ANN001 - OffboardConfig
                   clock: Callable[[], float] = time.monotonic) -> "VehicleSession":
        """A session with the config's time base (``zenoh.time_base``, step rules) and mission origin
        (``[world]`` home)."""
        z, w = cfg.zenoh, cfg.world
        time_base = TimeBase(z.time_base, z.utc_step_threshold_s, z.utc_step_confirm_s)
        return cls(link, streams_hz, clock=clock, time_base=time_base,
                   mission_origin=GeoPoint(w.home_lat_deg, w.home_lon_deg, w.home_alt_m))

    def step(self) -> list[object]:
        """Heartbeat when due, everything the link has decoded since the last call, then the stream request if the
        autopilot is there and has not got it (first contact, after a link loss or a reboot). Never blocks."""
        now = self._clock()
        if now - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
            self.link.send_heartbeat()
            self._last_heartbeat = now
        items: list[object] = []
        for item in self.link.poll():
            if isinstance(item, LocalPosition):
                previous = self._last_position_t
                if previous is not None and item.time_boot_s < previous:
                    log.warning("vehicle clock went backwards (%.3f -> %.3f): the autopilot restarted", previous,
                                item.time_boot_s)
                    items.append(VehicleRestart(item.time_boot_s, previous))
                    self._on_restart()
                self._last_position_t = item.time_boot_s
                self.time_base.on_position(item.time_boot_s)
                item = self._in_mission_frame(item)
                if item is None:
                    continue
            elif isinstance(item, SystemTime):
                self.time_base.on_system_time(item.time_unix_us, item.time_boot_s)
            elif isinstance(item, TimesyncReply):
                self.time_base.on_timesync(item.tc1_ns, item.ts1_ns, item.rx_ns)
            elif isinstance(item, GlobalOrigin) and self.place is not None:
                self.place.on_origin(GeoPoint(item.lat_deg, item.lon_deg, item.alt_m))
            elif isinstance(item, LinkEvent) and not item.connected:
                self._streams_requested = False  # a restarted autopilot starts with its default stream rates
                # what the vehicle did while we heard nothing is its failsafe, not a release; the last heartbeat
                # (OFFBOARD, perhaps) is stale until a new one comes
                self._flew_offboard = False
                self._offboard_request_wall = None
            items.append(item)
        self._watch_mode()
        if self.link.connected and not self._streams_requested:
            self.link.request_rates(self.streams_hz)
            self._streams_requested = True
            self.stream_requests += 1
        if self.link.connected:
            self._time_and_place(now)
        return items

    def _in_mission_frame(self, item: LocalPosition) -> LocalPosition | None:
        if self.place is None:
            return item
        if not self.place.valid:
            self.positions_withheld += 1
            return None
        p, v = self.place.to_mission(item.position_enu, item.velocity_enu)
        return LocalPosition(item.time_boot_s, p, v)

    def _time_and_place(self, now: float) -> None:
        if now - self._last_timesync >= TIMESYNC_PERIOD_S:
            self.link.send_timesync_request(int(round(self._clock() * 1e9)))
            self._last_timesync = now
        origin_due = now - self._last_origin_request >= ORIGIN_REQUEST_PERIOD_S
        if self.place is not None and not self.place.valid and origin_due:
            self.link.request_message("GPS_GLOBAL_ORIGIN")
            self._last_origin_request = now

    @property
    def sharing_status(self) -> str:
        """Whether this vehicle can share time and place with the other one, and if not why."""
        reasons = [r for r in (self.time_base.reason, "" if self.place is None else self.place.reason) if r]
        return "; ".join(reasons) if reasons else f"ok ({self.time_base.status})"

    def _on_restart(self) -> None:
        self.restarts_seen += 1
        self._flew_offboard = False
        self._offboard_request_wall = None
        self.released = None      # a rebooted autopilot: the mission starts again from CONNECT
        self._streams_requested = False
        self._last_offboard_request_t = -math.inf
        self._hold_requested = False
        self.time_base.reset()  # a new boot clock and, after an estimator restart, perhaps a new origin
        if self.place is not None:
            self.place.reset()
        self._last_origin_request = -math.inf

    # ---- modes ----------------------------------------------------------------------------------------------
    def _watch_mode(self) -> None:
        status = self.link.status
        if status is None or self.released is not None:
            return
        asked = self._offboard_request_wall
        if status.offboard:
            if asked is not None and status.last_heartbeat_wall >= asked:
                self._flew_offboard = True
        elif self._flew_offboard and not self._hold_requested:
            self.released = (f"the vehicle left OFFBOARD for {status.mode_name} without our request "
                             "(a pilot, a ground station or a failsafe): not asking for OFFBOARD again")
            log.warning("%s", self.released)

    @property
    def offboard(self) -> bool:
        """The autopilot's last heartbeat reported OFFBOARD."""
        status = self.link.status
        return status is not None and status.offboard

    @property
    def commands_fly(self) -> bool:
        """Our setpoints are what the vehicle flies: its last heartbeat reported OFFBOARD, or the autopilot accepted
        our OFFBOARD request after that heartbeat (heartbeats come at 1 Hz; PX4 switches when it accepts). False
        while it holds on its own with our setpoints streaming (PX4 takes OFFBOARD only once they stream)."""
        status = self.link.status
        if status is None:
            return False
        if status.offboard:
            return True
        ack = self.link.ack(MAV_CMD_DO_SET_MODE)
        asked = self._offboard_request_wall
        return (ack is not None and ack.accepted and asked is not None and not self._hold_requested
                and ack.wall_time >= asked and ack.wall_time > status.last_heartbeat_wall)

    def request_offboard(self, t: float, period_s: float, arm: bool = True) -> bool:
        """Ask for OFFBOARD (arming first if disarmed) unless the autopilot is already in it, was asked less than
        ``period_s`` of vehicle time ago, or the vehicle was released (see the module docstring); True if asked.
        PX4 accepts OFFBOARD only while setpoints stream: the caller sends some first. ``arm=False``: a disarmed
        vehicle is asked for the mode only (the target's path commander: a landed target is not to take off)."""
        status = self.link.status
        if (status is None or status.offboard or self.released is not None
                or t - self._last_offboard_request_t < period_s):
            return False
        if arm and not status.armed:
            self.link.arm()
        # the first request since the last heartbeat: an ack after it is the switch (a repeat while the heartbeat
        # still shows the old mode must not void an ack already received)
        asked = self._offboard_request_wall
        if asked is None or asked <= status.last_heartbeat_wall:
            self._offboard_request_wall = self.link.wall_time()
        self.link.set_offboard()
        self._last_offboard_request_t = t
        log.info("requesting OFFBOARD (vehicle in %s)", status.mode_name)
        return True

    def request_hold(self) -> bool:
        """Ask for Hold once (until the autopilot restarts); True if this call asked."""
        if self._hold_requested:
            return False
        self.link.set_hold()
        self._hold_requested = True
        return True
