"""dock-sitl SIGKILLed mid-approach and started again (multi-process, speed factor 1).

The chaser's companion must notice (no frame from the autopilot for the link timeout -> PROGRESS phase "connect",
a "link lost" log line; the restarted vehicle's clock starts again at 0 -> its estimates and plan are dropped),
command nothing while the vehicle is gone, and re-enter its mission from the start once the vehicle is back:
standoff, approach, docked (SITL truth of the restarted simulator).
"""

from __future__ import annotations

import time

import pytest

from fault_harness import PAPER, captured, collisions, phase_is, progress, stack_ports, start_all, start_sitl
from experiments.orchestration.supervisor import Supervisor
from offboard.config import load_offboard_config

pytestmark = pytest.mark.integration

LINK_TIMEOUT_S = 2.0  # offboard.link.vehicle_link.LINK_TIMEOUT_S
DOWN_S = 3.0  # the simulator stays dead this long: longer than the link timeout, so the loss is seen


def test_sitl_restart_mid_approach_companion_drops_to_connect_then_re_enters_the_mission_and_docks(tmp_path):
    ports = stack_ports()
    with Supervisor(tmp_path) as sup:
        start_all(sup, PAPER, tmp_path, ports, seed=4, speed_factor=1.0)
        approach = sup.wait_for(phase_is("approach"), timeout=60)
        assert approach is not None, "chaser never reached the approach phase"
        time.sleep(0.3)
        sup.kill("sitl")
        t_kill = time.monotonic()
        lost = sup.wait_for(phase_is("connect"), timeout=LINK_TIMEOUT_S + 2.0)
        assert lost is not None, "companion did not notice the vehicle was gone"
        noticed_s = lost.wall - t_kill
        assert noticed_s <= LINK_TIMEOUT_S + 0.5
        time.sleep(max(0.0, DOWN_S - (time.monotonic() - t_kill)))
        # While the vehicle is gone the companion reports "connect" and nothing else.
        down = [p["phase"] for l in sup.children["offboard"].lines if (p := progress(l)) and l.wall > lost.wall]
        assert down and set(down) == {"connect"}, down

        start_sitl(sup, PAPER, tmp_path, ports, seed=4, speed_factor=1.0, name="sitl2")
        t_restart = time.monotonic()
        resumed = sup.wait_for(phase_is("standoff", "approach"), timeout=15)
        assert resumed is not None, "companion did not re-enter its mission after the restart"
        # the new clock starts again at the chaser's boot offset (it booted boot_offset_s before simulation time 0)
        boot = load_offboard_config(PAPER).vehicles.chaser.boot_offset_s
        assert resumed.payload["t"] < boot + 10.0, "phase reported on the old vehicle clock"
        capture = sup.wait_for(lambda l: l.process == "sitl2" and captured([l]), timeout=40)
        assert capture is not None, "not docked after the restart"
        sup.children["offboard"].popen.wait(timeout=10)
        offboard_log = (tmp_path / "offboard.log").read_text()
        sitl2_lines = sup.children["sitl2"].lines
    assert "link lost" in offboard_log and "clock went backwards" in offboard_log
    assert collisions(sitl2_lines) == []
    phases = [p["phase"] for l in sup.children["offboard"].lines if (p := progress(l))]
    order = _dedup(phases)
    assert _in_order(order, ["approach", "connect", "standoff", "approach", "captured"]), order
    print(f"MEASURED noticed after {noticed_s:.2f} s (link timeout {LINK_TIMEOUT_S} s); re-entered "
          f"{resumed.wall - t_restart:.2f} s after the restart; "
          f"docked at restarted-SITL t={capture.payload['t']:.2f} s; "
          f"phase sequence {order}")


def _in_order(seq: list[str], wanted: list[str]) -> bool:
    it = iter(seq)
    return all(any(x == w for x in it) for w in wanted)


def _dedup(phases: list[str]) -> list[str]:
    out: list[str] = []
    for p in phases:
        if not out or out[-1] != p:
            out.append(p)
    return out
