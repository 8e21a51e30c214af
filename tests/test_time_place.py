"""Time and place across vehicles (DESIGN.md "Clocks and rates", "Frames"; README "Time and place"), in lockstep
with the real SITL, companions and pipes: docking with the default boot and origin offsets, the old comparisons
failing on the same data, no UTC from an autopilot, a UTC step and an origin reset mid-approach."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial
from experiments.run_folder import read_truth
from offboard.app.mission import MissionPhase
from offboard.link.place import GeoPoint, VehiclePlace
from offboard.link.telemetry import LocalPosition
from offboard.link.timebase import TimeBase
from offboard.sharing.target_state import TargetStateValidator

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER = CONFIGS / "paper.toml"


class Recorder:
    """Wraps a link's poll(): keeps every raw LocalPosition (the vehicle's own boot clock and local frame) with
    the simulation time and truth position at which the companion read it."""

    def __init__(self, trial: LockstepTrial, link, vehicle: str) -> None:
        self._poll = link.poll
        self.trial, self.vehicle = trial, vehicle
        self.raw: list[tuple[float, LocalPosition, np.ndarray]] = []
        link.poll = self

    def __call__(self) -> list[object]:
        items = self._poll()
        truth = np.asarray(self.trial.sitl.world.truth(self.vehicle).position, dtype=float)
        for item in items:
            if isinstance(item, LocalPosition):
                self.raw.append((self.trial.sitl.time_s, item, truth))
        return items


def _trial(tmp_path: Path, overrides: dict | None = None, seed: int = 1) -> LockstepTrial:
    return LockstepTrial(PAPER, seed, tmp_path, overrides=overrides)


def test_docks_with_the_default_offsets_and_the_old_comparisons_would_fail_on_the_same_data(tmp_path):
    trial = _trial(tmp_path)
    cfg = trial.cfg
    assert cfg.vehicles.chaser.boot_offset_s - cfg.vehicles.target.boot_offset_s == pytest.approx(7.3)
    target_raw = Recorder(trial, trial.target_link, "target")
    published: list[bytes] = []
    put = trial.channel.put
    trial.target.publisher._publish = lambda payload: (published.append(payload), put(payload))
    result = trial.run()
    assert result.docked and read_truth(tmp_path / "sitl" / "truth.npz").collisions == ()
    counters = trial.companion.target_feed.validator.counters
    assert counters.accepted > 100 and counters.dropped <= 0.01 * counters.accepted, counters

    # The old time check: the target's boot clock judged against the chaser's boot clock -> every sample dropped.
    old = TargetStateValidator(cfg.world.frame, cfg.zenoh.max_sample_age_s)
    chaser_boot = cfg.vehicles.chaser.boot_offset_s
    dropped = 0
    for sim_t, item, _ in target_raw.raw:
        age = (sim_t + chaser_boot) - item.time_boot_s  # chaser clock now - target clock stamp
        dropped += int(age > old.max_age_s or -age > old.max_age_s)
    assert len(target_raw.raw) > 100 and dropped == len(target_raw.raw)

    # The old place: the target's LOCAL_POSITION_NED taken as the shared frame is off by its origin (0.5 m here,
    # 3 m from the chaser's); through GPS_GLOBAL_ORIGIN into the mission origin it is within the noise.
    origin = np.asarray(cfg.vehicles.target.origin_offset_m)
    errs_old = [np.linalg.norm(item.position_enu - truth) for _, item, truth in target_raw.raw]
    assert min(errs_old) > 0.8 * np.linalg.norm(origin)
    from offboard.sharing.target_state import decode

    samples = [decode(p) for p in published]
    assert samples and all(s.time_base == "autopilot" for s in samples)
    assert list(samples[0].origin) == [cfg.world.home_lat_deg, cfg.world.home_lon_deg, cfg.world.home_alt_m]
    # UTC of a sample = the SITL's epoch + simulation time (same on both vehicles), not either boot clock
    epoch = trial.sitl.stack.endpoints["target"].time_place.utc_epoch_us * 1e-6
    assert 0.0 < samples[-1].time_utc_s - epoch < result.sim_time_s + 0.1
    truth_p = np.asarray(cfg.scenario.target_start)
    assert np.linalg.norm(samples[0].position - truth_p) < 0.1


def test_without_utc_from_the_autopilot_there_is_no_takeover_and_the_status_says_why(tmp_path):
    trial = _trial(tmp_path, {"vehicles": {"chaser": {"utc": "none"}}})
    trial.startup_limit_s = 6.0
    result = trial.run()
    assert not result.docked and result.offboard_start_s is None, "took over without a shared time base"
    assert trial.companion.mission.phase is MissionPhase.WAIT_TARGET
    status = trial.companion.progress()["sharing"]
    assert "no UTC from the autopilot" in status, status
    counters = trial.companion.target_feed.validator.counters
    assert counters.accepted == 0 and counters.no_time_base > 50


def test_target_without_utc_publishes_nothing(tmp_path):
    trial = _trial(tmp_path, {"vehicles": {"target": {"utc": "none"}}})
    trial.startup_limit_s = 4.0
    result = trial.run()
    assert result.offboard_start_s is None
    assert trial.target.publisher.seq == 0 and trial.target.publisher.withheld > 50
    assert "no UTC" in trial.target.session.sharing_status


def _approach_fault(kind: str, vehicle: str, **fields) -> dict:
    # Seed 1 takes over at ~1.3 s and docks at ~6 s of simulation time: 4.5 s is in the approach.
    return {"sitl": {"faults": [{"vehicle": vehicle, "kind": kind, "at_s": 4.5, **fields}]}}


def test_utc_glitch_mid_approach_is_detected_counted_held_and_survived(tmp_path):
    trial = _trial(tmp_path, _approach_fault("utc_step", "target", utc_step_s=1.5, duration_s=1.0))
    result = trial.run()
    tb = trial.target.session.time_base
    assert tb.counters.steps_detected >= 1 and tb.counters.steps_adopted == 0
    assert read_truth(tmp_path / "sitl" / "truth.npz").collisions == ()
    assert result.docked, trial.companion.mission.history


def test_persistent_utc_step_mid_approach_is_adopted_then_the_chaser_holds_off(tmp_path):
    # One vehicle's UTC jumps for good: after utc_step_confirm_s it is adopted, the two vehicles disagree by the
    # step, the chaser drops the samples ("future") and retreats to the standoff hold: no collision.
    trial = _trial(tmp_path, _approach_fault("utc_step", "target", utc_step_s=2.0, at_s=1.0))
    result = trial.run(duration_s=9.0)
    tb = trial.target.session.time_base
    assert tb.counters.steps_adopted == 1
    assert trial.companion.target_feed.validator.counters.future > 20
    assert read_truth(tmp_path / "sitl" / "truth.npz").collisions == ()
    phases = [phase for _, phase, _ in trial.companion.mission.history]
    assert result.docked or MissionPhase.ABORT in phases


@pytest.mark.parametrize("vehicle", ["chaser", "target"])
def test_origin_reset_mid_approach_is_followed(tmp_path, vehicle):
    trial = _trial(tmp_path, _approach_fault("origin_reset", vehicle, origin_shift_m=[1.5, -1.0, 0.2]))
    result = trial.run()
    session = trial.companion.session if vehicle == "chaser" else trial.target.session
    assert session.place.origin_changes == 1
    assert read_truth(tmp_path / "sitl" / "truth.npz").collisions == ()
    assert result.docked, trial.companion.mission.history


# ---- the pieces on their own ---------------------------------------------------------------------------------
def test_time_base_drops_malformed_system_time_and_holds_a_glitch():
    tb = TimeBase(step_threshold_s=0.05, step_confirm_s=2.0)
    tb.on_system_time(0, 1.0)
    assert not tb.valid and "no UTC" in tb.reason
    tb.on_system_time(12, 1.0)  # 1970: not a UTC
    tb.on_system_time(int(1.8e15), float("nan"))
    assert tb.counters.malformed == 2 and not tb.valid
    tb.on_system_time(int(1.8e15), 10.0)
    assert tb.utc_from_boot(11.0) == pytest.approx(1.8e9 + 1.0)
    tb.on_system_time(int(1.8e15 + 11e6 + 5e5), 11.0)  # +0.5 s jump: held
    assert tb.counters.steps_detected == 1 and tb.utc_from_boot(11.0) == pytest.approx(1.8e9 + 1.0)
    tb.on_system_time(int(1.8e15 + 12e6), 12.0)  # back: glitch survived
    tb.on_system_time(int(1.8e15 + 13e6 + 5e5), 13.0)
    tb.on_system_time(int(1.8e15 + 15e6 + 5e5), 15.0)  # lasted 2 s: adopted
    assert tb.counters.steps_adopted == 1 and tb.boot_from_utc(1.8e9 + 15.5) == pytest.approx(15.0)
    tb.on_timesync(int(20e9), int(1e9), int(1e9 + 2e6))
    tb.on_timesync(int(20e9), int(5e9), int(1e9))  # negative round trip
    assert tb.rtt_s == pytest.approx(0.002) and tb.counters.timesync_dropped == 1


def test_time_base_follows_a_drifting_boot_clock_and_still_sees_a_step():
    # PX4 SITL whose simulation runs 2 % behind the wall clock: its UTC gains 20 ms a second on its boot clock.
    tb = TimeBase(step_threshold_s=0.05, step_confirm_s=3.0)
    utc0 = 1.8e9
    for k in range(60):                       # SYSTEM_TIME at 1 Hz, time_boot_ms quantised
        boot = 10.0 + k
        tb.on_system_time(int((utc0 + 1.02 * k) * 1e6), round(boot * 1000) / 1000)
    assert tb.counters.steps_detected == 0
    assert tb.rate == pytest.approx(0.02, abs=1e-4)
    assert tb.utc_from_boot(70.5) == pytest.approx(utc0 + 1.02 * 60.5, abs=0.002)
    assert tb.boot_from_utc(utc0 + 1.02 * 60.5) == pytest.approx(70.5, abs=0.002)
    for k in range(60, 65):                   # a real 0.5 s UTC step on top of the drift: held, then adopted
        tb.on_system_time(int((utc0 + 1.02 * k + 0.5) * 1e6), 10.0 + k)
    assert tb.counters.steps_detected == 1 and tb.counters.steps_adopted == 1
    assert tb.utc_from_boot(74.0) == pytest.approx(utc0 + 1.02 * 64 + 0.5, abs=0.002)


def test_place_drops_a_nan_origin_and_converts_through_wgs84():
    mission = GeoPoint(17.5934, 78.1230, 540.0)
    place = VehiclePlace(mission)
    assert not place.on_origin(GeoPoint(float("nan"), 78.1, 540.0)) and place.origins_dropped == 1
    assert not place.valid
    import pymap3d

    lat, lon, alt = pymap3d.enu2geodetic(3.0, -2.0, 1.0, *mission.as_list())
    assert place.on_origin(GeoPoint(lat, lon, alt))
    p, v = place.to_mission(np.array([1.0, 1.0, 0.5]), np.array([0.2, 0.0, 0.0]))
    np.testing.assert_allclose(p, [4.0, -1.0, 1.5], atol=1e-6)
    np.testing.assert_allclose(v, [0.2, 0.0, 0.0], atol=1e-6)


def _through_ecef(p, v, src, dst):
    """pymap3d's own ENU (about ``src``) -> ECEF -> ENU (about ``dst``) of a position and a velocity."""
    import pymap3d

    x, y, z = pymap3d.enu2ecef(p[0], p[1], p[2], src.lat_deg, src.lon_deg, src.alt_m)
    e, n, u = pymap3d.ecef2enu(x, y, z, dst.lat_deg, dst.lon_deg, dst.alt_m)
    vx, vy, vz = pymap3d.enu2uvw(v[0], v[1], v[2], src.lat_deg, src.lon_deg)
    return (e, n, u), pymap3d.uvw2enu(vx, vy, vz, dst.lat_deg, dst.lon_deg)


