"""The lockstep API with real MAVLink bytes through in-memory pipes: determinism, endpoint rules, failsafe chain."""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from sitl.config import load_sitl_config  # noqa: E402
from sitl.lockstep import LockstepSitl  # noqa: E402

M = mavlink2
CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
HOLD, LAND, OFFBOARD = 0x03040000, 0x06040000, 0x60000
LEVEL_EAST = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]


class PipeClient:
    """A companion on the lockstep pipe: pymavlink encoder/decoder, sysid 245 compid 191."""

    def __init__(self, sim: LockstepSitl, name: str, target: int) -> None:
        self.sim, self.end, self.target = sim, sim.link(name), target
        self.mav = M.MAVLink(None, 245, 191)
        self.mav.robust_parsing = True
        self._out = M.MAVLink(None, 245, 191)
        self.received: list = []

    def send(self, msg) -> None:
        self.end.write(msg.pack(self._out))
        self._out.seq = (self._out.seq + 1) % 256

    def read(self) -> list:
        msgs = [m for m in (self.mav.parse_buffer(self.end.read()) or []) if m.get_type() != "BAD_DATA"]
        self.received += msgs
        return msgs

    def command(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self._out.command_long_encode(self.target, 1, command, 0, *p))
        self.sim.advance(0.01)
        acks = [m for m in self.read() if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert acks
        return acks[-1]   # PX4 may answer twice (a refused OFFBOARD: ACCEPTED, then TEMPORARILY_REJECTED)

    def setpoint(self, q, thrust, type_mask=7, target=None):
        self.send(self._out.set_attitude_target_encode(
            0, self.target if target is None else target, 1, type_mask, q, 0, 0, 0, thrust))


@pytest.fixture(scope="module")
def cfg():
    return load_sitl_config(CONFIG)


def scripted_flight(cfg, seed: int, run_dir: Path) -> dict[str, np.ndarray]:
    """OFFBOARD entry, a tilt manoeuvre, then silence (failsafe Hold): everything through MAVLink bytes."""
    with LockstepSitl(cfg, seed, run_dir=run_dir) as sim:
        c = PipeClient(sim, "chaser", 1)
        t = 0.0
        for k in range(80):  # 4 s at 20 Hz
            if k < 30:
                q, thrust = LEVEL_EAST, 0.5
            else:
                q, thrust = [0.70, 0.05, -0.05, 0.71], 0.55
            c.setpoint(q, thrust)
            if k == 10:
                c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0))
            sim.advance(0.05)
            t += 0.05
            c.read()
        sim.advance(2.0)
        c.read()
        modes = [m.custom_mode for m in c.received if m.get_type() == "HEARTBEAT"]
        assert OFFBOARD in modes and modes[-1] == HOLD
    with np.load(run_dir / "truth.npz") as data:
        return {k: data[k] for k in data.files}


def test_same_seed_same_config_gives_identical_truth_log_in_lockstep(cfg, tmp_path):
    a = scripted_flight(cfg, 7, tmp_path / "a")
    b = scripted_flight(cfg, 7, tmp_path / "b")
    c = scripted_flight(cfg, 8, tmp_path / "c")
    assert a.keys() == b.keys()
    assert len(a["t"]) > 500 and len(a["cmd_time"]) >= 80
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key
    assert not np.array_equal(a["chaser_pos"], c["chaser_pos"])  # the seed matters (wind), so the test can fail
    assert (tmp_path / "a" / "chaser_offboard.tlog").read_bytes() == (tmp_path / "b" / "chaser_offboard.tlog").read_bytes()


