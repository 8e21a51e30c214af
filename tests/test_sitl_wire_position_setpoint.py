"""SET_POSITION_TARGET_LOCAL_NED (PX4's offboard position control, what a target's companion flies its path with):
a position about the vehicle's own origin in MAV_FRAME_LOCAL_NED with an optional velocity feed-forward, flown by
the emulated position controller in OFFBOARD, and proof of offboard life; other frames and non-finite values are
rejected and counted. Real bytes over the lockstep pipe; and in a lockstep trial a rigid target flies its path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial
from sitl.config import load_sitl_config
from sitl.lockstep import LockstepSitl
from test_sitl_wire_lockstep import CONFIG, OFFBOARD, M, PipeClient

POSITION_AND_VELOCITY = 0b0000_1001_1100_0000   # accelerations, force, yaw rate ignored; yaw given
POSITION_ONLY = POSITION_AND_VELOCITY | 0b111000


@pytest.fixture(scope="module")
def cfg():
    return load_sitl_config(CONFIG, overrides={"wind": {"sigma": 0.0}})


def _send(c: PipeClient, ned, vel=(0.0, 0.0, 0.0), mask=POSITION_ONLY, frame=None, yaw=0.0) -> None:
    c.send(c._out.set_position_target_local_ned_encode(
        0, c.target, 1, M.MAV_FRAME_LOCAL_NED if frame is None else frame, mask, *ned, *vel, 0, 0, 0, yaw, 0))


def _local(c: PipeClient):
    lp = [m for m in c.received if m.get_type() == "LOCAL_POSITION_NED"]
    return np.array([lp[-1].x, lp[-1].y, lp[-1].z])


def test_a_local_ned_position_setpoint_enters_offboard_and_flies_the_vehicle_there(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        sim.advance(0.1)
        c.read()
        start = _local(c)
        goal = start + np.array([0.5, -0.3, -0.2])        # 0.5 m north, 0.3 m west, 0.2 m up
        for k in range(200):                              # 4 s at 50 Hz
            _send(c, goal)
            if k == 5:
                c.send(c._out.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0))
            sim.advance(0.02)
            c.read()
        fc = sim.stack.controllers["chaser"]
        assert fc.inner_loop == "position"
        hb = [m for m in c.received if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1][-1]
        assert hb.custom_mode == OFFBOARD
        assert np.linalg.norm(_local(c) - goal) < 0.05


def test_position_setpoints_in_another_frame_or_with_nan_are_rejected_and_counted(cfg):
    with LockstepSitl(cfg, 1) as sim:
        c = PipeClient(sim, "chaser", 1)
        sim.advance(0.1)
        before = sum(s.rx_rejected for s in sim.stack.link_stats())
        _send(c, (1.0, 0.0, 0.0), frame=M.MAV_FRAME_BODY_NED)
        _send(c, (float("nan"), 0.0, 0.0))
        _send(c, (0.0, 0.0, 0.0), vel=(float("inf"), 0.0, 0.0), mask=POSITION_AND_VELOCITY)
        sim.advance(0.02)
        assert sum(s.rx_rejected for s in sim.stack.link_stats()) - before == 3
        assert sim.stack.controllers["chaser"].position_setpoint is None
        # and no proof of life: OFFBOARD is refused
        ack = c.command(M.MAV_CMD_DO_SET_MODE, 129, 6)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_a_rigid_target_flies_the_constant_velocity_path_in_a_lockstep_trial():
    paper = Path(CONFIG)
    trial = LockstepTrial(paper, 3, None, overrides={"scenario": {"target_motion": "constant_velocity"},
                                                     "vehicles": {"target": {"dynamics": "rigid"}}})
    try:
        p0 = np.asarray(trial.sitl.world.truth("target").position).copy()
        while trial.sitl.time_s < 3.0:
            trial.sitl.advance(0.02)
            trial.target.step()
        p1 = np.asarray(trial.sitl.world.truth("target").position)
        v = np.asarray(trial.cfg.scenario.target_velocity)
        assert trial.sitl.stack.controllers["target"].inner_loop == "position"
        # it moved along the path: ~3 s x 0.18 m/s, behind the nominal by the start-up only
        assert np.linalg.norm((p1 - p0) - v * 3.0) < 0.1
    finally:
        trial.close()
