"""The vehicle session both companions use, against the small real pymavlink autopilot peer of
test_vehicle_link.py over real UDP on loopback: streams requested by name once the autopilot is there, requested
again after a reboot (its clock went backwards, no link loss needed) and after a link loss; heartbeat at 1 Hz;
OFFBOARD requests rate-limited in vehicle time and Hold asked once until a reboot."""

from __future__ import annotations

import time

import numpy as np
import pytest

from offboard.link.session import VehicleSession
from offboard.link.telemetry import LocalPosition, VehicleRestart
from test_vehicle_link import MiniAutopilot, autopilot, link  # noqa: F401 - the same peer and link fixtures

STREAMS = {"LOCAL_POSITION_NED": 25.0, "ATTITUDE": 0.0}


def run(session: VehicleSession, ap: MiniAutopilot, cond, timeout: float = 2.0, heartbeat: bool = True,
        before=None) -> list:
    """Step the session (and the peer) until cond(items); returns every item the session returned."""
    items: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if heartbeat:
            ap.heartbeat()
        if before is not None:
            before()
        ap.pump()
        items.extend(session.step())
        ap.pump()
        if cond(items):
            return items
        time.sleep(0.005)
    raise AssertionError(f"condition not met within {timeout} s; got {[type(i).__name__ for i in items]}")


def interval_requests(ap: MiniAutopilot) -> list[tuple[int, float]]:
    return [(int(m.param1), m.param2) for m in ap.of_type("COMMAND_LONG") if m.command == 511]