def test_streams_run_at_their_rates_on_vehicle_time(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        sim.advance(2.0)
        msgs = c.read()
    counts = Counter(m.get_type() for m in msgs)
    assert 195 <= counts["ATTITUDE"] <= 201
    assert 98 <= counts["LOCAL_POSITION_NED"] <= 101
    assert 98 <= counts["ATTITUDE_QUATERNION"] <= 101
    assert 9 <= counts["SYS_STATUS"] <= 11 and 9 <= counts["EXTENDED_SYS_STATE"] <= 11
    assert 2 <= counts["HEARTBEAT"] <= 3 and 2 <= counts["SYSTEM_TIME"] <= 3
    assert counts["ATTITUDE_TARGET"] >= 19
    lpn = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    # the chaser's own boot clock: booted boot_offset_s before simulation time 0
    assert lpn[-1].time_boot_ms == round(1000 * (2.0 + cfg.vehicles.chaser.boot_offset_s))
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1 and hb.custom_mode == HOLD
    assert all(m.get_srcSystem() == 1 for m in msgs)


def test_local_position_noise_has_the_configured_spread():
    # No wind, no target disturbance: the kinematic target's truth stands still, so the spread is the noise.
    cfg = load_sitl_config(CONFIG, overrides={"wind": {"sigma": 0.0}, "scenario": {"target_disturbance_std": 0.0}})
    with LockstepSitl(cfg, 3) as sim:
        c = PipeClient(sim, "target", 2)
        sim.advance(4.0)
        lpn = [m for m in c.read() if m.get_type() == "LOCAL_POSITION_NED"]
        truth = sim.world.truth("target")
    # Target start ENU [1, 0, 1] -> NED (0, 1, -1) in the world, relative to the target's own origin on the wire.
    x = np.array([[m.x, m.y, m.z] for m in lpn])
    rel = np.asarray(truth.position) - np.asarray(cfg.vehicles.target.origin_offset_m)
    assert np.allclose(x.mean(axis=0), [rel[1], rel[0], -rel[2]], atol=0.01)
    std = float(np.std(x - x.mean(axis=0)))
    assert 0.5 * cfg.sitl.position_noise_std < std < 1.6 * cfg.sitl.position_noise_std


def test_setpoints_with_bad_quaternion_wrong_target_or_nan_thrust_are_rejected_and_counted(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        c.setpoint([1.0, 0.1, 0.0, 0.0], 0.5)              # not unit within 1e-3
        c.setpoint([float("nan"), 0.0, 0.0, 1.0], 0.5)
        c.setpoint(LEVEL_EAST, float("nan"))
        c.setpoint(LEVEL_EAST, 0.5, target=9)               # for another system
        sim.advance(0.01)
        link = sim.stack.endpoints["chaser"].links[0]
        assert link.counters.rx_rejected == 4
        ack = c.command(M.MAV_CMD_DO_SET_MODE, 129, 6)  # none of them was proof of life
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        c.setpoint(LEVEL_EAST, 0.5, target=0)               # broadcast is fine
        sim.advance(0.01)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 129, 6).result == M.MAV_RESULT_ACCEPTED


def test_commands_answer_the_sender_and_nan_params_mean_unset(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        ack = c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, float("nan"), float("nan"))
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.target_system == 245 and ack.target_component == 191
        assert ack.get_srcSystem() == 1 and ack.get_srcComponent() == 1
        assert c.command(M.MAV_CMD_DO_SET_MODE, float("nan"), 4, 3).result == M.MAV_RESULT_DENIED
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 2).result == M.MAV_RESULT_DENIED  # ALTCTL: not flown here
        assert c.command(M.MAV_CMD_PREFLIGHT_CALIBRATION).result == M.MAV_RESULT_UNSUPPORTED
        assert c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1).result == 0
        c.read()
        sim.advance(0.5)
        assert not any(m.get_type() == "ATTITUDE" for m in c.read())
        c.send(c._out.command_long_encode(5, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0))  # for system 5
        sim.advance(0.05)
        assert not any(m.get_type() == "COMMAND_ACK" for m in c.read())
        assert sim.stack.controllers["chaser"].mode.label == "AUTO.LOITER"


