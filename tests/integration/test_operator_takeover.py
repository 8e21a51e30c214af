"""A ground station takes the chaser out of OFFBOARD mid-approach (what a pilot's mode switch does): the companion
lets it go. It asks for OFFBOARD no more, sends no more setpoints, and reports the mission released; the vehicle
stays in the mode the ground station chose. Real dock-sitl, dock-target and dock-offboard processes, real UDP
MAVLink and Zenoh on loopback; the vehicle's mode comes from the SITL's own EVENT lines (emulated flight
controller) or from PX4's own HEARTBEAT on its ground-station link (real PX4 SITL), never from the companion.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from fault_harness import CONFIGS, PAPER, chaser_mode_events, phase_is, progress, stack_ports, start_all

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from experiments.orchestration.demo import DemoOptions, pick_ports, start_px4_stack  # noqa: E402
from experiments.orchestration.supervisor import Supervisor  # noqa: E402
from px4_support import px4_free  # noqa: E402,F401 - the fixture

pytestmark = pytest.mark.integration

M = mavutil.mavlink
CHASER, TARGET = 1, 2
OFFBOARD = 0x60000
HOLD = 0x03040000
CONSTANT_VELOCITY = CONFIGS / "constant_velocity.toml"
PX4_GCS_REMOTE = 14550   # PX4 SITL's ground-station link sends here (binds 18570 + i)
WATCH_S = 4.0   # 8 OFFBOARD request periods (mission.offboard_request_period_s 0.5), 4 heartbeats of the vehicle


def _hold_from_the_ground_station(gcs, sysid: int = CHASER, timeout: float = 5.0):
    """DO_SET_MODE AUTO.LOITER to the vehicle, as QGroundControl sends it; the vehicle's COMMAND_ACK."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
        gcs.mav.command_long_send(sysid, 1, M.MAV_CMD_DO_SET_MODE, 0, 1 | 128, 4, 3, 0, 0, 0, 0)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
            if ack is not None and ack.get_srcSystem() == sysid and ack.command == M.MAV_CMD_DO_SET_MODE:
                return ack
    return None


def _heartbeat_modes(gcs, sysid: int, seconds: float) -> list[int]:
    """custom_mode of every HEARTBEAT the vehicle sends on the ground-station link for ``seconds``."""
    modes = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if m is not None and m.get_srcSystem() == sysid and m.get_srcComponent() == 1:
            modes.append(m.custom_mode)
    return modes


def test_a_ground_station_taking_the_chaser_out_of_offboard_mid_approach_keeps_it(tmp_path):
    ports = stack_ports()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{ports.demo.gcs_remote}", source_system=255,
                                     source_component=190)
    try:
        with Supervisor(tmp_path) as sup:
            start_all(sup, PAPER, tmp_path / "run", ports, seed=3, speed_factor=1.0)
            assert sup.wait_for(phase_is("approach"), timeout=60) is not None, "never reached the approach"
            sitl_lines = sup.children["sitl"].lines
            gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=5)   # the SITL's GCS link knows us now
            before = len(chaser_mode_events(sitl_lines))
            assert chaser_mode_events(sitl_lines)[-1]["mode"] == "OFFBOARD"
            ack = _hold_from_the_ground_station(gcs)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
            released = sup.wait_for(phase_is("released"), timeout=3.0)
            assert released is not None, "the companion did not notice that the vehicle left OFFBOARD"
            time.sleep(WATCH_S)
            modes = [e["mode"] for e in chaser_mode_events(sitl_lines)[before:]]
            assert modes == ["AUTO.LOITER"], f"the companion took the vehicle back: modes after the switch {modes}"
            assert sup.children["offboard"].popen.poll() is None, "the companion died instead of letting go"
            last = [p for line in sup.children["offboard"].lines if (p := progress(line)) is not None][-1]
            assert last["phase"] == "released"
            sup.stop_all()
        log = (tmp_path / "offboard.log").read_text()
        assert "left OFFBOARD for AUTO.LOITER without our request" in log
        assert log.count("requesting OFFBOARD") == log[:log.index("without our request")].count("requesting OFFBOARD")
    finally:
        gcs.close()


@contextmanager
def _px4_stack_and_ground_station(run_dir: Path, config: Path):
    """Both vehicles on PX4 SITL with their companions, and a ground station on PX4's own GCS link."""
    run_dir.mkdir()
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{PX4_GCS_REMOTE}", source_system=255, source_component=190)
    try:
        with Supervisor(run_dir) as sup:
            start_px4_stack(sup, DemoOptions(config=config, run_dir=run_dir, seed=2, quiet=True, autopilot="px4"),
                            pick_ports())
            yield sup, gcs
    finally:
        gcs.close()


def _take_and_watch(sup, gcs, sysid: int, process: str) -> None:
    """The ground station switches the vehicle to Hold; it must stay there, its companion alive."""
    ack = _hold_from_the_ground_station(gcs, sysid)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, ack
    time.sleep(1.5)   # PX4's HEARTBEAT is 1 Hz: by now the companion has seen the switch
    modes = _heartbeat_modes(gcs, sysid, WATCH_S)
    assert len(modes) >= 3 and set(modes) == {HOLD}, [f"0x{c:08x}" for c in modes]
    assert sup.children[process].popen.poll() is None, f"{process} died instead of letting go"
    sup.stop_all()


def _let_go_in_log(log: str, text: str) -> None:
    assert text in log
    assert "requesting OFFBOARD" not in log[log.index(text):]


@pytest.mark.px4
@pytest.mark.timeout(420)
def test_a_ground_station_taking_the_chaser_out_of_offboard_on_px4_keeps_it(tmp_path, px4_free):
    run_dir = tmp_path / "run"
    with _px4_stack_and_ground_station(run_dir, PAPER) as (sup, gcs):
        assert sup.wait_for(phase_is("approach"), timeout=240) is not None, "never reached the approach"
        _take_and_watch(sup, gcs, CHASER, "offboard")
        phases = [p["phase"] for line in sup.children["offboard"].lines if (p := progress(line)) is not None]
        assert phases[-1] == "released"
    _let_go_in_log((run_dir / "offboard.log").read_text(), "left OFFBOARD for AUTO.LOITER without our request")


@pytest.mark.px4
@pytest.mark.timeout(420)
def test_a_ground_station_taking_the_flying_target_out_of_offboard_on_px4_keeps_it(tmp_path, px4_free):
    run_dir = tmp_path / "run"
    with _px4_stack_and_ground_station(run_dir, CONSTANT_VELOCITY) as (sup, gcs):
        target_log = run_dir / "target.log"
        deadline = time.monotonic() + 240
        # the target's companion flies its path in OFFBOARD once its preflight (which flies OFFBOARD itself to the
        # start pose, then hands over to Hold) is done; then PX4's heartbeat shows it
        while time.monotonic() < deadline and not (
                target_log.exists() and "target motion constant_velocity starts" in target_log.read_text()):
            _heartbeat_modes(gcs, TARGET, 0.5)
        while time.monotonic() < deadline and OFFBOARD not in _heartbeat_modes(gcs, TARGET, 1.0):
            pass
        assert time.monotonic() < deadline, "the target never flew its path in OFFBOARD"
        _take_and_watch(sup, gcs, TARGET, "target")
    _let_go_in_log((run_dir / "target.log").read_text(),
                   "target released: the vehicle left OFFBOARD for AUTO.LOITER without our request")
