"""State estimation on the companion: the chaser's [p, v, w] filter and the target's CV/CA filter (filterpy)."""

from offboard.estimation.chaser_filter import ChaserFilter
from offboard.estimation.gating import FilterCounters, GatingSettings, NisMonitor
from offboard.estimation.target_filter import TargetFilter

__all__ = ["ChaserFilter", "TargetFilter", "NisMonitor", "GatingSettings", "FilterCounters"]
