"""Issue 14, precision approach: the relative track's velocity (its bias state, measurements newer than the last
detection) and the planner's input-rate cost."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from offboard.config import RelativeTrackConfig, load_offboard_config
from offboard.estimation.relative_track import RelativeTrack
from offboard.planning.planner import ChaserEstimate, Phase, Planner, TargetPrediction
from offboard.planning.scp import ScpProblem, ScpReference
from realistic_cycles import realistic_cycles

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def _fly_static_pair(track, bias: np.ndarray, seconds: float = 20.0, seed: int = 3) -> np.ndarray:
    """A target hovering 0.3 m below the chaser: camera at 30 Hz (4 mm), the estimates' relative velocity at 50 Hz
    (0.03 m/s noise) carrying ``bias``. Returns the track's mean velocity over the second half."""
    rng = np.random.default_rng(seed)
    r = np.array([0.0, 0.0, -0.3])
    n = int(seconds * 30)
    late = []
    for k in range(n):
        t = k / 30.0
        for tv in (t - 0.03, t - 0.01):
            track.add_velocity(tv, bias + 0.03 * rng.standard_normal(3))
        track.add_detection(t, r + 0.004 * rng.standard_normal(3))
        if k >= n // 2:
            late.append(track.state(t)[1])
    return np.mean(late, axis=0)


def test_the_velocity_bias_state_takes_the_estimates_bias_out_of_the_relative_velocity():
    bias = np.array([0.02, -0.025, 0.015])
    plain = _fly_static_pair(RelativeTrack(RelativeTrackConfig(enabled=True)), bias)
    with_bias = RelativeTrack(RelativeTrackConfig(enabled=True, velocity_bias_std=0.015))
    v = _fly_static_pair(with_bias, bias)
    assert np.abs(plain).max() > 0.015                      # without the state most of the bias stays in
    assert np.abs(v).max() < 0.004                          # with it the camera's positions take it out
    assert with_bias.velocity_bias == pytest.approx(bias, abs=0.006)


@pytest.mark.parametrize("newest", [True, False])
def test_fuse_newest_velocity_uses_measurements_newer_than_the_last_detection(newest):
    track = RelativeTrack(RelativeTrackConfig(enabled=True, fuse_newest_velocity=newest))
    for k in range(60):                                     # 2 s at rest
        t = k / 30.0
        track.add_velocity(t - 0.01, np.zeros(3))
        track.add_detection(t, np.array([0.0, 0.0, -0.3]))
    last = 59 / 30.0
    for j in range(1, 4):                                   # then the pair starts to close at 0.2 m/s
        track.add_velocity(last + 0.01 * j, np.array([0.0, 0.0, 0.2]))
    _, v = track.state(last + 0.03)
    if newest:
        assert v[2] > 0.1                                   # seen before the next frame arrives
    else:
        assert v[2] == pytest.approx(0.0, abs=1e-9)         # only once the next frame has been fused
    _, v_at_frame = track.state(last)
    assert v_at_frame[2] == pytest.approx(0.0, abs=1e-9)    # and the fused state itself is untouched


@pytest.fixture(scope="module")
def cfg():
    return load_offboard_config(CONFIG)


def _rate_cfg(cfg, r_rate):
    return cfg.model_copy(update={"planner": cfg.planner.model_copy(update={
        "weights": cfg.planner.weights.model_copy(update={"r_rate": r_rate})})})


