"""Frames and the attitude loop through the wire: real dock-sitl, real pymavlink client, NED/FRD setpoints.

The configured heading is ENU yaw 0 (facing east), i.e. NED yaw 90 deg: "forward" is +y NED (east) and
"right" is -x NED (south).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from sitl_udp_harness import M, Client, SetpointStreamer, consecutive_free_udp_ports, start_sitl

pytestmark = pytest.mark.integration

OFFBOARD = 0x60000
HOVER = 0.5
YAW_NED = math.pi / 2


def q_ned(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy]


LEVEL = q_ned(0.0, 0.0, YAW_NED)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sitl_flight")
    a, b = consecutive_free_udp_ports()
    remote_base = a.getsockname()[1]
    chaser, target = Client(a, 1), Client(b, 2)
    proc = start_sitl(tmp, remote_base)
    streamer = SetpointStreamer(chaser, LEVEL, HOVER).start()
    try:
        assert chaser.recv("HEARTBEAT", 15) is not None
        yield chaser, streamer
    finally:
        streamer.stop()
        proc.stop()
        chaser.close()
        target.close()


def drain(client: Client) -> dict[str, object]:
    """Read everything queued; return the newest message of each type (so 'now' is the vehicle's now)."""
    latest: dict[str, object] = {}
    while True:
        msg = client.get_nowait()
        if msg is None:
            return latest
        if msg.get_srcSystem() == client.target_system:
            latest[msg.get_type()] = msg


def collect(client: Client, types: set[str], duration_s: float) -> list:
    """Messages of ``types`` whose vehicle time lies within ``duration_s`` of the first one received."""
    out: list = []
    deadline = time.monotonic() + duration_s * 3 + 10
    t_first = None
    while time.monotonic() < deadline:
        msg = client.recv(list(types), 2)
        if msg is None:
            continue
        t = msg.time_boot_ms * 1e-3
        t_first = t if t_first is None else t_first
        if t - t_first > duration_s:
            break
        out.append(msg)
    return out


def enter_offboard_level(chaser: Client, streamer: SetpointStreamer) -> None:
    streamer.q, streamer.thrust = LEVEL, HOVER
    time.sleep(0.3)
    ack = chaser.set_mode(6)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert chaser.recv("HEARTBEAT", 5, lambda m: m.custom_mode == OFFBOARD) is not None
    time.sleep(0.3)


def back_to_hold(chaser: Client, streamer: SetpointStreamer) -> None:
    streamer.q, streamer.thrust = LEVEL, HOVER
    ack = chaser.set_mode(4, 3)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    time.sleep(1.5)  # let the position hold brake before the next manoeuvre


def fly(chaser: Client, streamer: SetpointStreamer, q: list[float], thrust: float, duration_s: float,
        types: set[str]) -> list:
    drain(chaser)
    streamer.q, streamer.thrust = q, thrust
    chaser.setpoint(q, thrust)
    return collect(chaser, types, duration_s)


def test_thrust_above_hover_makes_ned_z_fall(flight):
    chaser, streamer = flight
    enter_offboard_level(chaser, streamer)
    lpn = fly(chaser, streamer, LEVEL, 0.6, 0.8, {"LOCAL_POSITION_NED"})
    back_to_hold(chaser, streamer)
    assert len(lpn) > 20
    assert lpn[-1].z < lpn[0].z - 0.15  # up is -z in NED
    assert lpn[-1].vz < -0.5


def test_nose_down_pitch_accelerates_forward_along_heading(flight):
    chaser, streamer = flight
    enter_offboard_level(chaser, streamer)
    pitch = math.radians(-10.0)  # FRD: negative pitch is nose down
    lpn = fly(chaser, streamer, q_ned(0.0, pitch, YAW_NED), HOVER / math.cos(pitch), 0.6, {"LOCAL_POSITION_NED"})
    back_to_hold(chaser, streamer)
    dvx, dvy = lpn[-1].vx - lpn[0].vx, lpn[-1].vy - lpn[0].vy
    print(f"pitch -10 deg: dvx={dvx:.3f} dvy={dvy:.3f} m/s")
    assert dvy > 0.4            # heading east: forward is +y NED
    assert abs(dvx) < 0.3 * dvy


def test_positive_roll_accelerates_to_the_right_of_the_heading(flight):
    chaser, streamer = flight
    enter_offboard_level(chaser, streamer)
    roll = math.radians(10.0)  # FRD: positive roll is right side down
    lpn = fly(chaser, streamer, q_ned(roll, 0.0, YAW_NED), HOVER / math.cos(roll), 0.6, {"LOCAL_POSITION_NED"})
    back_to_hold(chaser, streamer)
    dvx, dvy = lpn[-1].vx - lpn[0].vx, lpn[-1].vy - lpn[0].vy
    print(f"roll +10 deg: dvx={dvx:.3f} dvy={dvy:.3f} m/s")
    assert dvx < -0.4           # heading east: right is south, -x NED
    assert abs(dvy) < 0.3 * abs(dvx)


def test_ten_degree_roll_step_settles_within_ten_percent_in_300_ms(flight):
    chaser, streamer = flight
    enter_offboard_level(chaser, streamer)
    latest = drain(chaser)
    # Step time: the newest ATTITUDE already out when the step is sent (an upper bound on the delay).
    t_step = latest["ATTITUDE"].time_boot_ms * 1e-3 if "ATTITUDE" in latest else None
    roll = math.radians(10.0)
    q = q_ned(roll, 0.0, YAW_NED)
    streamer.q, streamer.thrust = q, HOVER / math.cos(roll)
    chaser.setpoint(q, HOVER / math.cos(roll))
    att = collect(chaser, {"ATTITUDE"}, 0.7)
    back_to_hold(chaser, streamer)
    assert t_step is not None and len(att) > 50  # 100 Hz stream
    t = np.array([m.time_boot_ms * 1e-3 for m in att])
    r = np.array([m.roll for m in att])
    outside = np.nonzero(np.abs(r - roll) > 0.1 * roll)[0]
    assert len(outside) < len(t)
    t_settle = t[outside[-1] + 1] if len(outside) else t[0]
    print(f"10 deg roll step: settled within 10 % after {t_settle - t_step:.3f} s (vehicle time)")
    assert t_settle - t_step <= 0.3, f"settled after {t_settle - t_step:.3f} s"
    assert t[-1] - t_settle > 0.3  # and stays settled
