"""Issue 14, relative sensing: the docking camera (SITL, LANDING_TARGET), its decoding on the companion's link, and
the relative track the chaser plans the final approach on."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from offboard.config import RelativeTrackConfig  # noqa: E402
from offboard.estimation.relative_track import RelativeTrack  # noqa: E402
from offboard.link.vehicle_link import RelativeTarget, VehicleLink  # noqa: E402
from sitl.config import SitlConfigError, load_sitl_config  # noqa: E402
from sitl.config_realism import DockingCameraConfig  # noqa: E402
from sitl.lockstep import LockstepSitl  # noqa: E402
from sitl.physics.truth import VehicleTruth  # noqa: E402
from sitl.wire.docking_camera import DockingCamera, relative_body_frd  # noqa: E402

from realistic_cycles import realistic_cycles  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _truth(p, q=LEVEL) -> VehicleTruth:
    z = np.zeros(3)
    return VehicleTruth(0.0, np.asarray(p, dtype=float), z, z, np.asarray(q, dtype=float), z, 0.5, False)


def test_relative_position_is_in_the_carriers_body_frd_frame():
    below_ahead = _truth([1.0, 0.0, 0.0])      # 1 m east, 1 m below a carrier at (0, 0, 1)
    level = relative_body_frd(_truth([0.0, 0.0, 1.0]), below_ahead)
    assert level == pytest.approx([1.0, 0.0, 1.0])            # facing east: forward 1, down 1
    yaw90 = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])   # facing north
    turned = relative_body_frd(_truth([0.0, 0.0, 1.0], yaw90), below_ahead)
    assert turned == pytest.approx([0.0, 1.0, 1.0])           # east is to the right


def _camera(**kw) -> DockingCamera:
    return DockingCamera(DockingCameraConfig(enabled=True, **kw), np.random.default_rng(1))


def test_detections_only_inside_the_field_of_view_and_range_and_after_the_latency():
    cam = _camera(noise_std_m=0.0, noise_per_m=0.0, dropout=0.0, latency_s=0.04, rate_hz=50.0)
    carrier = _truth([0.0, 0.0, 2.0])
    cam.expose(0.0, carrier, _truth([0.0, 0.0, 1.0]))          # straight below, 1 m
    cam.expose(0.02, carrier, _truth([3.0, 0.0, 1.0]))         # 72 deg off the down axis: outside 50 deg
    cam.expose(0.04, carrier, _truth([0.0, 0.0, -3.0]))        # 5 m below: beyond 4 m
    cam.expose(0.06, carrier, _truth([0.0, 0.0, 3.0]))         # above the carrier
    assert cam.exposures == 4 and cam.detections == 1
    assert cam.ready(0.039) == []                              # not before its latency
    (det,) = cam.ready(0.04)
    assert det.exposure_s == 0.0 and det.position_frd == pytest.approx((0.0, 0.0, 1.0))
    assert det.angles == pytest.approx((0.0, 0.0))


def test_detection_noise_grows_with_range_and_dropout_drops_frames():
    cam = _camera(noise_std_m=0.002, noise_per_m=0.01, dropout=0.2, latency_s=0.0)
    carrier, seen = _truth([0.0, 0.0, 3.0]), _truth([0.0, 0.0, 1.0])     # 2 m: sigma 0.022 m
    for k in range(4000):
        cam.expose(k * 0.05, carrier, seen)
    dets = np.array([d.position_frd for d in cam.ready(1e9)])
    assert len(dets) / 4000 == pytest.approx(0.8, abs=0.03)
    assert dets.mean(axis=0) == pytest.approx([0.0, 0.0, 2.0], abs=0.002)
    assert dets.std(axis=0) == pytest.approx([0.022] * 3, rel=0.1)


def test_camera_config_errors_name_the_key():
    with pytest.raises(SitlConfigError, match=r"sitl\.docking_camera\.fov_half_angle_deg"):
        load_sitl_config(PAPER, {"sitl": {"docking_camera": {"fov_half_angle_deg": 95}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.docking_camera"):
        load_sitl_config(PAPER, {"sitl": {"docking_camera": {"carrier": "target", "target": "target"}}})


def test_the_sitl_sends_landing_target_on_the_carriers_link_only():
    over = {"wind": {"sigma": 0.0}, "scenario": {"chaser_start": [0.8, 0.2, 2.0]},   # 1 m above, beside the target
            "sitl": {"docking_camera": {"enabled": True, "dropout": 0.0}}}
    cfg = load_sitl_config(PAPER, over)
    with LockstepSitl(cfg, 1) as sim:
        mav = mavlink2.MAVLink(None, 245, 191)
        mav.robust_parsing = True
        got = {"chaser": [], "target": []}
        for _ in range(50):
            sim.advance(0.02)
            for name in got:
                got[name] += [m for m in mav.parse_buffer(sim.link(name).read()) or []
                              if m.get_type() == "LANDING_TARGET"]
        assert got["target"] == []
        expected = relative_body_frd(sim.world.truth("chaser"), sim.world.truth("target"))
        assert 25 <= len(got["chaser"]) <= 31                   # 30 Hz over 1 s, less the latency
        m = got["chaser"][-1]
        assert m.frame == mavlink2.MAV_FRAME_BODY_FRD and m.position_valid == 1
        assert m.type == mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL
        assert [m.x, m.y, m.z] == pytest.approx(expected, abs=0.06)


def _link_with(frames: list[bytes]) -> list[object]:
    class Frames:   # a stream transport (as the lockstep's pipe) handing out one frame per read
        stream = True
        fixed_peer = None

        def __init__(self) -> None:
            self.data = list(frames)

        def recv(self):  # noqa: ANN201
            return (self.data.pop(0), "pipe") if self.data else None

        def send(self, buf: bytes) -> bool:
            return True

        def close(self) -> None:
            pass

    link = VehicleLink("pipe:x", 245, 191, 1, transport=Frames())
    return link.poll(), link


def _landing_target(**over) -> bytes:
    enc = mavlink2.MAVLink(None, 1, 1)
    fields = dict(time_usec=12_345_000, target_num=0, frame=mavlink2.MAV_FRAME_BODY_FRD, angle_x=0.0, angle_y=0.0,
                  distance=1.0, size_x=0.0, size_y=0.0, x=0.1, y=0.2, z=1.0, q=(1, 0, 0, 0),
                  type=mavlink2.LANDING_TARGET_TYPE_VISION_FIDUCIAL, position_valid=1)
    fields.update(over)
    return enc.landing_target_encode(**fields).pack(enc)


def test_the_link_decodes_landing_target_to_body_flu_and_drops_what_it_cannot_use():
    items, link = _link_with([_landing_target(), _landing_target(x=float("nan")),
                              _landing_target(frame=mavlink2.MAV_FRAME_LOCAL_NED), _landing_target(position_valid=0)])
    rel = [i for i in items if isinstance(i, RelativeTarget)]
    assert len(rel) == 1
    assert rel[0].time_boot_s == pytest.approx(12.345)
    assert rel[0].position_flu == pytest.approx([0.1, -0.2, -1.0])
    assert link.counters.rx_dropped_nan == 1 and link.counters.rx_dropped_bad == 2


def test_relative_track_follows_a_moving_relative_position_to_millimetres():
    track = RelativeTrack(RelativeTrackConfig(enabled=True))
    rng = np.random.default_rng(4)
    r0, v = np.array([0.3, -0.2, -0.8]), np.array([-0.1, 0.05, 0.2])
    errs = []
    for k in range(150):                     # 5 s at 30 Hz, velocities at 50 Hz in between
        t = k / 30.0
        for j in range(2):
            tv = t - 0.02 + j * 0.01
            track.add_velocity(tv, v + 0.03 * rng.standard_normal(3))
        r = r0 + v * t
        assert track.add_detection(t, r + 0.005 * rng.standard_normal(3))
        if k > 30:
            p_est, v_est = track.state(t + 0.02)
            errs.append(np.abs(p_est - (r0 + v * (t + 0.02))).max())
    assert max(errs) < 0.008
    assert track.active(5.0) and not track.active(5.6)      # lost after max_age_s without a detection


def test_relative_track_rejects_an_outlier_and_counts_it():
    track = RelativeTrack(RelativeTrackConfig(enabled=True))
    for k in range(30):
        track.add_detection(k / 30.0, np.array([0.0, 0.0, -0.5]))
    assert not track.add_detection(1.0, np.array([0.5, 0.0, -0.5]))     # 0.5 m jump in 33 ms
    assert not track.add_detection(0.5, np.array([0.0, 0.0, -0.5]))     # older than the track
    assert not track.add_detection(1.1, np.array([math.nan, 0.0, 0.0]))
    assert (track.counters.rejected, track.counters.stale) == (2, 1)
    assert track.state(1.0)[0] == pytest.approx([0.0, 0.0, -0.5], abs=1e-3)


def test_in_a_lockstep_trial_the_chaser_plans_on_the_relative_position_the_camera_sees():
    # configs/realistic.toml: each vehicle's estimate carries its own 3 cm bias; the docking camera's track puts the
    # target where it is relative to the chaser, which the two estimates alone do not.
    raw, fixed, c = [], [], None
    for c, t, truth, _ in realistic_cycles({"wind": {"dryden": {"intensity": "light"}}}):
        if c.relative is None or not c.relative.active(t - 0.02) or not c.target_filter.initialised:
            continue
        est = c.target_filter.state()[0] - c.chaser_filter.position
        raw.append(np.abs(est - truth).max())
        fixed.append(np.abs(est + c._target_offset(t)[0] - truth).max())
    assert len(fixed) > 100 and c.relative.counters.detections > 50
    assert np.median(fixed) < 0.015 and np.median(fixed) < np.median(raw) / 5   # measured 8.6 mm against 120 mm


def test_relative_track_config_errors_name_the_key():
    from offboard.config import ConfigError, load_offboard_config

    with pytest.raises(ConfigError, match=r"estimator\.relative\.accel_std"):
        load_offboard_config(PAPER, {"estimator": {"relative": {"enabled": True, "accel_std": 0.0}}})
    with pytest.raises(ConfigError, match=r"estimator\.relative\.velocity_noise_mps"):
        load_offboard_config(PAPER, {"estimator": {"relative": {"velocity_noise_mps": -1.0}}})
