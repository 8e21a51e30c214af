"""The disturbance the planner holds over its horizon, conditioned from the chaser filter's estimate.

The filter's disturbance ``w`` (chaser_filter.py) has to follow gusts, so its process noise is high
(``estimator.chaser_process_cov``, 5.0 in configs/realistic.toml), and then it also follows the telemetry's
noise: its change from one replan to the next is about 0.2 m/s^2 rms in every air, calm to severe (the plans'
``w`` in the realistic campaign's logs, first 3 s of each mission). The planner holds it constant over 2.5 s, so
each replan answers that noise with a new manoeuvre: in calm air the chaser then hovers about 0.11 m above the
docking point it is asked to hold 0.02 m above (precision case, seeds 1-10, 3/10 docked; 10/10 with Table I's
0.5).

Conditioning, per axis (``[estimator.planner_disturbance]``; off by default):

- a running mean of ``w`` with time constant ``smoothing_s`` (first order, updated at each telemetry sample);
- a dead band ``deadband`` about it: the planner gets the mean plus whatever of ``w``'s departure from it exceeds
  the band, ``w_s + sign(d) max(|d| - band, 0)``, ``d = w - w_s``. Departures inside the band (the noise) are
  removed; a gust larger than the band reaches the planner at once, less the band, and the mean then follows it.

The filter's own estimate is unchanged (the thrust-scale estimate and the logs read it).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PlannerDisturbance"]


class PlannerDisturbance:
    """Smoothing with a dead band of the filter's disturbance, for the planner. ``smoothing_s`` 0: pass-through."""

    def __init__(self, smoothing_s: float, deadband: float) -> None:
        if not (math.isfinite(smoothing_s) and smoothing_s >= 0.0 and math.isfinite(deadband) and deadband >= 0.0):
            raise ValueError(f"PlannerDisturbance: smoothing_s {smoothing_s} and deadband {deadband} must be >= 0")
        self.smoothing_s = float(smoothing_s)
        self.deadband = float(deadband)
        self._mean: np.ndarray | None = None

    @property
    def enabled(self) -> bool:
        return self.smoothing_s > 0.0

    def reset(self) -> None:
        self._mean = None

    def update(self, dt: float, w: np.ndarray) -> None:
        """Fold in the filter's estimate after a telemetry sample ``dt`` seconds after the previous one. A
        non-finite estimate is ignored (the filter drops such samples itself)."""
        w = np.asarray(w, dtype=float).reshape(3)
        if not np.isfinite(w).all():
            return
        if not self.enabled:
            return
        if self._mean is None:
            self._mean = w.copy()
        elif dt > 0.0:
            self._mean = self._mean + min(dt / self.smoothing_s, 1.0) * (w - self._mean)

    def value(self, w: np.ndarray) -> np.ndarray:
        """The disturbance for the planner, given the filter's current estimate ``w`` (returned as it is when
        conditioning is off or nothing has been folded in yet)."""
        w = np.asarray(w, dtype=float).reshape(3)
        if not self.enabled or self._mean is None:
            return w
        d = w - self._mean
        if self.deadband <= 0.0:
            return self._mean.copy()
        return self._mean + np.sign(d) * np.maximum(np.abs(d) - self.deadband, 0.0)
