"""The chaser filter propagates each position sample's interval with the thrust that acted then
(``estimator.filter_thrust_delay_s``): on the realistic profile the state a sample reports is 20 ms old
(``[sitl.sensors] latency_s``), and on the lockstep before ``[sitl.wire] lockstep_replan_compute_s`` every command
reached the motors 30 ms after it was sent as well. Fed the thrust of the sample's arrival, the filter read every
fast thrust change as a disturbance of the opposite sign, and the planner, compensating it, drove a 1.4 Hz limit
cycle over the target (precision case, seed 38 on that lockstep: +-0.6 m/s vertically for 15 s, no capture)."""

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial

REALISTIC = Path(__file__).resolve().parents[1] / "configs" / "realistic.toml"


def _flight(delay_s: float | None, seconds: float):
    """(stamps, reported vertical velocity, modelled thrust, thrust's vertical share, the filter's vertical
    acceleration input) per position sample while the companion's commands fly the chaser; ``delay_s`` None: the
    profile's own."""
    overrides = None if delay_s is None else {"estimator": {"filter_thrust_delay_s": delay_s}}
    trial = LockstepTrial(REALISTIC, seed=1, overrides=overrides)
    comp = trial.companion
    rows, inputs = [], []
    predict = comp.chaser_filter.predict
    fuse = comp._fuse_position

    def recording_predict(dt, accel):
        inputs.append(float(accel[2]))
        return predict(dt, accel)

    def recording_fuse(sample):
        fuse(sample)
        if comp.session.commands_fly and comp._attitude is not None:
            w, x, y, _ = comp._attitude.quaternion_enu_flu
            rows.append((sample.time_boot_s, sample.velocity_enu[2], comp.thrust_lag.a_T, 1 - 2 * (x * x + y * y),
                         inputs[-1]))

    comp.chaser_filter.predict = recording_predict
    comp._fuse_position = recording_fuse
    try:
        trial.run(duration_s=seconds)
    finally:
        trial.close()
    return np.array(rows).T, trial.cfg


def _residual(t, vz, thrust, c33, delay, g):
    """Std of the reported vertical acceleration minus the modelled thrust's ``delay`` earlier, slow part removed."""
    acc = np.diff(vz) / np.diff(t)
    r = acc - (np.interp(t[1:] - delay, t, thrust * c33) - g)
    r = r - np.convolve(r, np.ones(25) / 25, mode="same")
    return float(r[25:-25].std())


def test_the_reported_velocity_follows_the_thrust_of_the_configured_delay_before_not_that_of_now():
    (t, vz, thrust, c33, _), cfg = _flight(None, 8.0)
    g = cfg.world.gravity
    delay = cfg.estimator.filter_thrust_delay_s
    assert delay > 0, "configs/realistic.toml sets the delay it measured"
    assert len(t) > 200
    now, delayed = _residual(t, vz, thrust, c33, 0.0, g), _residual(t, vz, thrust, c33, delay, g)
    assert delayed < 0.8 * now, (now, delayed)
    # and the configured delay is near the best one (10 ms steps around it)
    scan = {d: _residual(t, vz, thrust, c33, d, g) for d in np.arange(0.0, 0.121, 0.01)}
    best = min(scan, key=scan.get)
    assert abs(best - delay) <= 0.021, scan


def test_the_filter_is_fed_the_modelled_thrust_of_the_delay_before_each_sample():
    (t, _, thrust, c33, accel_z), cfg = _flight(0.07, 4.0)
    g = cfg.world.gravity
    expected = np.interp(t - 0.07, t, thrust) * c33 - g
    # the first samples' thrust 70 ms earlier may predate the record of flying: skip them
    k = np.searchsorted(t, t[0] + 0.1)
    assert accel_z[k:] == pytest.approx(expected[k:], abs=1e-9)
    undelayed = thrust * c33 - g
    assert np.abs(accel_z[k:] - undelayed[k:]).max() > 0.5   # the thrust changed within 70 ms: not now's


def test_the_delay_is_identified_from_a_run_folder_as_the_profile_sets_it(tmp_path):
    from experiments.thrust_delay import identify, main

    trial = LockstepTrial(REALISTIC, seed=2, run_dir=tmp_path)
    try:
        trial.run()
    finally:
        trial.close()
    got = identify(tmp_path)
    assert got.plans >= 20
    # the motors follow the modelled thrust at once (only the sample after a replan waits, 10 ms), a 20 ms old
    # estimate, half a sample
    assert got.actuation_s == pytest.approx(0.0, abs=0.0101)
    # the age is read off the filter's velocity estimate, which adds its own few ms of lag: 0.005-0.03 s over the 100
    # moderate trials of seeds 21-40 (median 0.02), so one run is held to +-15 ms
    assert got.age_s == pytest.approx(0.02, abs=0.0151)
    assert got.delay_s == pytest.approx(trial.cfg.estimator.filter_thrust_delay_s, abs=0.0201)
    assert main([str(tmp_path)]) == 0
    assert main([str(tmp_path / "missing")]) == 1      # a folder that is not a run: said, not a traceback