def test_streams_by_name_once_connected_and_again_after_a_reboot_without_a_link_loss(link, autopilot):
    session = VehicleSession(link, STREAMS)
    run(session, autopilot, lambda _: session.stream_requests == 1)
    run(session, autopilot, lambda _: len(interval_requests(autopilot)) == 3)
    # SYSTEM_TIME (id 2) at 1 Hz for the shared time base, then the companion's own streams
    assert interval_requests(autopilot) == [(2, pytest.approx(1e6)), (32, pytest.approx(40000.0)), (30, -1.0)]
    # udpin: the first heartbeat goes nowhere (no peer latched yet), the next one a second later
    run(session, autopilot, lambda _: autopilot.of_type("HEARTBEAT"), timeout=1.5)

    autopilot.mav.send(autopilot.mav.local_position_ned_encode(5000, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    run(session, autopilot, lambda items: any(isinstance(i, LocalPosition) for i in items))
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(120, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))  # rebooted
    items = run(session, autopilot, lambda items: any(isinstance(i, LocalPosition) for i in items))
    restart = [i for i in items if isinstance(i, VehicleRestart)]
    assert restart and restart[0].time_boot_s == pytest.approx(0.12) and restart[0].previous_time_boot_s == 5.0
    assert isinstance(items[items.index(restart[0]) + 1], LocalPosition), "reported just before the new sample"
    assert link.connected and session.restarts_seen == 1 and session.stream_requests == 2
    run(session, autopilot, lambda _: len(interval_requests(autopilot)) == 6)


def test_streams_again_after_a_link_loss(link, autopilot):
    session = VehicleSession(link, STREAMS)
    run(session, autopilot, lambda _: session.stream_requests == 1)
    run(session, autopilot, lambda _: not link.connected, heartbeat=False)  # 0.6 s link timeout
    assert session.stream_requests == 1
    run(session, autopilot, lambda _: session.stream_requests == 2)


def test_offboard_rate_limited_in_vehicle_time_and_hold_once_until_a_reboot(link, autopilot):
    session = VehicleSession(link, STREAMS)
    run(session, autopilot, lambda _: link.status is not None)
    assert session.request_offboard(10.0, period_s=0.5)
    assert not session.request_offboard(10.2, period_s=0.5)
    assert session.request_offboard(10.5, period_s=0.5)
    assert session.request_hold() and not session.request_hold()
    run(session, autopilot, lambda _: autopilot.mode_requests == 3)
    assert link.commands_sent(400) == 2  # disarmed: each OFFBOARD request arms first

    autopilot.mav.send(autopilot.mav.local_position_ned_encode(5000, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    run(session, autopilot, lambda items: any(isinstance(i, LocalPosition) for i in items))
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(100, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    run(session, autopilot, lambda items: any(isinstance(i, VehicleRestart) for i in items))
    assert session.request_hold(), "a rebooted autopilot has forgotten the Hold request"
    assert session.request_offboard(0.1, period_s=0.5), "and the OFFBOARD rate limit is on the new clock"


# ---- who flies the vehicle ------------------------------------------------------------------------------------
def _fly_offboard(session: VehicleSession, ap: MiniAutopilot) -> None:
    """Stream a setpoint, ask for OFFBOARD, and step until a heartbeat after the request shows it."""
    run(session, ap, lambda _: session.link.status is not None)
    session.link.send_attitude_target(np.array([1.0, 0.0, 0.0, 0.0]), 0.5, 1000)
    run(session, ap, lambda _: ap.last_setpoint_wall > 0, heartbeat=False)
    assert session.request_offboard(10.0, period_s=0.5)
    run(session, ap, lambda _: session.link.status.offboard and session._flew_offboard)


def test_a_mode_change_nobody_asked_for_releases_the_vehicle_and_offboard_is_never_asked_again(link, autopilot):
    from test_vehicle_link import POSCTL
    session = VehicleSession(link, STREAMS)
    _fly_offboard(session, autopilot)
    assert session.released is None
    autopilot.custom_mode = POSCTL          # the pilot flips the mode switch
    run(session, autopilot, lambda _: session.released is not None)
    assert "POSCTL" in session.released
    requests = autopilot.mode_requests
    for k in range(5):                      # a companion that asked again would take the vehicle back
        assert not session.request_offboard(11.0 + k, period_s=0.5)
    run(session, autopilot, lambda _: False if time.sleep(0.3) else True)
    assert autopilot.mode_requests == requests and autopilot.custom_mode == POSCTL


def test_our_own_hold_request_is_not_a_release(link, autopilot):
    session = VehicleSession(link, STREAMS)
    _fly_offboard(session, autopilot)
    assert session.request_hold()
    run(session, autopilot, lambda _: session.link.status.hold)
    run(session, autopilot, lambda _: False if time.sleep(0.2) else True)
    assert session.released is None


def test_a_mode_change_during_a_link_loss_is_the_failsafe_not_a_release(link, autopilot):
    from test_vehicle_link import HOLD
    session = VehicleSession(link, STREAMS)
    _fly_offboard(session, autopilot)
    run(session, autopilot, lambda _: not link.connected, heartbeat=False)   # 0.6 s of silence
    autopilot.custom_mode = HOLD            # what PX4's offboard-loss failsafe does meanwhile
    run(session, autopilot, lambda _: link.connected and link.status.hold)
    assert session.released is None
    assert session.request_offboard(20.0, period_s=0.5), "the mission re-enters from the failsafe"


def test_a_preflight_offboard_the_session_did_not_ask_for_is_not_ours_to_lose(link, autopilot):
    from test_vehicle_link import HOLD
    session = VehicleSession(link, STREAMS)
    run(session, autopilot, lambda _: link.status is not None)
    link.send_attitude_target(np.array([1.0, 0.0, 0.0, 0.0]), 0.5, 1000)
    run(session, autopilot, lambda _: autopilot.last_setpoint_wall > 0, heartbeat=False)
    link.set_offboard()                     # the preflight's own request, on the link (not the session)
    run(session, autopilot, lambda _: link.status.offboard)
    link.set_hold()                         # and its handover to Hold
    autopilot.custom_mode = HOLD
    run(session, autopilot, lambda _: link.status.hold)
    assert session.released is None


def test_a_reboot_forgets_the_release(link, autopilot):
    from test_vehicle_link import POSCTL
    session = VehicleSession(link, STREAMS)
    _fly_offboard(session, autopilot)
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(5000, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    autopilot.custom_mode = POSCTL
    run(session, autopilot, lambda _: session.released is not None)
    autopilot.mav.send(autopilot.mav.local_position_ned_encode(100, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))
    run(session, autopilot, lambda items: any(isinstance(i, VehicleRestart) for i in items))
    assert session.released is None and session.request_offboard(0.1, period_s=0.5)
