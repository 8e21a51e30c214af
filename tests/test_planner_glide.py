"""The final-approach glide reference: on the docking axis, never below the docking point, optionally capped."""

from pathlib import Path

import numpy as np

from offboard.config import load_offboard_config
from offboard.planning.planner import Planner
from offboard.planning.model import P as PS

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _glide(overrides=None, height=0.6):
    cfg = load_offboard_config(CONFIGS / "paper.toml", overrides)
    planner = Planner(cfg)
    n = cfg.planner.horizon
    pos = np.tile([1.0, 0.0, 1.0], (n + 1, 1))
    vel = np.zeros((n + 1, 3))
    x0 = np.zeros(12)
    x0[PS] = pos[0] + planner.offset + np.array([0.0, 0.0, height])
    ref, vel_ref = planner._glide(x0, pos, vel)
    return cfg, planner, pos, ref, vel_ref


def test_glide_descends_monotonically_to_the_docking_point_and_never_below():
    _, planner, pos, ref, vel_ref = _glide()
    heights = ref[:, 2] - (pos[:, 2] + planner.offset[2])
    assert abs(heights[0] - 0.6) < 1e-12
    assert np.all(np.diff(heights) < 0) and np.all(heights > 0)
    assert np.allclose(ref[:, :2], (pos + planner.offset)[:, :2])


def test_descent_cap_bounds_the_reference_speed_and_joins_the_exponential():
    cfg, planner, pos, ref, vel_ref = _glide({"planner": {"approach_max_descent_mps": 0.2}})
    heights = ref[:, 2] - (pos[:, 2] + planner.offset[2])
    assert np.all(-vel_ref[:, 2] <= 0.2 + 1e-12)
    steps = -np.diff(heights) / cfg.planner.dt
    assert np.all(steps <= 0.2 + 1e-9)
    assert np.all(np.diff(heights) < 0) and heights.min() > 0  # still a glide, continuous where the laws meet


def test_capture_hold_levels_the_glide_off_inside_the_capture_sphere():
    cfg, planner, pos, ref, vel_ref = _glide({"planner": {"capture_hold_fraction": 0.5}})
    h_f = 0.5 * cfg.docking.eps_p
    heights = ref[:, 2] - (pos[:, 2] + planner.offset[2])
    assert np.all(np.diff(heights) < 0) and np.all(heights > h_f)
    decay = np.exp(-cfg.planner.horizon * cfg.planner.dt / cfg.planner.approach_time_constant)
    assert abs(heights[-1] - (h_f + (0.6 - h_f) * decay)) < 1e-9   # the excess over the hold decays, not the height
    assert np.allclose(-vel_ref[:, 2], (heights - h_f) / cfg.planner.approach_time_constant)


def test_capture_hold_sends_a_chaser_below_it_back_up():
    cfg, planner, pos, ref, vel_ref = _glide({"planner": {"capture_hold_fraction": 0.5}}, height=0.02)
    h_f = 0.5 * cfg.docking.eps_p
    heights = ref[:, 2] - (pos[:, 2] + planner.offset[2])
    assert np.all(np.diff(heights) > 0) and np.all(heights < h_f + 1e-12)
    assert np.all(vel_ref[:, 2] > 0)                     # climbing back towards the hold height
    decay = np.exp(-cfg.planner.horizon * cfg.planner.dt / cfg.planner.approach_time_constant)
    assert abs(heights[-1] - (h_f - (h_f - 0.02) * decay)) < 1e-9


def test_creep_enters_the_capture_sphere_at_the_creep_speed_without_a_step():
    over = {"planner": {"approach_creep_mps": 0.05, "approach_creep_fraction": 1.0}}
    cfg, planner, pos, ref, vel_ref = _glide(over, height=0.4)
    eps_p, dt = cfg.docking.eps_p, cfg.planner.dt
    heights = ref[:, 2] - (pos[:, 2] + planner.offset[2])
    speed = -vel_ref[:, 2]
    assert np.all(np.diff(heights) < 0) and np.all(speed >= 0.05 - 1e-12)
    inside = heights <= eps_p
    assert inside.any() and np.allclose(speed[inside], 0.05)             # through the sphere at the creep speed
    assert np.all(np.abs(np.diff(speed)) < 0.03)                          # the speed joins it continuously
    np.testing.assert_allclose(-np.diff(heights) / dt, 0.5 * (speed[1:] + speed[:-1]), atol=0.005)


def test_creep_is_time_invariant_from_any_height():
    over = {"planner": {"approach_creep_mps": 0.05, "approach_creep_fraction": 1.0}}
    _, planner, _, _, _ = _glide(over)
    h, _ = planner._creep_heights(0.6)
    h_later, _ = planner._creep_heights(float(h[5]))                      # replanning half a second later
    np.testing.assert_allclose(h_later[:-5], h[5:], atol=1e-9)