def test_cached_tangent_frames_are_bit_identical_to_pymap3d():
    # local_ned / geodetic keep the origins' trigonometry; the per-sample arithmetic must stay pymap3d's exactly
    import pymap3d

    from sitl.wire.time_place import GeodeticPoint, VehicleTimePlace

    rng = np.random.default_rng(11)
    for lat, lon, alt in ((47.397742, 8.545594, 488.0), (-33.9, 151.2, 12.5), (0.0, 0.0, 0.0)):
        m = GeodeticPoint(lat, lon, alt)
        tp = VehicleTimePlace(m, origin_offset_m=tuple(rng.normal(0.0, 30.0, 3)))
        for _ in range(200):
            p, v = rng.normal(0.0, 20.0, 3), rng.normal(0.0, 3.0, 3)
            pos, vel = tp.local_ned(p, v)
            (e, n, u), (ve, vn, vu) = _through_ecef(p, v, m, tp.origin)     # NED: (n, e, -u)
            assert pos.tobytes() == np.array([n, e, -u], dtype=float).tobytes()
            assert vel.tobytes() == np.array([vn, ve, -vu], dtype=float).tobytes()
            g = tp.geodetic(p)
            want = pymap3d.enu2geodetic(float(p[0]), float(p[1]), float(p[2]), m.lat_deg, m.lon_deg, m.alt_m)
            assert (g.lat_deg, g.lon_deg, g.alt_m) == tuple(float(c) for c in want)


