"""dock-sitl over real UDP with a real pymavlink client: identity, commands, OFFBOARD entry and offboard loss."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from sitl_udp_harness import CONFIG, M, Client, SetpointStreamer, consecutive_free_udp_ports, start_sitl

from sitl.config import load_sitl_config

pytestmark = pytest.mark.integration

HOLD = 0x03040000
OFFBOARD = 0x60000
LEVEL_EAST = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]  # NED yaw 90 deg: the configured heading


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sitl_modes")
    a, b = consecutive_free_udp_ports()
    remote_base = a.getsockname()[1]
    chaser, target = Client(a, 1), Client(b, 2)
    proc = start_sitl(tmp, remote_base)
    try:
        yield proc, chaser, target, tmp
    finally:
        proc.stop()
        chaser.close()
        target.close()


def test_heartbeat_identifies_px4_quadrotor_armed_in_hold(sitl):
    _, chaser, target, _ = sitl
    for client, sysid in ((chaser, 1), (target, 2)):
        hb = client.recv("HEARTBEAT", 15)  # arrives without the client sending anything: SITL sends first
        assert hb is not None
        assert hb.get_srcSystem() == sysid and hb.get_srcComponent() == 1
        assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert hb.custom_mode == HOLD
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.system_status == M.MAV_STATE_ACTIVE


def test_arm_and_set_mode_are_acked_and_unknown_command_is_unsupported(sitl):
    _, chaser, _, _ = sitl
    ack = chaser.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_system == 245 and ack.target_component == 191
    ack = chaser.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)  # disarm in the air: refused
    assert ack is not None and ack.result == M.MAV_RESULT_DENIED
    ack = chaser.set_mode(4, 3)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    ack = chaser.command(31000, float("nan"), float("nan"))
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED


def test_ground_station_handshake_messages(sitl):
    _, chaser, _, _ = sitl
    mav = chaser.conn.mav
    chaser.send(mav.param_request_list_encode(1, 1))
    names = set()
    while True:
        pv = chaser.recv("PARAM_VALUE", 5)
        if pv is None:
            break
        assert pv.param_type == M.MAV_PARAM_TYPE_REAL32
        names.add(pv.param_id)
        if len(names) == pv.param_count:
            break
    assert {"COM_OF_LOSS_T", "MPC_THR_HOVER", "COM_DISARM_PRFLT"} <= names
    chaser.send(mav.mission_request_list_encode(1, 1, 0))
    mc = chaser.recv("MISSION_COUNT", 5)
    assert mc is not None and mc.count == 0
    chaser.send(mav.timesync_encode(0, 123456789))
    ts = chaser.recv("TIMESYNC", 5, lambda m: m.ts1 == 123456789)
    assert ts is not None and ts.tc1 > 0
    chaser.send(mav.ping_encode(42, 7, 0, 0))
    ping = chaser.recv("PING", 5, lambda m: m.seq == 7)
    assert ping is not None and ping.time_usec == 42 and ping.target_system == 245
    ack = chaser.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    av = chaser.recv("AUTOPILOT_VERSION", 5)
    assert av is not None and av.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    ack = chaser.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    home = chaser.recv("HOME_POSITION", 5)
    assert home is not None and home.latitude == pytest.approx(17.5934e7, abs=2)


def test_set_message_interval_changes_the_heartbeat_rate(sitl):
    _, _, target, _ = sitl
    ack = target.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 50_000)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    target.recv("HEARTBEAT", 5)
    stamps = []
    for _ in range(6):
        hb = target.recv("HEARTBEAT", 5)
        assert hb is not None
        stamps.append(time.monotonic())
    assert np.median(np.diff(stamps)) < 0.2  # 20 Hz now (1 Hz before); wall clock on a loaded box: loose bound


def test_offboard_needs_recent_setpoints_with_thrust_and_loss_falls_back_to_hold(sitl):
    proc, chaser, _, _ = sitl
    ack = chaser.set_mode(6)
    assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED

    # THROTTLE_IGNORE setpoints are no proof of life.
    s = SetpointStreamer(chaser, LEVEL_EAST, 0.5, type_mask=7 | 64).start()
    time.sleep(0.5)
    ack = chaser.set_mode(6)
    s.stop()
    assert ack is not None and ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED

    # 0.5 s of 20 Hz attitude + thrust setpoints: accepted.
    s = SetpointStreamer(chaser, LEVEL_EAST, 0.5).start()
    time.sleep(0.5)
    ack = chaser.set_mode(6)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    hb = chaser.recv("HEARTBEAT", 5, lambda m: m.custom_mode == OFFBOARD)
    assert hb is not None and hb.base_mode == 1 | 16 | 128  # custom mode | stabilize | armed

    # Keep streaming but with THROTTLE_IGNORE: that does not keep OFFBOARD alive either.
    s.type_mask = 7 | 64
    statustext = chaser.recv("STATUSTEXT", 10, lambda m: "Failsafe" in m.text)
    s.stop()
    assert statustext is not None and "offboard" in statustext.text.lower()
    hb = chaser.recv("HEARTBEAT", 5)
    assert hb is not None and hb.custom_mode == HOLD and hb.system_status == M.MAV_STATE_CRITICAL
    failsafe = proc.wait_event(lambda e: e.get("kind") == "mode" and e.get("failsafe"), 10)
    assert failsafe is not None and failsafe["vehicle"] == "chaser" and failsafe["mode"] == "AUTO.LOITER"

    # Vehicle-time check from the truth log (commands are stamped on arrival): the last setpoint with thrust
    # arrived at t_sp, the failsafe fired at t_fs; PX4 fires after COM_OF_LOSS_T.
    t_fs = failsafe["t"]
    assert t_fs is not None
    proc.stop()
    truth = np.load(proc.ready["run_dir"] + "/truth.npz") if "run_dir" in proc.ready else None
    assert truth is not None
    kinds, names, times, payload = truth["cmd_kind"], truth["cmd_vehicle"], truth["cmd_time"], truth["cmd_payload"]
    with_thrust = (kinds == "set_attitude_target") & (names == "chaser") & ((payload[:, 5].astype(int) & 64) == 0)
    t_sp = float(times[with_thrust & (times < t_fs)].max())
    com_of_loss_t = load_sitl_config(CONFIG).sitl.com_of_loss_t
    assert com_of_loss_t <= t_fs - t_sp <= com_of_loss_t + 0.2
