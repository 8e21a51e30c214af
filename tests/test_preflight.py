"""The companion's preflight (offboard/app/preflight.py) against the small real pymavlink autopilot peer of
test_vehicle_link.py over real UDP: nothing sent to a vehicle already armed in the air (the emulated SITL's boot),
arming and the ground-start origin for one found disarmed, SET_POSITION_TARGET_LOCAL_NED on the wire in NED with
PX4's position-only type mask, and the handover rule ("arrived and settled" on a window, SettleWindow) driven by
synthetic telemetry sequences through the real Preflight in OFFBOARD at its start pose."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from offboard.app.preflight import Preflight, PreflightPhase, PreflightSettings, SettleWindow
from offboard.config import load_offboard_config
from offboard.link.telemetry import LocalPosition, VehicleStatus
from offboard.link.vehicle_link import POSITION_TARGET_POSITION_MASK, VehicleLink
from offboard.app.process import DEFAULT_CONFIG
from test_vehicle_link import HOLD, OFFBOARD, MiniAutopilot

SETTINGS = PreflightSettings(start_enu=(-2.5, 0.0, 1.5), ground_origin_enu=(-2.5, 0.0, 0.026), healthy_s=0.0,
                             command_period_s=0.0)


@pytest.fixture
def pair():
    link = VehicleLink("udpin:127.0.0.1:0", source_system=245, source_component=191, target_system=1)
    ap = MiniAutopilot(link.local_address[1])
    yield link, ap
    ap.close()
    link.close()


def _contact(link: VehicleLink, ap: MiniAutopilot) -> None:
    deadline = time.monotonic() + 2.0
    while link.status is None or link.status.armed != ap.armed:
        assert time.monotonic() < deadline, "no heartbeat"
        ap.heartbeat()
        link.poll()
        time.sleep(0.005)


def _sample(t: float, p=(0.0, 0.0, 0.0)) -> LocalPosition:
    return LocalPosition(t, np.asarray(p, dtype=float), np.zeros(3))


def test_armed_at_first_contact_is_skipped_and_nothing_is_sent(pair):
    link, ap = pair
    ap.armed = True
    _contact(link, ap)
    pre = Preflight(link, SETTINGS)
    assert pre.update(_sample(1.0, (-2.5, 0.0, 1.5))) is False
    assert pre.phase is PreflightPhase.SKIPPED and pre.done and not pre.flew
    assert pre.to_world(_sample(1.0, (1.0, 2.0, 3.0))).position_enu.tolist() == [1.0, 2.0, 3.0]
    time.sleep(0.05)
    ap.pump()
    assert ap.received == []


def test_disarmed_on_the_ground_arms_and_uses_the_ground_start_origin(pair):
    link, ap = pair
    _contact(link, ap)
    link.send_heartbeat()   # no peer latched yet for udpin: harmless
    pre = Preflight(link, SETTINGS)
    assert pre.update(_sample(1.0)) is True          # the frame changed: the caller restarts its estimates
    assert pre.phase is PreflightPhase.ARMING and pre.flew
    assert pre.to_world(_sample(1.0)).position_enu == pytest.approx([-2.5, 0.0, 0.026])
    pre.update(pre.to_world(_sample(1.1)))
    deadline = time.monotonic() + 2.0
    while not any(m.get_type() == "COMMAND_LONG" and m.command == 400 for m in ap.received):
        assert time.monotonic() < deadline, "no arm command"
        ap.pump()
        time.sleep(0.005)
    _contact(link, ap)                                 # the peer armed on the command
    pre.update(pre.to_world(_sample(1.2)))
    assert pre.phase is PreflightPhase.TAKING_OFF


def test_position_target_goes_out_in_ned_with_the_position_only_mask(pair):
    link, ap = pair
    _contact(link, ap)
    assert link.send_position_target(np.array([1.0, 2.0, 3.0]), 0.0, 1234)   # yaw 0 ENU = facing east
    with pytest.raises(ValueError):
        link.send_position_target(np.array([math.nan, 0.0, 0.0]), 0.0, 1)
    deadline = time.monotonic() + 2.0
    while not ap.of_type("SET_POSITION_TARGET_LOCAL_NED"):
        assert time.monotonic() < deadline
        ap.pump()
        time.sleep(0.005)
    (m,) = ap.of_type("SET_POSITION_TARGET_LOCAL_NED")
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -3.0))
    assert m.yaw == pytest.approx(math.pi / 2) and m.coordinate_frame == 1
    assert m.type_mask == POSITION_TARGET_POSITION_MASK == 2552   # what PX4's receiver takes as position-only


def test_settings_from_the_config_put_the_origin_at_the_ground_start():
    cfg = load_offboard_config(DEFAULT_CONFIG)
    s = PreflightSettings.for_vehicle(cfg, "target")
    assert s.start_enu == tuple(cfg.scenario.target_start)
    assert s.ground_origin_enu[:2] == s.start_enu[:2] and 0.0 < s.ground_origin_enu[2] < 0.1


# ---- the handover rule: "arrived and settled" on the window of the last settle_s ----------------------------------

GOAL = np.asarray(SETTINGS.start_enu)
DT = 0.02   # 50 Hz telemetry


def _wait_status(link: VehicleLink, ap: MiniAutopilot, ok: Callable[[VehicleStatus], bool]) -> None:
    deadline = time.monotonic() + 2.0
    while link.status is None or not ok(link.status):
        assert time.monotonic() < deadline, "the peer's heartbeat never showed the state"
        ap.heartbeat()
        link.poll()
        time.sleep(0.005)


def _offboard_at_the_start(link: VehicleLink, ap: MiniAutopilot) -> Preflight:
    """A Preflight that found the vehicle on the ground, saw it armed and hovering in Hold, and is now flying it
    in OFFBOARD at its start pose (its setpoint already there): the next samples decide the handover."""
    _contact(link, ap)
    pre = Preflight(link, SETTINGS)
    pre.update(_sample(0.0, SETTINGS.ground_origin_enu))
    ap.armed, ap.custom_mode = True, HOLD
    _wait_status(link, ap, lambda s: s.armed and s.hold)
    pre.update(_sample(0.02, GOAL))
    assert pre.phase is PreflightPhase.GOING_TO_START
    ap.custom_mode = OFFBOARD
    _wait_status(link, ap, lambda s: s.offboard)
    return pre


def _fly(pre: Preflight, t0: float, positions: Sequence[np.ndarray], velocities: Sequence[np.ndarray]
         ) -> float | None:
    """Feed one sample each DT from t0; the vehicle time of the handover (None if it did not happen)."""
    for k, (p, v) in enumerate(zip(positions, velocities)):
        t = t0 + k * DT
        if pre.update(LocalPosition(t, np.asarray(p, dtype=float), np.asarray(v, dtype=float))):
            assert pre.phase is PreflightPhase.HANDED_OVER and pre.handover_time_s == t
            return t
    assert pre.phase is PreflightPhase.GOING_TO_START
    return None


def _still(n: int, offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
           ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    return [GOAL + np.asarray(offset)] * n, [np.zeros(3)] * n


def test_settles_on_mean_position_while_gusts_keep_the_speed_above_tolerance(pair):
    # Circling 6 cm about a point 10 cm from the start at 1 Hz (0.38 m/s: never under the 0.10 m/s tolerance, the
    # instantaneous rule would wait for ever), with the telemetry's white noise: on average it is there, not drifting.
    rng = np.random.default_rng(7)
    t = np.arange(150) * DT
    ring = 0.06 * np.stack([np.cos(2 * np.pi * t), np.sin(2 * np.pi * t), 0 * t], axis=1)
    ring_v = 0.06 * 2 * np.pi * np.stack([-np.sin(2 * np.pi * t), np.cos(2 * np.pi * t), 0 * t], axis=1)
    positions = GOAL + [0.1, 0.0, 0.0] + ring + rng.normal(0, 0.02, ring.shape)
    velocities = ring_v + rng.normal(0, 0.02, ring.shape)
    assert np.linalg.norm(velocities, axis=1).min() > SETTINGS.speed_tolerance_mps
    pre = _offboard_at_the_start(*pair)
    t0 = 1.0
    handover = _fly(pre, t0, positions, velocities)
    assert handover == pytest.approx(t0 + SETTINGS.settle_s)   # the first full window


def test_does_not_settle_while_passing_through_the_start(pair):
    # Through the start along x at 0.3 m/s: every window's mean is near the start, but it is drifting.
    n = 400
    x = np.linspace(-1.2, 1.2, n)
    positions = [GOAL + [xi, 0.0, 0.0] for xi in x]
    velocities = [np.array([(x[1] - x[0]) / DT, 0.0, 0.0])] * n
    pre = _offboard_at_the_start(*pair)
    assert _fly(pre, 1.0, positions, velocities) is None


def test_does_not_settle_while_swinging_through_the_start_then_does_once_it_holds(pair):
    # Swinging +-0.4 m about the start at 1 Hz: mean position and mean velocity both near zero over a whole period,
    # but samples reach beyond 2 x the tolerance. Then it holds still there: settled one full window later.
    t = np.arange(300) * DT
    positions = [GOAL + [0.4 * math.sin(2 * math.pi * ti), 0.0, 0.0] for ti in t]
    velocities = [np.array([0.4 * 2 * math.pi * math.cos(2 * math.pi * ti), 0.0, 0.0]) for ti in t]
    pre = _offboard_at_the_start(*pair)
    assert _fly(pre, 1.0, positions, velocities) is None
    t_hold = 1.0 + len(t) * DT
    handover = _fly(pre, t_hold, *_still(200))
    last_far = 1.0 + DT * max(k for k, p in enumerate(positions) if np.linalg.norm(p - GOAL) > 0.3)
    assert handover is not None and last_far + SETTINGS.settle_s <= handover <= t_hold + SETTINGS.settle_s


def test_does_not_settle_holding_still_beyond_the_tolerance(pair):
    pre = _offboard_at_the_start(*pair)
    assert _fly(pre, 1.0, *_still(200, offset=(0.0, 0.12, 0.12))) is None    # 0.17 m off, not moving


def test_a_telemetry_gap_starts_the_window_again(pair):
    pre = _offboard_at_the_start(*pair)
    assert _fly(pre, 1.0, *_still(40)) is None                   # 0.78 s of samples: not a full window yet
    t_after_gap = 1.0 + 39 * DT + 0.6                            # 0.6 s without a sample (> 0.5 s)
    assert _fly(pre, t_after_gap, *_still(60)) == pytest.approx(t_after_gap + SETTINGS.settle_s)


def test_leaving_offboard_starts_the_window_again(pair):
    link, ap = pair
    pre = _offboard_at_the_start(link, ap)
    assert _fly(pre, 1.0, *_still(40)) is None
    ap.custom_mode = HOLD
    _wait_status(link, ap, lambda s: not s.offboard)
    assert _fly(pre, 1.8, *_still(10)) is None
    ap.custom_mode = OFFBOARD
    _wait_status(link, ap, lambda s: s.offboard)
    assert _fly(pre, 2.0, *_still(60)) == pytest.approx(3.0)


def test_settle_window_needs_its_full_span_and_restarts_on_a_clock_going_back():
    w = SettleWindow(window_s=1.0, position_tolerance_m=0.15, speed_tolerance_mps=0.1)
    assert not w.stats(GOAL).settled and w.stats(GOAL).samples == 0
    for k in range(50):
        w.add(10.0 + k * DT, GOAL, np.zeros(3))
    assert not w.stats(GOAL).settled and w.stats(GOAL).span_s == pytest.approx(0.98)
    w.add(11.0, GOAL, np.zeros(3))
    w.add(11.0, GOAL + 5.0, np.zeros(3))                         # a repeated time stamp: ignored
    stats = w.stats(GOAL)
    assert stats.settled and stats.samples == 51 and stats.max_error_m == 0.0
    for k in range(60):                                         # the oldest kept is the newest at/before t - 1 s
        w.add(11.02 + k * DT, GOAL, np.zeros(3))
    assert w.stats(GOAL).span_s == pytest.approx(1.0) and w.stats(GOAL).samples == 51
    w.add(3.0, GOAL, np.zeros(3))                                # the vehicle rebooted
    assert w.stats(GOAL).samples == 1 and not w.stats(GOAL).settled


def test_settle_window_refuses_settings_that_could_never_or_always_settle():
    with pytest.raises(ValueError, match="window_s"):
        SettleWindow(window_s=0.0, position_tolerance_m=0.15, speed_tolerance_mps=0.1)
    with pytest.raises(ValueError, match="max_sample_error_factor"):
        SettleWindow(window_s=1.0, position_tolerance_m=0.15, speed_tolerance_mps=0.1, max_sample_error_factor=0.5)
