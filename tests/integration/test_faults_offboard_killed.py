"""dock-offboard SIGKILLed mid-approach (multi-process: dock-sitl + dock-target + dock-offboard on loopback).

PX4's offboard-loss failsafe (PROTOCOL.md): no setpoint for COM_OF_LOSS_T (0.5 s in configs/paper.toml) -> Hold.
Measured from the SITL's own records: the last setpoint it received (truth log command list), the failsafe mode
EVENT, and the chaser's altitude and contacts in the truth log. Runs at speed factor 2; every time here is SITL time.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from fault_harness import PAPER, chaser_mode_events, phase_is, stack_ports, start_all, stop_and_read_truth
from experiments.orchestration.demo import sitl_event
from experiments.orchestration.supervisor import Supervisor

pytestmark = pytest.mark.integration

SPEED = 2.0
HOLD = "AUTO.LOITER"
COM_OF_LOSS_T = 0.5  # configs/paper.toml [sitl] com_of_loss_t


def _failsafe_hold(line) -> bool:
    return (sitl_event(line, "mode") and line.payload.get("vehicle") == "chaser" and line.payload.get("mode") == HOLD
            and line.payload.get("failsafe") is True)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_offboard_killed_mid_approach_vehicle_holds_within_1_2_s_sinks_under_0_3_m_in_hold_without_collision(
        tmp_path, seed):
    ports = stack_ports()
    with Supervisor(tmp_path) as sup:
        start_all(sup, PAPER, tmp_path, ports, seed, SPEED)
        approach = sup.wait_for(phase_is("approach"), timeout=60)
        assert approach is not None, "chaser never reached the approach phase"
        # Somewhere inside the ~4 s approach, a different point per seed (wall s x SPEED = sim s).
        time.sleep((0.3 + 0.15 * seed) / SPEED)
        sup.kill("offboard")
        hold = sup.wait_for(_failsafe_hold, timeout=10)
        assert hold is not None, f"no failsafe Hold after the kill: {chaser_mode_events(sup.children['sitl'].lines)}"
        time.sleep(2.0 / SPEED)  # watch the Hold for 2 s of SITL time
        truth = stop_and_read_truth(sup, tmp_path)

    t_sp, _ = truth.commands.select("chaser", "set_attitude_target")
    # Mid-approach with a live stream: setpoints over at least 1 s before the kill, never a gap that PX4's own
    # offboard check (2 Hz) would call lost. Not a rate: on a starved 2-core machine the single-threaded companion
    # sent one per replan (28 in 3.1 s of SITL time at speed 2 in a CI rehearsal), and the failsafe is the test.
    assert len(t_sp) >= 10 and t_sp[-1] - t_sp[0] >= 1.0, f"{len(t_sp)} setpoints: no stream before the kill"
    assert float(np.diff(t_sp).max()) < 0.5, f"setpoint gap {float(np.diff(t_sp).max()):.3f} s before the kill"
    last_setpoint = float(t_sp[-1])
    hold_t = float(hold.payload["t"])
    assert not truth.capture_time_s or truth.capture_time_s > hold_t, "captured before the kill: not mid-approach"
    delay = hold_t - last_setpoint
    assert COM_OF_LOSS_T - 0.05 <= delay <= 1.2, f"Hold {delay:.3f} s after the last setpoint"
    z, vz = truth.chaser.pos[:, 2], truth.chaser.vel[:, 2]
    z_kill = float(np.interp(last_setpoint, truth.t, z))
    vz_kill = float(np.interp(last_setpoint, truth.t, vz))
    z_hold = float(np.interp(hold_t, truth.t, z))
    z_min = float(z[truth.t >= hold_t].min())
    # The failsafe's own altitude loss: how far the vehicle sinks once Hold has taken over.
    hold_loss = z_hold - z_min
    assert hold_loss <= 0.3, f"altitude loss {hold_loss:.3f} m after the Hold took over"
    # Between the kill and the Hold the vehicle flies its last setpoint, as PX4 does; with COM_OF_LOSS_T 0.5 s
    # (configs/paper.toml) the whole loss from the kill stays within the 0.3 m.
    total_loss = z_kill - z_min
    assert total_loss <= 0.3, f"lost {total_loss:.3f} m since the kill (descending at {-vz_kill:.2f} m/s then)"
    assert truth.collisions == (), truth.collisions[:3]
    held = truth.t >= hold_t + 1.0
    assert float(np.abs(truth.chaser.vel[held]).max()) < 1.0, "the Hold did not settle"
    print(f"MEASURED seed {seed}: Hold {delay:.3f} s after the last setpoint; descent at kill {-vz_kill:.2f} m/s; "
          f"altitude loss after Hold {hold_loss:.3f} m, since the kill {total_loss:.3f} m; min dock dz "
          f"{float(truth.dock_dp[truth.t >= last_setpoint, 2].min()):.3f} m")
