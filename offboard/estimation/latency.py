"""Delay-aware first knot: the chaser's estimate carried forward over the telemetry's latency.

A vehicle's LOCAL_POSITION_NED and attitude describe its state some time before the message's timestamp (its
estimator's output delay, the link; ``estimator.telemetry_latency_s``, identified beside the actuator lags). The
planner's first knot is *now*, and the command it computes acts from now: planning from the old state spends the
first input on a state the vehicle has already left, which at a few centimetres from the target is the whole
margin. So the estimate is propagated through the planner's own continuous model over the latency, under the
commands that were in force over that interval (the current plan's; the vehicle flew them). The thrust state is
not propagated: the companion's thrust lag is already at the present (it runs on the commands it sent).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from offboard.planning.model import ReducedModel

__all__ = ["advance_state"]

CommandAt = Callable[[float], tuple[float, float, float]]


def advance_state(model: ReducedModel, x: np.ndarray, command_at: CommandAt, t_state: float, latency_s: float,
                  max_step_s: float = 0.01, keep_thrust: bool = True) -> np.ndarray:
    """The 12-state ``x`` (valid at ``t_state``) propagated to ``t_state + latency_s`` under ``command_at(t)``
    (RK4 steps of at most ``max_step_s``); the thrust state ``x[8]`` is kept as given unless ``keep_thrust`` is
    False (a state carried past the present: the thrust lag runs on over that part too)."""
    x = np.asarray(x, dtype=float)
    if latency_s <= 0.0:
        return x.copy()
    n = max(1, math.ceil(latency_s / max_step_s - 1e-9))
    h = latency_s / n
    out = x.copy()
    for i in range(n):
        u = np.asarray(command_at(t_state + (i + 0.5) * h), dtype=float)
        out = model.rk4_step(out, u, h)
    if keep_thrust:
        out[8] = x[8]
    return out
