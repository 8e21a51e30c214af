"""mission.command_after_replan: a new plan's first command goes out in the cycle that made the plan, after the
sample's answer from the old plan; off (the paper's profile), the new plan flies from the next sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiments.lockstep import LockstepTrial
from offboard.config import ConfigError, load_offboard_config
from offboard.link.frames import attitude_from_tilt

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
CALM = {"wind": {"sigma": 0.0}, "sitl": {"position_noise_std": 0.0, "velocity_noise_std": 0.0}}


def _replan_cycles(after_replan: bool, seconds: float = 2.0) -> list[tuple[list[np.ndarray], np.ndarray, np.ndarray]]:
    """Per cycle that adopted a new plan after the first: (the attitudes sent that cycle, the old plan's and the
    new plan's command attitude at the sample)."""
    overrides = {**CALM, "mission": {"command_after_replan": after_replan}}
    trial = LockstepTrial(PAPER, seed=1, overrides=overrides)
    comp, out = trial.companion, []
    sent: list[np.ndarray] = []
    send = comp.link.send_attitude_target

    def recording_send(q, thrust, time_boot_ms):   # the real send, with what it was given kept
        sent.append(np.asarray(q, dtype=float).copy())
        return send(q, thrust, time_boot_ms)

    comp.link.send_attitude_target = recording_send
    try:
        while trial.sitl.time_s < seconds:
            before = comp.plan
            sent.clear()
            trial.sitl.advance(trial.step_s)
            trial.target.step()
            comp.step()
            if before is not None and comp.plan is not before:
                t = comp._last_plan_t
                old = attitude_from_tilt(*before.command_at(t)[:2], comp.yaw)
                new = attitude_from_tilt(*comp.plan.command_at(t)[:2], comp.yaw)
                out.append((list(sent), old, new))
    finally:
        trial.close()
    return out


def _same_attitude(a: np.ndarray, b: np.ndarray) -> bool:
    return abs(abs(float(np.dot(a, b))) - 1.0) < 1e-9


def test_a_new_plan_is_commanded_in_the_cycle_that_made_it():
    cycles = _replan_cycles(True)
    assert len(cycles) > 5
    differing = 0
    for sent, old, new in cycles:
        assert len(sent) == 2                       # the sample's answer, then the new plan's first command
        assert _same_attitude(sent[0], old) and _same_attitude(sent[-1], new)
        differing += not _same_attitude(old, new)
    assert differing > 0                            # the check can tell the two plans apart


def test_without_it_the_new_plan_waits_for_the_next_sample():
    cycles = _replan_cycles(False)
    assert len(cycles) > 5
    for sent, old, _ in cycles:
        assert len(sent) == 1 and _same_attitude(sent[0], old)


def test_command_after_replan_must_be_a_boolean():
    with pytest.raises(ConfigError, match="command_after_replan"):
        load_offboard_config(PAPER, overrides={"mission": {"command_after_replan": "sometimes"}})
