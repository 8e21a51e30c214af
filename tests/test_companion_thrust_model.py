"""The companion's thrust model follows who flies the vehicle: its own commands only once the autopilot flies its
setpoints (OFFBOARD: the heartbeat says so, or the autopilot accepted the request since the last heartbeat),
before that the thrust that holds the vehicle at its measured tilt. PX4 takes OFFBOARD only once setpoints stream;
modelling the streamed commands while PX4 held on its own swung the disturbance estimate by +-1.3 m/s^2 from one
replan to the next, and the planner with it (a PX4 trial dove under the obstacle and hit the target)."""

import math
from pathlib import Path

import pytest

from experiments.lockstep import LockstepTrial
from sitl.flight.emulated.commander import FlightMode

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
CALM = {"wind": {"sigma": 0.0}, "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0}}


def test_the_thrust_model_holds_until_the_vehicle_flies_the_setpoints_and_follows_them_from_the_ack():
    trial = LockstepTrial(PAPER, seed=1, overrides=CALM)
    comp, g = trial.companion, trial.cfg.world.gravity
    fc = trial.sitl.stack.controllers["chaser"]
    before, after = [], []       # (modelled command, the plan's command, measured tilt) per step
    first_flying = None
    try:
        while trial.sitl.time_s < 2.0:
            plan_before = comp.plan
            trial.sitl.advance(trial.step_s)
            trial.target.step()
            comp.step()
            if comp.stats.counters.setpoints_sent == 0 or comp.plan is not plan_before:
                continue   # nothing sent yet, or this step's setpoint came from the plan this step replaced
            flying = comp.session.commands_fly
            assert not flying or fc.mode is FlightMode.OFFBOARD   # never claims a mode the vehicle is not in
            if flying and first_flying is None:
                first_flying = trial.sitl.time_s
            roll, pitch = comp._tilt()
            row = (comp.thrust_lag.commanded, comp.plan.command_at(comp.vehicle_time_s)[2], roll, pitch)
            (after if flying else before).append(row)
    finally:
        trial.close()
    assert before, "the first setpoint goes out before OFFBOARD is asked for"
    for commanded, a_cmd, roll, pitch in before:
        assert commanded == pytest.approx(g / (math.cos(roll) * math.cos(pitch)), rel=1e-9)
        assert abs(a_cmd - commanded) > 0.5       # the plan asked for something else: it was not modelled
    # OFFBOARD is known from the ack, one step after the SITL switched, not at the next 1 Hz heartbeat
    assert trial.offboard_start_s is not None and first_flying - trial.offboard_start_s <= 2 * trial.step_s
    assert len(after) > 50
    assert all(commanded == pytest.approx(a_cmd, abs=1e-9) for commanded, a_cmd, _, _ in after)
