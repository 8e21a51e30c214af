"""Docking with both vehicles on real PX4 SITL (issue 11): dock-sitl --autopilot px4 + dock-target + dock-offboard.

The companions do the preflight with PX4's own modes (arm, takeoff, OFFBOARD position to the scenario's start,
Hold), then the chaser's mission docks; the outcome is the SITL's capture latch. The kill test measures PX4's own
offboard-loss failsafe from PX4's HEARTBEAT (asked for with MAV_CMD_REQUEST_MESSAGE every 40 ms) on the port the
killed companion held, against the vehicle clock of PX4's LOCAL_POSITION_NED. PX4 instances 0 and 1: run serially.
"""

from __future__ import annotations

import json
import os
import queue
import time
from pathlib import Path

import numpy as np
import pytest

from px4_support import px4_free  # noqa: F401 - the fixture
from sitl_udp_harness import REPO
from experiments.orchestration.demo import (DemoOptions, collision_count, is_capture, pick_ports, run_demo,
                                            start_px4_stack)
from experiments.orchestration.supervisor import Line, Supervisor

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

pytestmark = [pytest.mark.integration, pytest.mark.px4, pytest.mark.timeout(420)]
M = mavutil.mavlink
PAPER = REPO / "configs" / "paper.toml"
CONSTANT_VELOCITY = REPO / "configs" / "constant_velocity.toml"
COM_OF_LOSS_T = 0.5   # the PX4 airframe's COM_OF_LOSS_T (sitl/flight/px4/airframe.py, from [sitl] com_of_loss_t)
PX4_MAIN_OFFBOARD = 6


def _dock(tmp_path: Path, config: Path, seed: int):
    t0 = time.monotonic()
    result = run_demo(DemoOptions(config=config, run_dir=tmp_path / "run", seed=seed, quiet=True, autopilot="px4"))
    wall = time.monotonic() - t0
    print(f"px4 docking {config.name} seed {seed}: docked={result.docked} dock_time={result.dock_time_s} "
          f"capture t={result.capture_time_s} collisions={result.collisions} reason={result.reason} wall={wall:.1f}s")
    return result


def test_constant_velocity_target_docks_with_both_vehicles_on_px4(tmp_path, px4_free):
    result = _dock(tmp_path, CONSTANT_VELOCITY, seed=1)
    assert result.docked, result.reason
    assert result.collisions == 0
    summary = result.offboard_summary or {}
    assert summary.get("preflight") == "handed_over"   # it flew up from the ground itself
    assert result.dock_time_s is not None and result.dock_time_s < 15.0


def _progress(line: Line) -> dict | None:
    if line.process == "offboard" and line.tag == "PROGRESS" and isinstance(line.payload, dict):
        return line.payload
    return None


def test_companion_killed_mid_approach_px4_failsafe_holds_within_com_of_loss_t(tmp_path, px4_free):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    opts = DemoOptions(config=PAPER, run_dir=run_dir, seed=2, quiet=True, autopilot="px4")
    ports = pick_ports()
    with Supervisor(run_dir) as sup:
        start_px4_stack(sup, opts, ports)
        approach = sup.wait_for(lambda ln: (_progress(ln) or {}).get("phase") == "approach", timeout=240)
        assert approach is not None, "the chaser never reached the approach phase"
        time.sleep(0.5)
        # Kill right after a fresh PROGRESS line: its t (the newest sample, answered by a setpoint in the same cycle)
        # is at most a few ms of vehicle time before the last setpoint PX4 got. Lines queued meanwhile are old.
        while True:
            try:
                sup.events.get_nowait()
            except queue.Empty:
                break
        last = sup.wait_for(lambda ln: _progress(ln) is not None, timeout=5)
        assert last is not None
        t_last = float(last.payload["t"])
        sup.kill("offboard")
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:14540", source_system=245, source_component=191)
        try:
            t_vehicle = None
            t_hold = None
            mode_after = None
            deadline = time.monotonic() + 20
            next_request = 0.0
            while time.monotonic() < deadline and t_hold is None:
                if time.monotonic() >= next_request:
                    conn.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_HEARTBEAT,
                                               0, 0, 0, 0, 0, 0)
                    next_request = time.monotonic() + 0.04
                m = conn.recv_match(blocking=True, timeout=0.02)
                if m is None or m.get_srcSystem() != 1 or m.get_srcComponent() != 1:
                    continue
                if m.get_type() == "LOCAL_POSITION_NED":
                    t_vehicle = m.time_boot_ms / 1000.0
                elif m.get_type() == "HEARTBEAT" and t_vehicle is not None:
                    main = (m.custom_mode >> 16) & 0xFF
                    if main != PX4_MAIN_OFFBOARD:
                        t_hold, mode_after = t_vehicle, m.custom_mode
        finally:
            conn.close()
        assert t_hold is not None, "PX4 never left OFFBOARD after the companion died"
        failover = t_hold - t_last
        print(f"px4 offboard loss: failover {failover:.3f} s (mode 0x{mode_after:08x}), bound {COM_OF_LOSS_T + 0.3}")
        assert mode_after == 0x03040000, f"PX4 went to mode 0x{mode_after:08x}, not Hold (COM_OBL_RC_ACT 5)"
        assert failover <= COM_OF_LOSS_T + 0.3
        time.sleep(5.0)   # Hold near the target: no collision
        sup.stop_all()
        collisions = collision_count(sup.children["sitl"].lines)
        captured = any(is_capture(ln) for ln in sup.children["sitl"].lines)
    assert collisions == 0
    truth = np.load(run_dir / "sitl" / "truth.npz")
    assert truth["chaser_pos"][-1, 2] > 0.5 or captured, "the chaser is not holding in the air"
    (run_dir / "failover.json").write_text(json.dumps({"failover_s": failover, "t_last": t_last, "t_hold": t_hold}))


def test_a_campaign_case_on_px4_runs_the_px4_stack_and_reads_its_metrics_from_the_run_folder(tmp_path, px4_free):
    # also the static target docking on PX4 (both vehicles, the target flown by PX4 as a rigid body)
    from experiments.campaign import load_campaign, run_campaign

    camp_file = tmp_path / "px4_case.toml"
    camp_file.write_text(
        f'[campaign]\nname = "px4-case"\nconfig = "{PAPER}"\ntrials = 1\nfirst_seed = 2\n'
        '[[campaign.cases]]\nlabel = "static target, PX4, capture held 0.5 s"\noverrides = { docking = { '
        'capture_dwell_s = 0.5 }, vehicles = { chaser = { autopilot = "px4" }, target = { autopilot = "px4", '
        'dynamics = "rigid" } } }\n')
    rows, summaries, wall = run_campaign(load_campaign(camp_file), tmp_path / "out", workers=1, progress=False,
                                         figures=False)
    (row,) = rows
    print(f"px4 campaign case: {json.dumps({k: row[k] for k in ('docked', 'dock_time_s', 'offboard_start_s', 'hold_before_capture_s', 'peak_cone_violation_deg', 'collisions')})} wall {wall:.1f} s")
    assert row["autopilot"] == "px4" and row["docked"], row.get("px4_reason")
    assert row["offboard_start_s"] is not None and 0.0 < row["dock_time_s"] < 15.0   # from the mission start event
    assert row["hold_before_capture_s"] >= 0.5 - 0.002                                  # the dwell held
    assert row["collisions"] == 0 and row["energy"] is None                            # no setpoints through the SITL
    assert (tmp_path / "out" / "runs").exists() and summaries[0].docked == 1