def test_timesync_answers_with_vehicle_time(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        sim.advance(1.0)
        c.send(c._out.timesync_encode(0, 555))
        sim.advance(0.005)
        ts = [m for m in c.read() if m.get_type() == "TIMESYNC"]
        assert len(ts) == 1 and ts[0].ts1 == 555 and ts[0].tc1 == pytest.approx(
            (1.0 + cfg.vehicles.chaser.boot_offset_s) * 1e9, abs=1e6)


def test_offboard_loss_holds_then_lands_then_disarms_on_the_ground(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        c.setpoint(LEVEL_EAST, 0.5)
        sim.advance(0.05)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 129, 6).result == M.MAV_RESULT_ACCEPTED
        sim.advance(1.2)
        texts = [m.text for m in c.read() if m.get_type() == "STATUSTEXT"]
        assert any("Failsafe" in t for t in texts)
        sim.advance(cfg.sitl.hold_land_after_s + 1.0)  # heartbeats are 1 Hz
        hb = [m for m in c.read() if m.get_type() == "HEARTBEAT"]
        assert hb[-1].custom_mode == LAND and hb[-1].system_status == M.MAV_STATE_CRITICAL
        sim.advance(6.0)
        ext = [m for m in c.read() if m.get_type() == "EXTENDED_SYS_STATE"]
        assert ext[-1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
        assert sim.stack.controllers["chaser"].armed
        sim.advance(cfg.sitl.com_disarm_prflt + 0.5)
        hb = [m for m in c.read() if m.get_type() == "HEARTBEAT"]
        assert not hb[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert sim.world.truth("chaser").position[2] < 0.3


def test_param_read_by_name_and_index_and_command_int(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        c.send(c._out.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1))
        c.send(c._out.param_request_read_encode(1, 1, b"", 0))
        c.send(c._out.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
        sim.advance(0.01)
        pv = [m for m in c.read() if m.get_type() == "PARAM_VALUE"]
        assert [(p.param_id, p.param_index) for p in pv] == [("MPC_THR_HOVER", 3), ("COM_OF_LOSS_T", 0)]
        assert pv[0].param_value == pytest.approx(cfg.vehicle("chaser").hover_thrust)
        c.send(c._out.command_int_encode(1, 1, 0, M.MAV_CMD_DO_SET_MODE, 0, 0, 1, 4, 6, 0, 0, 0, 0))
        sim.advance(0.01)
        acks = [m for m in c.read() if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].result == M.MAV_RESULT_ACCEPTED
        assert sim.stack.controllers["chaser"].mode.label == "AUTO.LAND"
        assert c.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == M.MAV_RESULT_ACCEPTED
        assert any(m.get_type() == "AUTOPILOT_VERSION" for m in c.received)


def test_hover_thrust_through_the_wire_holds_altitude_within_5_cm_over_5_s():
    cfg = load_sitl_config(CONFIG, overrides={"wind": {"sigma": 0.0}, "sitl": {"position_noise_std": 0.0}})
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        c.setpoint(LEVEL_EAST, cfg.vehicle("chaser").hover_thrust)
        sim.advance(0.05)
        assert c.command(M.MAV_CMD_DO_SET_MODE, 129, 6).result == M.MAV_RESULT_ACCEPTED
        for _ in range(10):  # let the hold-to-attitude hand-over settle (streaming: COM_OF_LOSS_T may be short)
            c.setpoint(LEVEL_EAST, cfg.vehicle("chaser").hover_thrust)
            sim.advance(0.05)
        c.read()
        for _ in range(100):  # 5 s at 20 Hz
            c.setpoint(LEVEL_EAST, cfg.vehicle("chaser").hover_thrust)
            sim.advance(0.05)
        lpn = [m for m in c.read() if m.get_type() == "LOCAL_POSITION_NED"]
        assert sim.stack.controllers["chaser"].mode.label == "OFFBOARD"
    assert lpn[-1].time_boot_ms - lpn[0].time_boot_ms >= 4900
    assert abs(lpn[-1].z - lpn[0].z) <= 0.05


def test_a_refused_offboard_request_is_acked_twice_as_px4_does_accepted_then_temporarily_rejected():
    cfg = load_sitl_config(CONFIG)
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        sim.advance(0.1)
        c.read()
        c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0))
        sim.advance(0.01)
        acks = [m.result for m in c.read() if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE]
        assert acks == [M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED]
        assert sim.stack.controllers["chaser"].mode.label == "AUTO.LOITER"   # the mode stays
        # an accepted request is acked once
        for _ in range(3):
            c.setpoint(LEVEL_EAST, 0.5)
            sim.advance(0.01)
        c.read()
        c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0))
        sim.advance(0.01)
        acks = [m.result for m in c.read() if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE]
        assert acks == [M.MAV_RESULT_ACCEPTED]


def test_a_lockstep_command_delay_holds_the_companions_frames_back_by_that_much_sim_time():
    # [sitl.wire] lockstep_command_delay_s: the companion's compute time, which real time spends before its
    # commands go out and lockstep (its clock stopped while it computes) would not
    delayed = load_sitl_config(CONFIG, {"sitl": {"wire": {"lockstep_command_delay_s": 0.03}}})
    with LockstepSitl(delayed, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        c.read()
        c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))
        sim.advance(0.025)
        assert not any(m.get_type() == "COMMAND_ACK" for m in c.read())   # still "being computed"
        sim.advance(0.01)
        acks = [m for m in c.read() if m.get_type() == "COMMAND_ACK"]
        assert acks and acks[-1].result == M.MAV_RESULT_ACCEPTED
    with LockstepSitl(load_sitl_config(CONFIG), 1) as sim:   # the paper's profile: handled at once
        c = PipeClient(sim, "chaser", 1)
        c.read()
        c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0))
        sim.advance(0.005)
        assert any(m.get_type() == "COMMAND_ACK" for m in c.read())