def test_the_input_rate_cost_in_the_subproblem_is_the_exact_change_of_the_input_costs(cfg):
    c = _rate_cfg(cfg, [3.0, 2.0, 0.5])
    scp = ScpProblem(c)
    N = scp.N
    rng = np.random.default_rng(1)
    U = scp.u_hover + 0.05 * rng.standard_normal((N, 3))
    du = 0.02 * rng.standard_normal((N, 3))
    tgt = np.zeros((N + 1, 3))
    ref = ScpReference(tgt, tgt, tgt - [0, 0, 1], tgt, False, u_prev=scp.u_hover + [0.03, -0.02, 0.4])
    x0 = np.zeros(12)
    x0[8] = c.world.gravity
    X = scp.model.rollout(x0, U)
    scp.assemble(x0, X, U, ref, 0.5, scp._no_col)
    z = np.zeros(scp.n)
    z[scp.iU] = du
    P = scp.P.toarray()
    P = np.triu(P) + np.triu(P, 1).T                        # Clarabel reads the upper triangle
    quad = 0.5 * z @ P @ z + scp._q @ z

    def input_costs(U_):
        d = U_ - scp.u_cost_ref
        ch = np.diff(np.vstack([ref.u_prev, U_]), axis=0)
        return float((scp.wu * d * d).sum() + (scp.wr * ch * ch).sum())

    expected = input_costs(U + du) - input_costs(U) + scp.rho_u * float((du * du).sum())
    assert quad == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_with_an_input_rate_cost_a_replan_moves_the_command_in_flight_less(cfg):
    def first_change(r_rate) -> float:
        planner = Planner(_rate_cfg(cfg, r_rate))
        N, dt = planner.N, planner.dt
        target = np.tile(cfg.scenario.target_start, (N + 1, 1)).astype(float)
        prediction = TargetPrediction(0.0, dt, target, np.zeros_like(target))
        x = ChaserEstimate(p=target[0] + [0.3, 0.0, 0.8], v=np.zeros(3), roll=0.0, pitch=0.0,
                           a_T=cfg.world.gravity, w=np.zeros(3))
        first = planner.plan(x, prediction, Phase.STANDOFF)
        # the next replan sees the chaser 5 cm/s faster than it is (estimate noise)
        noisy = dataclasses.replace(x, v=np.array([0.05, -0.05, 0.05]))
        again = planner.plan(noisy, TargetPrediction(0.1, dt, target, np.zeros_like(target)), Phase.STANDOFF)
        return float(np.abs(np.array(again.inputs[0]) - np.array(first.command_at(0.1)))[:2].max())

    assert first_change([20.0, 20.0, 0.2]) < 0.5 * first_change([0.0, 0.0, 0.0])


@pytest.mark.parametrize("source", ["filter", "reported"])
def test_in_a_lockstep_trial_the_relative_velocity_follows_truth_from_either_velocity_source(source):
    errors = []
    for c, t, _, truth in realistic_cycles({"wind": {"dryden": {"intensity": "light"}},
                                            "estimator": {"relative": {"target_velocity": source}}}):
        if c.relative is None or not c.relative.active(t - 0.02):
            continue
        errors.append(np.abs(c.relative.state(t - 0.02)[1] - truth).max())
    assert len(errors) > 100
    # the largest axis: a few cm/s, the estimates' noise (measured: filter 0.04, reported 0.06), not a lag or a sign
    assert np.median(errors) < 0.08


def _closing_pair(carry: bool) -> tuple[RelativeTrack, float]:
    """2 s at rest (camera 30 Hz, estimates' relative velocity 100 Hz), then, after the last frame, the relative
    velocity ramps at 1 m/s^2 (a target rebounding in the wash) and the estimates see it before the camera."""
    track = RelativeTrack(RelativeTrackConfig(enabled=True, velocity_bias_std=0.015, carry_velocity_increments=carry))
    bias = np.array([0.01, -0.01, 0.02])      # the estimates' relative velocity is biased: the increment cancels it
    for k in range(60):
        t = k / 30.0
        for j in range(3):
            track.add_velocity(t - 0.03 + 0.01 * j, bias)
        track.add_detection(t, np.array([0.0, 0.0, -0.3]))
    last = 59 / 30.0
    for j in range(1, 8):                      # measurements at last + 10 .. 70 ms
        track.add_velocity(last + 0.01 * j, bias + np.array([0.0, 0.0, 1.0 * 0.01 * j]))
    return track, last


def test_carrying_by_velocity_increments_follows_the_relative_acceleration_since_the_last_frame():
    track, last = _closing_pair(carry=True)
    r, v = track.state(last + 0.07)
    # the velocity changed by 0.07 m/s since the frame, the position by the integral 0.5 * 1 * 0.07^2 = 2.45 mm
    assert v[2] == pytest.approx(0.07, abs=0.004)
    assert v[:2] == pytest.approx([0.0, 0.0], abs=0.004)
    assert r[2] - (-0.3) == pytest.approx(0.00245, abs=0.0006)
    r_late, v_late = track.state(last + 0.09)  # beyond the newest measurement the increment is held
    assert v_late[2] == pytest.approx(v[2], abs=1e-12)
    assert r_late[2] - r[2] == pytest.approx(v[2] * 0.02, abs=1e-4)
    _, v_frame = track.state(last)             # at the frame itself nothing is added
    assert v_frame[2] == pytest.approx(0.0, abs=0.004)


def test_without_the_increments_the_state_is_carried_at_constant_velocity():
    track, last = _closing_pair(carry=False)
    r, v = track.state(last + 0.07)
    assert v[2] == pytest.approx(0.0, abs=0.004)
    assert r[2] == pytest.approx(-0.3, abs=0.001)
