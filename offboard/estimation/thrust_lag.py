"""The chaser's model of its own collective thrust: a first-order lag (time constant ``planner.tau_t``, identified
by ``python -m sitl.tools.characterise``) from the commanded thrust acceleration to the one the vehicle produces.

The companion propagates it between telemetry samples and uses it twice: as the thrust input of the chaser
filter's prediction (with the reported attitude; as it was ``estimator.filter_thrust_delay_s`` before the sample,
through ``ThrustHistory``, when that is set) and as the planner's initial thrust state ``a_T``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque


class ThrustLag:
    """Owns the modelled thrust acceleration ``a_T`` (m/s^2) and the last command it relaxes towards.

    Knows nothing of attitude or time bases: the caller advances it by vehicle-time steps and tells it what was
    commanded; ``reset`` returns to hover (vehicle restart)."""

    def __init__(self, tau_t: float, hover_accel: float) -> None:
        self.tau_t = tau_t
        self.hover_accel = hover_accel
        self.a_T = hover_accel
        self.commanded = hover_accel

    def reset(self) -> None:
        self.a_T = self.hover_accel
        self.commanded = self.hover_accel

    def command(self, a_cmd: float) -> None:
        """The thrust acceleration just sent to the vehicle."""
        self.commanded = a_cmd

    def advance(self, dt: float) -> float:
        """Propagate by ``dt`` seconds of vehicle time (exact discretisation of the first-order lag)."""
        self.a_T += (self.commanded - self.a_T) * (1.0 - math.exp(-dt / self.tau_t)) if dt > 0 else 0.0
        return self.a_T


class ThrustHistory:
    """The modelled thrust acceleration over the last ``span_s`` seconds of vehicle time, to read it back as it was
    ``delay`` ago: a position sample reports the state the thrust of some time before shaped (its command's way to
    the motors, the estimate's age), so that is the thrust the chaser filter must propagate the sample's interval
    with (``estimator.filter_thrust_delay_s``). A filter fed the thrust of now reads every fast thrust change as a
    disturbance of the opposite sign, and a planner that compensates it drives a limit cycle (docs/results.md)."""

    def __init__(self, span_s: float = 0.5) -> None:
        self.span_s = span_s
        self._t: deque[float] = deque()
        self._a: deque[float] = deque()

    def reset(self) -> None:
        self._t.clear()
        self._a.clear()

    def add(self, t: float, a_T: float) -> None:
        """The model's thrust at vehicle time ``t`` (times must not decrease; a clock reset calls ``reset``)."""
        if self._t and t < self._t[-1]:
            self.reset()
        self._t.append(t)
        self._a.append(a_T)
        while len(self._t) > 2 and self._t[1] <= t - self.span_s:
            self._t.popleft()
            self._a.popleft()

    def at(self, t: float) -> float:
        """The thrust at vehicle time ``t``, linear between the recorded times, held beyond their ends."""
        ts, a = self._t, self._a
        if not ts:
            raise LookupError("no thrust recorded")
        if t >= ts[-1]:
            return a[-1]
        if t <= ts[0]:
            return a[0]
        k = bisect_right(ts, t)          # ts[k-1] <= t < ts[k]
        t0, t1 = ts[k - 1], ts[k]
        return a[k - 1] + (a[k] - a[k - 1]) * (t - t0) / (t1 - t0)
