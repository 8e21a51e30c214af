"""PX4's simulated GNSS: a slowly wandering offset (``[sitl.px4.noise] gps_bias_*``) under HIL_GPS, as the emulated
vehicles' estimates carry one (``[sitl.sensors.position] bias_*``)."""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pymap3d
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from sitl.config import SitlConfigError, load_sitl_config  # noqa: E402
from sitl.flight.px4.hil_sensors import HilSensors, SensorNoise  # noqa: E402
from sitl.flight.px4.vehicle import RigidState  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
HOME = (47.0, 8.0, 400.0)


def _fixes(noise: SensorNoise, seconds: float, rate_hz: float = 10.0, seed: int = 1) -> np.ndarray:
    """ENU position errors of the HIL_GPS fixes of a vehicle held still at the origin."""
    sensors = HilSensors(*HOME, np.random.default_rng(seed), noise, mag_field_ned_gauss=np.array([0.2, 0.0, 0.4]))
    mav = mavlink2.MAVLink(None, 1, 1)
    out = []
    for k in range(int(seconds * rate_hz)):
        state = RigidState(k / rate_hz, np.zeros(3), np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))
        m = sensors.hil_gps(mav, state)
        out.append(pymap3d.geodetic2enu(m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, *HOME))
    return np.array(out)


def test_gps_bias_wanders_with_its_std_and_correlation_time():
    quiet = dict(gps_pos_std_h=0.0, gps_pos_std_v=0.0, gps_vel_std=0.0)
    err = _fixes(SensorNoise(**quiet, gps_bias_std_m=0.3, gps_bias_tau_s=5.0), 4000.0)
    assert err.std(axis=0) == pytest.approx([0.3] * 3, rel=0.1)
    lag = 50                                           # 5 s at 10 Hz: one correlation time
    assert np.corrcoef(err[:-lag, 0], err[lag:, 0])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.06)
    off = _fixes(SensorNoise(**quiet), 20.0)
    assert np.abs(off).max() < 0.02                    # no bias: the 1e-7 deg / mm encoding only


def test_gps_bias_off_keeps_the_noise_sequence():
    a = _fixes(SensorNoise(), 5.0, seed=4)
    b = _fixes(SensorNoise(gps_bias_std_m=0.0, gps_bias_tau_s=10.0), 5.0, seed=4)
    assert np.array_equal(a, b)


def test_realistic_profile_gives_px4_the_emulated_vehicles_slow_offset_and_keys_are_checked():
    cfg = load_sitl_config(CONFIGS / "realistic.toml")
    assert cfg.sitl.px4.noise.gps_bias_std_m == cfg.sitl.sensors.position.bias_std
    assert cfg.sitl.px4.noise.gps_bias_tau_s == cfg.sitl.sensors.position.bias_tau_s
    assert dataclasses.asdict(SensorNoise())["gps_bias_std_m"] == 0.0
    with pytest.raises(SitlConfigError, match=r"sitl\.px4\.noise\.gps_bias_tau_s"):
        load_sitl_config(CONFIGS / "paper.toml", {"sitl": {"px4": {"noise": {"gps_bias_tau_s": 0.0}}}})
