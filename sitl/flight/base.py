"""The seam between the SITL's composition root and whatever flies a vehicle.

A flight controller is built per vehicle from config (:func:`sitl.flight.factory.build_flight_controllers`),
attaches itself to its body in the physics layer (a rigid body's rotor controller, or a kinematic body's
land/motors-off commands), and is driven by the stack between physics chunks. What it says on MAVLink is the
wire layer's business (``sitl.wire``), which talks to it through its own methods, never to the physics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

__all__ = ["FlightController", "FlightControllerFailure", "FlightEvent", "OffboardSetpoint", "PositionSetpoint"]


@dataclass(frozen=True)
class FlightEvent:
    """A plain event of a flight controller for the EVENT lines and the truth log (``kind`` e.g. "armed",
    "disarmed", "px4_ready"); the emulated one has its own richer commander events."""

    time_s: float
    kind: str
    text: str


class FlightControllerFailure(RuntimeError):
    """A flight controller can no longer fly its vehicle (e.g. its PX4 process died): the run must stop.

    Raised from the physics step or from :meth:`FlightController.update`; the composition root reports it and
    stops every process it started."""

    def __init__(self, vehicle: str, reason: str, detail: str = "") -> None:
        super().__init__(f"{vehicle}: {reason}")
        self.vehicle = vehicle
        self.reason = reason
        self.detail = detail          # e.g. the tail of PX4's log


@dataclass(frozen=True)
class OffboardSetpoint:
    """The latest offboard setpoint a vehicle accepted, in the world frames (ENU / FLU).

    ``rates_flu`` is None for an attitude setpoint; for a body-rate setpoint ``q_enu_flu`` is the attitude that
    came with it (the previous setpoint's, or the vehicle's when there was none), kept for ATTITUDE_TARGET.
    """

    q_enu_flu: tuple[float, float, float, float]
    thrust: float                                   # normalised collective thrust, 0..1
    type_mask: int                                  # as SET_ATTITUDE_TARGET carried it
    rates_flu: tuple[float, float, float] | None = None

    @property
    def is_rates(self) -> bool:
        return self.rates_flu is not None


@dataclass(frozen=True)
class PositionSetpoint:
    """SET_POSITION_TARGET_LOCAL_NED as accepted (PX4's offboard position control), in the world frame ENU:
    a position with an optional velocity feed-forward and heading, flown by the position controller."""

    position_enu: tuple[float, float, float]
    velocity_enu: tuple[float, float, float]        # feed-forward; zeros when the frame did not set it
    yaw_enu: float | None                           # heading (ENU, rad from east); None keeps the current one
    type_mask: int                                  # as SET_POSITION_TARGET_LOCAL_NED carried it


class FlightController(Protocol):
    """What the stack needs of every flight controller, whichever kind."""

    name: str

    def update(self, now_s: float) -> None:
        """Time-driven logic (failsafes, auto-disarm) at vehicle time ``now_s``, between physics chunks."""
        ...

    def pop_events(self) -> list[object]:
        """Mode and arming changes since the last call, for the wire and the truth log."""
        ...