def test_place_to_mission_is_bit_identical_to_pymap3d():
    rng = np.random.default_rng(12)
    mission = GeoPoint(47.397742, 8.545594, 488.0)
    place = VehiclePlace(mission)
    for origin in (GeoPoint(47.3978, 8.5457, 489.5), GeoPoint(47.3970, 8.5440, 480.0)):
        assert place.on_origin(origin)
        for _ in range(200):
            p, v = rng.normal(0.0, 20.0, 3), rng.normal(0.0, 3.0, 3)
            got_p, got_v = place.to_mission(p, v)
            want_p, want_v = _through_ecef(p, v, origin, mission)
            assert got_p.tobytes() == np.array(want_p, dtype=float).tobytes()
            assert got_v.tobytes() == np.array(want_v, dtype=float).tobytes()


def test_time_base_takes_on_a_clock_that_drifts_past_the_threshold_before_its_rate_is_known():
    # 4 % slow from boot (a starved SITL): the second SYSTEM_TIME is already off by more than the step threshold
    # at rate 0, so the drift is first held as a step; the held samples form their own line and are adopted with it.
    tb = TimeBase(step_threshold_s=0.03, step_confirm_s=3.0)
    utc0 = 1.8e9
    for k in range(30):
        tb.on_system_time(int((utc0 + 1.04 * k) * 1e6), 10.0 + k)
    assert tb.counters.steps_adopted == 1 and tb.rate == pytest.approx(0.04, abs=1e-3)
    assert tb.utc_from_boot(39.5) == pytest.approx(utc0 + 1.04 * 29.5, abs=0.005)


def test_sitl_geodetic_conversion_equals_pymap3d_bit_for_bit():
    """The SITL's GLOBAL_POSITION_INT / GPS_RAW_INT position goes through its own copy of pymap3d's
    ecef2geodetic (without pymap3d's per-call overhead): the same numbers to the bit, also at the poles."""
    import pymap3d

    from sitl.wire.time_place import _ecef2geodetic_wgs84

    rng = np.random.default_rng(5)
    points = [pymap3d.geodetic2ecef(rng.uniform(-89.9, 89.9), rng.uniform(-180, 180), rng.uniform(-100, 3000))
              for _ in range(3000)]
    points += [(0.0, 0.0, 6356752.3), (0.0, 0.0, -6356752.3), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
    for p in points:
        got, want = _ecef2geodetic_wgs84(*p), pymap3d.ecef2geodetic(*p)
        assert [np.float64(v).tobytes() for v in got] == [np.float64(v).tobytes() for v in want], p
