"""The docking camera on real PX4 SITL (sitl/docking_camera_device.py): the realistic profile (camera and relative
track on) with both vehicles on PX4, moderate static, one seed. The camera is its own MAVLink component on the
latch link; its detections reach the chaser's relative track stamped on PX4's boot clock, so the camera's latency
(40 ms) lies between the ages of a detection against the chaser's newest telemetry stamp at its arrival and against
the next one (PX4 streams LOCAL_POSITION_NED at 50 Hz).
"""

from __future__ import annotations

import json

import pytest

from px4_support import px4_free  # noqa: F401 - the fixture
from sitl_udp_harness import REPO
from dockconfig.overlay import write_overlay_config
from experiments.orchestration.demo import DemoOptions, run_demo

pytestmark = [pytest.mark.integration, pytest.mark.px4, pytest.mark.timeout(300)]
REALISTIC = REPO / "configs" / "realistic.toml"
LATENCY_MS = 40.0   # [sitl.docking_camera] latency_s


def test_docking_camera_on_px4_feeds_the_relative_track_on_px4s_boot_clock(tmp_path, px4_free):
    run_dir = tmp_path / "run"
    overrides = {"wind": {"dryden": {"intensity": "moderate"}},
                 "vehicles": {"chaser": {"autopilot": "px4"}, "target": {"autopilot": "px4", "dynamics": "rigid"}}}
    cfg = write_overlay_config(tmp_path / "config.toml", REALISTIC, overrides)
    result = run_demo(DemoOptions(config=cfg, run_dir=run_dir, seed=1, quiet=True, autopilot="px4"))
    summary = result.offboard_summary or {}
    ages, after = summary.get("device_detection_age_ms"), summary.get("device_detection_age_next_ms")
    print(f"px4 camera: docked={result.docked} dock_time={result.dock_time_s} collisions={result.collisions} "
          f"reason={result.reason} age={ages} next={after}")
    stats = {s["name"]: s for s in json.loads((run_dir / "sitl" / "link_stats.json").read_text())}
    assert stats["chaser/camera"]["tx_frames"] > 100          # its HEARTBEATs and LANDING_TARGETs went out
    assert ages is not None and ages["n"] > 100               # and reached the chaser's companion
    # On PX4's clock the latency lies between the telemetry stamps around the arrival (50 Hz: 20 ms apart; PX4's
    # stamps trail its clock by a few ms more). Stamped on simulation time instead, they would be the chaser's boot
    # offset (12 s in configs/realistic.toml) off.
    assert after is not None and after["n"] > 100
    assert ages["p50"] < LATENCY_MS < after["p50"]
    assert abs(0.5 * (ages["p50"] + after["p50"]) - LATENCY_MS) <= 10.0
    # A detection that skipped the latency would read 0-20 ms against the next stamp. The low tail is a percentile,
    # not the minimum: on a loaded 2-core machine one PX4 stamp in ~150 has trailed its clock by 17 ms (next 23 ms,
    # CI of 31187a2), which is scheduling, not the camera.
    assert after["p10"] >= LATENCY_MS - 10.0
    # every detection on PX4's boot clock: none off by the boot offset (12 s), however the machine is loaded
    assert -1000.0 < ages["min"] and after["max"] < LATENCY_MS + 1000.0
    # the relative track moved the docking point off the two estimates' (the planner's target offset)
    offsets = [r["target_offset"] for r in map(json.loads, (run_dir / "offboard" / "offboard.jsonl").open())
               if r.get("kind") == "plan"]
    assert any(max(abs(c) for c in o) > 0.0 for o in offsets)
    # (collisions are not asserted: PX4 runs are not repeatable, and a PX4 chaser has brushed an obstacle on its
    # way to the standoff point, before the camera saw the target)
    assert result.docked, result.reason
