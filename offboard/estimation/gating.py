"""Innovation gating and divergence detection from the normalised innovation squared (NIS).

For a consistent filter the NIS y' S^-1 y of an m-dimensional measurement is chi-square with m degrees of
freedom. A measurement above the ``gate_probability`` quantile is rejected (an outlier must not pull the
estimate). The filter is flagged as diverging when ``max_consecutive_rejects`` measurements in a row are
rejected (the estimate has lost the vehicle; the owner re-initialises from the next measurement) or when the
mean NIS over the last ``window`` accepted updates exceeds ``mean_factor * m`` (a filter whose model no longer
matches, e.g. an unmodelled manoeuvre). The flag clears after ``window`` accepted updates with a normal mean.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from scipy.stats import chi2


@dataclass(frozen=True)
class GatingSettings:
    gate_probability: float = 0.999
    window: int = 40
    max_consecutive_rejects: int = 10
    mean_factor: float = 3.0


@dataclass
class FilterCounters:
    updates: int = 0
    gated: int = 0
    non_finite: int = 0
    out_of_order: int = 0
    reinitialised: int = 0


class NisMonitor:
    def __init__(self, dim: int, settings: GatingSettings = GatingSettings()) -> None:
        self.dim = dim
        self.settings = settings
        self.gate = float(chi2.ppf(settings.gate_probability, dim))
        self._recent: deque[float] = deque(maxlen=settings.window)
        self.consecutive_rejects = 0
        self.last_nis: float | None = None
        self._lost = False
        self._recovering = False

    def reset(self) -> None:
        self._recent.clear()
        self.consecutive_rejects = 0
        self.last_nis = None
        self._lost = False
        self._recovering = False

    def check(self, nis: float) -> bool:
        """Record one innovation; True if the measurement may be used."""
        self.last_nis = nis
        if not nis <= self.gate:  # also catches NaN
            self.consecutive_rejects += 1
            if self.consecutive_rejects >= self.settings.max_consecutive_rejects:
                self._lost = True
            return False
        self.consecutive_rejects = 0
        self._recent.append(nis)
        if self._recovering and len(self._recent) == self._recent.maxlen:
            self._recovering = False
        return True

    @property
    def lost(self) -> bool:
        """Too many rejects in a row: the owner should re-initialise from the next measurement."""
        return self._lost

    def recovered(self) -> None:
        """The owner re-initialised; keep the diverging flag until a window of normal updates has passed."""
        self._lost = False
        self.consecutive_rejects = 0
        self._recent.clear()
        self._recovering = True

    @property
    def mean_nis(self) -> float | None:
        return sum(self._recent) / len(self._recent) if self._recent else None

    @property
    def diverging(self) -> bool:
        if self._lost or self._recovering:
            return True
        full = len(self._recent) == self._recent.maxlen
        return full and (self.mean_nis or 0.0) > self.settings.mean_factor * self.dim


def velocity_noise(cfg: object, override: float | None) -> float:
    """Velocity measurement noise std: the explicit argument, else ``estimator.velocity_noise_std``, else the
    number of ``position_noise_std`` (configs written before the key existed)."""
    if override is not None:
        return float(override)
    configured = getattr(cfg, "velocity_noise_std", None)
    return float(cfg.position_noise_std if configured is None else configured)  # type: ignore[attr-defined]
