"""Composition root of the chaser's companion process (`dock-offboard`)."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from offboard.app.companion import ChaserCompanion
from offboard.app.mission import MissionPhase
from offboard.config import OffboardConfig
from offboard.planning.planner import Planner
from offboard.app.process import HealthFile, emit
from offboard.app.run_log import RunLog
from offboard.app.sim_time_logging import VehicleClock
from offboard.sharing.target_feed import TargetFeed
from offboard.sharing.target_state import TargetStateValidator
from offboard.link.vehicle_link import (DOCKING_CAMERA_COMPONENT, DOCKING_LATCH_COMPONENT, RelativeTarget, StatusText,
                                        VehicleLink)
from offboard.sharing.zenoh_link import ZenohLink

log = logging.getLogger(__name__)


def run_chaser(
    cfg: OffboardConfig,
    connection: str,
    stop: threading.Event,
    run_dir: Path | None = None,
    target_name: str = "target",
    exit_after_capture_s: float | None = None,
    max_wall_s: float | None = None,
    progress_period_s: float = 0.2,
    vehicle_clock: VehicleClock | None = None,
    health: HealthFile | None = None,
    latch_connection: str | None = None,
    chaser_name: str = "chaser",
) -> dict[str, object]:
    """Fly until stopped (or captured + `exit_after_capture_s`); returns the loop's summary.

    ``latch_connection``: where the vehicle's docking latch (a MAVLink component of the chaser's system,
    MAV_COMP_ID_USER1) reports a capture with STATUSTEXT, when it is not routed through the autopilot's link (PX4
    SITL: the latch sends to its own port). The docking camera of a PX4 vehicle reports on the same link as its own
    component (MAV_COMP_ID_CAMERA, LANDING_TARGET on the vehicle's boot clock): its detections go into the relative
    track as the autopilot link's do, and the summary keeps how old each was on arrival against the vehicle time
    (``device_detection_age_ms``: the camera's latency less the age of the newest telemetry sample;
    ``device_detection_age_next_ms``: against the next sample's stamp, the latency plus the rest). Once the
    preflight is done the chaser declares the liveliness token
    ``<prefix>/<chaser_name>/alive``: a moving target starts its motion on it."""
    run_log = RunLog(None if run_dir is None else run_dir / "offboard.jsonl")
    planner = Planner(cfg)  # builds the SOCP pattern and the solver before any socket opens
    link = VehicleLink(
        connection,
        source_system=cfg.link.source_system,
        source_component=cfg.link.source_component,
        target_system=cfg.link.target_system,
        signing_key=cfg.link.signing_key,
    )
    latch = None if latch_connection is None else VehicleLink(
        latch_connection, source_system=cfg.link.source_system, source_component=cfg.link.source_component,
        target_system=cfg.link.target_system, component=DOCKING_LATCH_COMPONENT,
        also_components=(DOCKING_CAMERA_COMPONENT,))
    # device-link detections: the vehicle time (newest telemetry stamp) at arrival minus the exposure stamp, and the
    # next telemetry stamp after arrival minus it (the two bracket the camera's latency on the vehicle's clock)
    detection_ages: list[float] = []
    next_ages: list[float] = []
    awaiting_next: list[tuple[float, float]] = []   # (exposure stamp, vehicle time at arrival)
    zenoh = ZenohLink(cfg.zenoh)
    summary: dict[str, object] = {}
    ready_declared = False
    try:
        zenoh.open()
        source = zenoh.latest_subscriber(zenoh.state_key(target_name))
        feed = TargetFeed(source, TargetStateValidator.for_config(cfg, target_name), cfg.zenoh.max_sample_age_s)
        companion = ChaserCompanion(cfg, link, feed, planner, run_log, vehicle_clock=vehicle_clock)
        start = time.monotonic()
        last_progress = -1.0
        captured_wall: float | None = None
        while not stop.is_set():
            companion.step()
            vt = companion.vehicle_time_s
            if awaiting_next and vt is not None and vt != awaiting_next[0][1]:
                if vt > awaiting_next[0][1]:   # (not after a vehicle restart)
                    next_ages.extend(vt - stamp for stamp, _ in awaiting_next)
                awaiting_next.clear()
            if latch is not None:
                for item in latch.poll():
                    if isinstance(item, StatusText):
                        companion.on_status_text(item)
                    elif isinstance(item, RelativeTarget):
                        if vt is not None:
                            detection_ages.append(vt - item.time_boot_s)
                            awaiting_next.append((item.time_boot_s, vt))
                        companion.on_detection(item)
            if not ready_declared and companion.preflight.done:
                zenoh.declare_liveliness(zenoh.alive_key(chaser_name))
                ready_declared = True
            now = time.monotonic()
            if health is not None:
                health.beat(now)
            if now - last_progress >= progress_period_s:
                emit("PROGRESS", companion.progress())
                last_progress = now
                run_log.flush()
            if companion.mission.phase is MissionPhase.CAPTURED and captured_wall is None:
                captured_wall = now
            if (exit_after_capture_s is not None and captured_wall is not None
                    and now - captured_wall >= exit_after_capture_s):
                break
            if max_wall_s is not None and now - start >= max_wall_s:
                log.warning("wall-time limit reached")
                break
            # Sleep briefly: telemetry arrives at 50 Hz x speed factor, the socket buffers it meanwhile.
            time.sleep(0.0005)
        summary = {
            "phase": companion.mission.phase.value,
            "aborts": companion.mission.abort_count,
            "vehicle_time_s": companion.vehicle_time_s,
            "preflight": companion.preflight.phase.value,
            "preflight_handover_s": companion.preflight.handover_time_s,
            "mission_start_s": companion.mission_start_s,
            "capture_seen_s": companion.capture_seen_s,
            **companion.stats.summary(),
            "link": asdict(link.counters),
            "target_samples": asdict(feed.validator.counters),
        }
        for key, ages in (("device_detection_age_ms", detection_ages),
                          ("device_detection_age_next_ms", next_ages)):
            if ages:
                ages_ms = [1e3 * a for a in ages]
                p10, p50 = (float(v) for v in np.percentile(ages_ms, [10, 50]))
                summary[key] = {"n": len(ages_ms), "min": min(ages_ms), "p10": p10, "p50": p50, "max": max(ages_ms)}
        log.info("summary %s", summary)
        run_log.write("summary", **summary)
        return summary
    finally:
        link.close()
        if latch is not None:
            latch.close()
        zenoh.close()
        run_log.close()
