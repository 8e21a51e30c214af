"""The docking camera of a PX4 vehicle as its own MAVLink component (sitl/docking_camera_device.py): its
LANDING_TARGET over a real UDP loopback link to the companion's latch listener, stamped on the carrier's boot clock,
and the listener's RelativeTarget items."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"

from offboard.link.vehicle_link import DOCKING_CAMERA_COMPONENT, DOCKING_LATCH_COMPONENT  # noqa: E402
from offboard.link.vehicle_link import RelativeTarget, StatusText, VehicleLink  # noqa: E402
from sitl.config_realism import DockingCameraConfig  # noqa: E402
from sitl.docking_camera_device import DockingCameraDevice  # noqa: E402
from sitl.docking_latch import DockingLatchLinks  # noqa: E402
from sitl.physics.truth import VehicleTruth  # noqa: E402

SYSID = 1
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
BOOT_OFFSET_US = 1_250_000   # the carrier's boot clock at simulation time 0 (PX4: boot_offset_us)


def _truth(p) -> VehicleTruth:
    z = np.zeros(3)
    return VehicleTruth(0.0, np.asarray(p, dtype=float), z, z, LEVEL, z, 0.5, False)


class _World:
    """Truth only: the chaser 1 m above and 0.2 m west of the target."""

    def truth(self, name: str) -> VehicleTruth:
        return _truth([0.0, 0.0, 2.0]) if name == "chaser" else _truth([0.2, 0.0, 1.0])


def _collect(listener: VehicleLink, until, timeout_s: float = 2.0) -> list[object]:
    out: list[object] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not until(out):
        out.extend(listener.poll())
        time.sleep(0.002)
    return out


@pytest.fixture
def listener():
    link = VehicleLink("udpin:127.0.0.1:0", source_system=245, source_component=191, target_system=SYSID,
                       component=DOCKING_LATCH_COMPONENT, also_components=(DOCKING_CAMERA_COMPONENT,))
    yield link
    link.close()


def _device(listener: VehicleLink, clock: dict, **camera) -> tuple[DockingLatchLinks, DockingCameraDevice]:
    port = listener.local_address[1]
    latch = DockingLatchLinks.open({"chaser": (SYSID, 0)}, ("127.0.0.1", port))
    cfg = DockingCameraConfig(enabled=True, noise_std_m=0.0, noise_per_m=0.0, dropout=0.0, **camera)
    device = DockingCameraDevice.on_latch_link(cfg, _World(), latch.links["chaser"], SYSID,
                                               lambda: clock["us"], noise_seed=(1, 0x5117, 0))
    return latch, device


def test_camera_device_sends_body_frd_landing_target_stamped_on_the_carriers_boot_clock(listener):
    clock = {"us": BOOT_OFFSET_US}
    latch, device = _device(listener, clock)
    try:
        dt = 0.004   # the stack's chunk: PX4's 250 Hz sensor step
        sent_until = 0.0
        for k in range(1, 76):   # 0.3 s of simulation: exposures at 0, 1/30, ...; each sent 40 ms later
            now = k * dt
            clock["us"] = BOOT_OFFSET_US + int(round(now * 1e6))
            latch.tick(now)
            device.tick(now)
            sent_until = now
        sent = device.link.counters.tx_frames - 1   # less the one HEARTBEAT
        items = _collect(listener, lambda out: sum(isinstance(i, RelativeTarget) for i in out) >= sent)
    finally:
        latch.close()
    dets = [i for i in items if isinstance(i, RelativeTarget)]
    assert len(dets) == sent >= 7
    assert device.camera.detections == sent + 1   # the last exposure still within its latency
    # the chaser's body FLU: the target 0.2 m ahead (east, facing east) and 1 m below
    for det in dets:
        assert det.position_flu == pytest.approx([0.2, 0.0, -1.0], abs=1e-6)
    # stamps: the exposures (every 1/30 s of simulation from 0) on the carrier's boot clock, at chunk resolution
    period = 1.0 / 30.0
    stamps = np.array([d.time_boot_s for d in dets])
    exposures = stamps - BOOT_OFFSET_US * 1e-6
    assert exposures[0] == pytest.approx(0.004, abs=1e-6)   # the first chunk's end
    assert np.all(np.diff(exposures) == pytest.approx(period, abs=dt))
    assert exposures[-1] <= sent_until - 0.04 + 1e-6       # none before its latency had passed
    assert device.last_stamp_lag_us is not None and 40_000 <= device.last_stamp_lag_us < 40_000 + 4_000
    assert listener.counters.rx_other_source == 0           # the camera is one of the components taken here
    assert listener.message_counts["LANDING_TARGET"] == len(dets)


def test_camera_stamp_follows_the_carriers_clock_not_simulation_time(listener):
    """A boot clock that is not simulation time plus a constant at send (PX4's) still stamps the exposure: the
    detection is dated latency before the clock at sending."""
    clock = {"us": 0}
    latch, device = _device(listener, clock, latency_s=0.0)
    try:
        clock["us"] = 7_000_000
        device.tick(0.5)
        items = _collect(listener, lambda out: any(isinstance(i, RelativeTarget) for i in out))
    finally:
        latch.close()
    (det,) = [i for i in items if isinstance(i, RelativeTarget)]
    assert det.time_boot_s == pytest.approx(7.0, abs=1e-6)


def test_latch_listener_takes_the_camera_and_the_latch_but_a_latch_only_link_drops_the_camera():
    strict = VehicleLink("udpin:127.0.0.1:0", source_system=245, source_component=191, target_system=SYSID,
                         component=DOCKING_LATCH_COMPONENT)
    clock = {"us": BOOT_OFFSET_US}
    latch, device = _device(strict, clock, latency_s=0.0)
    try:
        device.tick(0.0)
        latch.announce("Docking captured t=1.000")
        items = _collect(strict, lambda out: any(isinstance(i, StatusText) for i in out))
        time.sleep(0.05)
        items += strict.poll()
    finally:
        latch.close()
        strict.close()
    assert any(isinstance(i, StatusText) and "captured" in i.text for i in items)
    assert not any(isinstance(i, RelativeTarget) for i in items)
    assert strict.counters.rx_other_source >= 2   # the camera's HEARTBEAT and LANDING_TARGET
