"""The capture rule with a dwell (docking.capture_dwell_s): a chaser passing through the capture ball at a
relative speed under eps_v latches at once by the paper's rule, and not at all when the rule must hold 0.5 s."""

from pathlib import Path

import numpy as np

from sitl.config import load_sitl_config
from sitl.physics.capture import CaptureMonitor

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
LEVEL = (1.0, 0.0, 0.0, 0.0)
STILL = (0.0, 0.0, 0.0)


def _fly(dwell_s: float, heights, dt: float = 0.001):
    """Step the chaser straight down (then as ``heights`` says) over a level, still target; capture time or None."""
    cfg = load_sitl_config(PAPER, {"docking": {"capture_dwell_s": dwell_s}})
    monitor = CaptureMonitor(cfg, physics=None)
    offset = np.array(cfg.docking.target_interface) - np.array(cfg.docking.chaser_interface)
    prev = None
    for k, h in enumerate(heights):
        t = k * dt
        v = (0.0, 0.0, 0.0 if prev is None else (h - prev) / dt)
        prev = h
        if monitor.check(t, tuple(offset + [0.0, 0.0, h]), v, LEVEL, STILL, (0.0, 0.0, 0.0), STILL, LEVEL, STILL):
            return t, cfg
    return None, cfg


def _through_the_ball(speed: float = 0.12, dt: float = 0.001) -> np.ndarray:
    """Down from 0.4 m above the docking point to 0.19 m and back up at 0.12 m/s (under eps_v): 0.33 s inside the
    0.21 m ball."""
    down = np.arange(0.4, 0.19, -speed * dt)
    up = down[::-1]
    return np.concatenate([down, up])


def test_the_paper_rule_latches_on_entering_the_ball_below_eps_v():
    t, cfg = _fly(0.0, _through_the_ball())
    assert t is not None
    h_at = 0.4 - 0.12 * t
    assert abs(h_at - cfg.docking.eps_p) < 0.002


def test_with_a_dwell_a_pass_through_the_ball_does_not_latch():
    t, _ = _fly(0.5, _through_the_ball())
    assert t is None


def test_with_a_dwell_a_held_docking_point_latches_after_the_dwell():
    heights = np.concatenate([np.arange(0.4, 0.15, -0.12 * 0.001), np.full(1000, 0.15)])
    t_paper, _ = _fly(0.0, heights)
    t_dwell, _ = _fly(0.5, heights)
    assert t_paper is not None and t_dwell is not None
    assert abs((t_dwell - t_paper) - 0.5) < 0.002
