"""Issue 14, sensor errors on telemetry: bias drift (Gauss-Markov), attitude noise, latency; off = unchanged."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from sitl.config import SitlConfigError, load_sitl_config  # noqa: E402
from sitl.config_realism import SensorsConfig  # noqa: E402
from sitl.lockstep import LockstepSitl  # noqa: E402
from sitl.wire.sensor_errors import DelayLine, SensorErrors, rotate_body  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def _messages(sim: LockstepSitl, name: str, seconds: float, kind: str):
    mav = mavlink2.MAVLink(None, 245, 191)
    mav.robust_parsing = True
    out = []
    for _ in range(int(round(seconds / 0.02))):
        sim.advance(0.02)
        got = mav.parse_buffer(sim.link(name).read()) or []
        out += [(sim.time_s, m) for m in got if m.get_type() == kind]
    return out


def test_gauss_markov_bias_has_its_stationary_std_and_correlation():
    cfg = SensorsConfig.model_validate({"position": {"bias_std": 0.1, "bias_tau_s": 2.0}})
    errs = SensorErrors(cfg, np.random.default_rng(3))
    samples = []
    for k in range(1, 200_001):
        errs.advance(k * 0.02)
        samples.append(errs.position.value.copy())
    s = np.array(samples)
    assert s.std(axis=0) == pytest.approx([0.1] * 3, rel=0.1)
    lag = int(2.0 / 0.02)                                   # one correlation time: exp(-1)
    c = np.corrcoef(s[:-lag, 0], s[lag:, 0])[0, 1]
    assert c == pytest.approx(math.exp(-1.0), abs=0.06)


def test_rotate_body_by_hand():
    q = rotate_body(np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, math.pi / 2]))
    assert q == pytest.approx([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])


def test_delay_line_returns_the_sample_of_latency_ago():
    line = DelayLine(0.02)
    for k in range(10):
        line.push(k * 0.005, k)
    assert line.get(9 * 0.005) == 5                     # 45 ms - 20 ms = 25 ms: sample 5


def test_defaults_are_off_and_config_errors_name_the_key():
    cfg = load_sitl_config(PAPER)
    assert not SensorErrors.active(cfg.sitl.sensors) and cfg.sitl.sensors.latency_s == 0.0
    with pytest.raises(SitlConfigError, match=r"sitl\.sensors\.latency_s"):
        load_sitl_config(PAPER, {"sitl": {"sensors": {"latency_s": -0.01}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.sensors\.attitude\.noise_deg"):
        load_sitl_config(PAPER, {"sitl": {"sensors": {"attitude": {"noise_deg": -1}}}})


def test_latency_reports_the_position_of_20_ms_ago():
    over = {"scenario": {"target_motion": "constant_velocity", "target_disturbance_std": 0.0},
            "wind": {"sigma": 0.0},
            "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0, "sensors": {"latency_s": 0.02}}}
    cfg = load_sitl_config(PAPER, over)
    with LockstepSitl(cfg, 1) as sim:
        msgs = _messages(sim, "target", 1.0, "LOCAL_POSITION_NED")
        assert len(msgs) > 10
        v = cfg.vehicles.target
        # the target's own clock and estimator origin (its boot offset, its origin offset from the mission's)
        start = np.array(cfg.scenario.target_start) - np.array(v.origin_offset_m)
        for _, m in msgs[5:]:
            t = m.time_boot_ms / 1000.0 - v.boot_offset_s
            east_truth_then = start[0] + 0.15 * (t - 0.02)
            assert m.y == pytest.approx(east_truth_then, abs=2e-4)        # NED y = east
            assert m.x == pytest.approx(start[1] + 0.10 * (t - 0.02), abs=2e-4)


def test_attitude_noise_and_bias_on_attitude_messages():
    over = {"wind": {"sigma": 0.0}, "scenario": {"target_disturbance_std": 0.0},
            "sitl": {"sensors": {"attitude": {"noise_deg": 0.3, "bias_deg": 0.5, "bias_tau_s": 1000.0}}}}
    cfg = load_sitl_config(PAPER, over)
    with LockstepSitl(cfg, 2) as sim:
        msgs = _messages(sim, "target", 4.0, "ATTITUDE")        # the kinematic target is exactly level
        roll = np.degrees([m.roll for _, m in msgs])
        pitch = np.degrees([m.pitch for _, m in msgs])
        assert 0.15 < roll.std() < 0.5 and 0.15 < pitch.std() < 0.5       # the white part
        assert abs(roll.mean()) > 0.01 or abs(pitch.mean()) > 0.01        # a bias (drawn, std 0.5 deg)
        quats = _messages(sim, "target", 0.5, "ATTITUDE_QUATERNION")
        assert quats and all(abs(m.q1) < 0.9999999 for _, m in quats)    # not exactly level either


def test_filter_error_is_a_second_faster_gauss_markov_added_to_the_bias():
    cfg = SensorsConfig.model_validate({
        "position": {"bias_std": 0.05, "bias_tau_s": 200.0, "filter_error_std": 0.01, "filter_error_tau_s": 1.5},
        "velocity": {"filter_error_std": 0.008, "filter_error_tau_s": 1.0}})
    assert SensorErrors.active(cfg)
    errs = SensorErrors(cfg, np.random.default_rng(5))
    pos, fast, vel = [], [], []
    for k in range(1, 100_001):
        errs.advance(k * 0.02)
        pos.append(errs.position_error())
        fast.append(errs.position_filter.value.copy())
        vel.append(errs.velocity_error())
    pos, fast, vel = np.array(pos), np.array(fast), np.array(vel)
    assert fast.std(axis=0) == pytest.approx([0.01] * 3, rel=0.1)
    assert vel.std(axis=0) == pytest.approx([0.008] * 3, rel=0.1)        # no velocity bias: the filter error alone
    lag = int(1.5 / 0.02)
    assert np.corrcoef(fast[:-lag, 1], fast[lag:, 1])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.06)
    # the reported error is the sum: the slow bias (std 0.05 over 200 s) shows as what the fast part leaves over
    slow = pos - fast
    assert np.abs(np.diff(slow, axis=0)).max() < 0.005 and slow.std() > 0.01
    # the filter error is smooth: step to step it moves far less than a white noise of its size would
    # (a first-order process of this std and 1/e time would step 0.16 std per 20 ms)
    assert np.diff(fast, axis=0).std() < 0.01 * 0.06


def test_filter_error_off_keeps_the_bias_only_noise_sequence():
    """A profile without filter errors draws exactly what it drew before they existed."""
    base = SensorsConfig.model_validate({"position": {"bias_std": 0.03, "bias_tau_s": 60.0}})
    a, b = SensorErrors(base, np.random.default_rng(7)), SensorErrors(base, np.random.default_rng(7))
    rng = np.random.default_rng(7)
    ref = rng.standard_normal(3) * 0.03        # the position bias's stationary draw, as before
    assert a.position.value == pytest.approx(ref)
    for k in range(1, 50):
        a.advance(k * 0.02)
        b.advance(k * 0.02)
    assert np.array_equal(a.position_error(), a.position.value)
    assert np.array_equal(a.position_error(), b.position_error())


def test_filter_error_config_errors_name_the_key():
    with pytest.raises(SitlConfigError, match=r"sitl\.sensors\.position\.filter_error_std"):
        load_sitl_config(PAPER, {"sitl": {"sensors": {"position": {"filter_error_std": -0.01}}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.sensors\.velocity\.filter_error_tau_s"):
        load_sitl_config(PAPER, {"sitl": {"sensors": {"velocity": {"filter_error_tau_s": 0.0}}}})


def test_filter_error_reaches_local_position_ned():
    over = {"wind": {"sigma": 0.0}, "scenario": {"target_disturbance_std": 0.0},
            "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0,
                     "sensors": {"position": {"filter_error_std": 0.02, "filter_error_tau_s": 0.5}}}}
    cfg = load_sitl_config(PAPER, over)
    with LockstepSitl(cfg, 3) as sim:
        msgs = _messages(sim, "target", 6.0, "LOCAL_POSITION_NED")   # a level target held still: the error alone
        x = np.array([m.x for _, m in msgs])
        assert 0.008 < x.std() < 0.04                                # the filter error, std 0.02
        assert np.diff(x).std() < 0.4 * x.std()                      # correlated, not white


def _held_rigid_target(fly_on_estimate: bool, seconds: float = 6.0):
    """A rigid target in still air with a constant position bias (std 0.3 m, held over the run), told to hold
    0.5 m east of its start: (hold point, true position, reported position, bias) at the end (world ENU)."""
    over = {"wind": {"sigma": 0.0}, "vehicles": {"target": {"dynamics": "rigid"}},
            "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0,
                     "sensors": {"flight_controller_on_estimate": fly_on_estimate,
                                 "position": {"bias_std": 0.3, "bias_tau_s": 1.0e6}}}}
    cfg = load_sitl_config(PAPER, over)
    hold = np.array(cfg.scenario.target_start) + [0.5, 0.0, 0.0]
    with LockstepSitl(cfg, 4) as sim:
        sim.stack.controllers["target"].hold(hold, sim.time_s)    # as a reposition command would
        msgs = _messages(sim, "target", seconds, "LOCAL_POSITION_NED")
        origin = np.array(cfg.vehicles.target.origin_offset_m)
        m = msgs[-1][1]
        reported = np.array([m.y, m.x, -m.z]) + origin            # NED -> ENU, in the mission frame
        truth = sim.stack.world.truth("target").position
        bias = sim.stack.endpoints["target"].telemetry.errors.position.value.copy()
    assert np.linalg.norm(bias) > 0.1                              # the drawn bias is large enough to tell
    return hold, truth, reported, bias


def test_on_truth_a_hold_flies_to_the_point_and_only_its_report_is_off_by_the_bias():
    hold, truth, reported, bias = _held_rigid_target(False)
    np.testing.assert_allclose(truth, hold, atol=0.02)
    np.testing.assert_allclose(reported, hold + bias, atol=0.02)


def test_on_its_estimate_a_hold_flies_the_bias_and_its_report_reads_the_point():
    # PX4 holds where EKF2 says the point is: the vehicle is off by the estimate's error, its report on the point
    hold, truth, reported, bias = _held_rigid_target(True)
    np.testing.assert_allclose(truth, hold - bias, atol=0.02)
    np.testing.assert_allclose(reported, hold, atol=0.02)


def test_on_its_estimate_a_level_attitude_command_flies_the_attitude_bias():
    level_east = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]   # NED yaw 90 deg: the scenario's
    tilts = {}
    for on in (False, True):
        over = {"wind": {"sigma": 0.0}, "sitl": {"sensors": {
            "flight_controller_on_estimate": on, "attitude": {"bias_deg": 1.0, "bias_tau_s": 1.0e6}}}}
        cfg = load_sitl_config(PAPER, over)
        with LockstepSitl(cfg, 5) as sim:
            enc = mavlink2.MAVLink(None, 245, 191)
            chaser = sim.link("chaser")
            for k in range(50):
                chaser.write(enc.set_attitude_target_encode(0, 1, 1, 7, level_east, 0, 0, 0, 0.5).pack(enc))
                enc.seq = (enc.seq + 1) % 256
                if k == 1:
                    chaser.write(enc.command_long_encode(1, 1, 176, 0, 129, 6, 0, 0, 0, 0, 0).pack(enc))
                sim.advance(0.02)
            assert sim.stack.controllers["chaser"].mode.label == "OFFBOARD"
            q = sim.stack.world.truth("chaser").quaternion
            bias = np.degrees(sim.stack.endpoints["chaser"].telemetry.errors.attitude.value)
            z = [2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)]
            tilts[on] = (math.degrees(math.acos(min(1.0, z[2]))), float(np.hypot(bias[0], bias[1])))
    assert tilts[False][0] < 0.05                                  # level on truth
    assert tilts[True][0] == pytest.approx(tilts[True][1], abs=0.05) and tilts[True][1] > 0.2   # off by the bias


def test_flying_on_the_estimate_is_off_by_default():
    assert not load_sitl_config(PAPER).sitl.sensors.flight_controller_on_estimate
