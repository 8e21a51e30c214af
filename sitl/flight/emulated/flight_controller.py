"""This project's PX4-like flight controller for one vehicle: the commander (the one mode state machine), the
offboard setpoint, and the inner loops that fly the vehicle's body.

A setpoint arrives from the wire as an :class:`~sitl.flight.base.OffboardSetpoint` (already in ENU/FLU), is
validated and stored here once, and flown by the inner loops while the commander is in OFFBOARD and armed. The
commander's decisions (Hold, Land, OFFBOARD, arm, disarm) are applied to the loops at once, inside this class;
the stack only forwards the resulting events to the wire and the truth log.

Inner loops by body kind, chosen by the factory:
- :class:`RotorLoops` for a rigid body: attitude and rate loops, position hold and land, mixer and land detector,
  run every physics step as the body's :class:`~sitl.physics.bodies.RotorController`;
- :class:`MotionSourceLoops` for a kinematic body (the paper's target): nothing to steer; Land and motors-off
  are passed to its motion source.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import Protocol, Sequence

import numpy as np

from sitl.config import SitlConfig, loop_steps
from sitl.flight.base import OffboardSetpoint, PositionSetpoint
from sitl.flight.emulated.attitude_controller import AttitudeController
from sitl.flight.emulated.commander import (ArmingChanged, Commander, CommanderEvent, CommanderParams, CommandResult,
                                            FlightMode, ModeChanged)
from sitl.flight.emulated.land_detector import LandDetector
from sitl.flight.emulated.mixer import QuadMixer
from sitl.flight.emulated.position_controller import PositionController
from sitl.physics.bodies import KinematicBody, RigidBody
from sitl.physics.model import ROTOR_YAW_SIGN, max_rotor_thrust, rotor_positions, vehicle_inertia
from sitl.wire.sensor_errors import SensorErrors, rotate_body

__all__ = ["EmulatedFlightController", "MotionSourceLoops", "RotorLoops"]


class _Loop(Enum):
    """Which inner loop runs. Not a mode: set only when the commander decides, never on its own."""

    IDLE = "idle"          # disarmed: motors off
    ATTITUDE = "attitude"  # offboard attitude + thrust
    RATES = "rates"        # offboard body rates + thrust
    HOLD = "hold"          # position hold
    POSITION = "position"  # offboard position (+ velocity feed-forward) through the position controller
    LAND = "land"          # descend at the land speed, then motors off


def _unit_quaternion(q) -> tuple[float, float, float, float]:
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (4,) or not np.isfinite(arr).all():
        raise ValueError("quaternion must be 4 finite numbers (w, x, y, z)")
    n = math.sqrt(arr.dot(arr))   # np.linalg.norm's own expression, without its dispatch
    if not 0.9 < n < 1.1:
        raise ValueError(f"quaternion must be unit length (norm {n:.4f})")
    w, x, y, z = (float(v) / n for v in arr)
    return (w, x, y, z)


class _Loops(Protocol):
    loop: _Loop

    def fly(self, sp: OffboardSetpoint) -> None: ...

    def fly_position(self, sp: PositionSetpoint) -> None: ...

    def hold(self, position: Sequence[float] | None = None) -> None: ...

    def land(self) -> None: ...

    def motors_on(self) -> None: ...

    def motors_off(self) -> None: ...

    @property
    def landed(self) -> bool: ...


class RotorLoops:
    """Attitude/rate loops, position hold, land, mixer and land detector of a rigid quadrotor, at physics rate.

    Owns the loops' state and references; must not touch the commander or the wire."""

    def __init__(self, cfg: SitlConfig, name: str, body: RigidBody) -> None:
        v = cfg.vehicle(name)
        dt = cfg.sitl.physics_dt
        self.mass = v.mass_kg
        self.amax = v.max_thrust_per_mass
        self.hover = v.hover_thrust
        # multi-rate, as PX4's: the attitude/rate loops every _att_every physics steps, the position loop every
        # _pos_every; in between the motors hold the last command and the attitude loop the last position output
        self._att_every = loop_steps(cfg.sitl.attitude.loop_rate_hz, dt)
        self._pos_every = loop_steps(cfg.sitl.position.loop_rate_hz, dt, self._att_every)
        self._step = 0
        self._held: list[float] | None = None      # the mixer's last output
        self._held_loop: _Loop | None = None       # the loop that produced it
        self.att = AttitudeController(cfg.sitl.attitude, vehicle_inertia(cfg, name).diag_inertia,
                                      dt * self._att_every)
        self.pos = PositionController(cfg.sitl.position, cfg.world.gravity, v.max_thrust_per_mass,
                                      dt * self._pos_every)
        self.mixer = QuadMixer(rotor_positions(cfg, name)[:, :2], ROTOR_YAW_SIGN,
                               cfg.sitl.airframe.yaw_torque_per_thrust, max_rotor_thrust(cfg, name))
        self.detector = LandDetector(cfg.sitl.position.landed_speed, cfg.sitl.position.landed_time_s, dt)
        self.yaw = math.radians(cfg.scenario.yaw_deg)
        self._body = body
        self.armed = True
        self.loop = _Loop.HOLD
        self.sp: OffboardSetpoint | None = None
        self.psp: PositionSetpoint | None = None
        self.position_output: tuple[tuple[float, float, float, float], float] | None = None  # last q_sp, thrust
        self.hold_pos = tuple(float(x) for x in cfg.scenario.chaser_start)
        # the errors of the vehicle's own estimate, when it flies on it (``fly_on_estimate``); None: on truth
        self.estimate: SensorErrors | None = None
        body.controller = self

    # ---- references (called by the flight controller when the commander decides) ----------------------
    def fly(self, sp: OffboardSetpoint) -> None:
        if self.loop not in (_Loop.ATTITUDE, _Loop.RATES):  # attitude <-> rates keeps the rate loop's integrators
            self.att.reset()
        self.loop = _Loop.RATES if sp.is_rates else _Loop.ATTITUDE
        self.sp = sp

    def fly_position(self, sp: PositionSetpoint) -> None:
        if self.loop is not _Loop.POSITION:
            self.pos.reset()
            self.position_output = None
            self.loop = _Loop.POSITION
        self.psp = sp

    def hold(self, position: Sequence[float] | None = None) -> None:
        self.hold_pos = tuple(self.flown_state()[0]) if position is None else tuple(float(x) for x in position)
        if self.loop is not _Loop.HOLD:
            self.pos.reset()
            self.position_output = None
            self.loop = _Loop.HOLD

    def land(self) -> None:
        if self.loop is not _Loop.LAND:
            self.hold_pos = tuple(self.flown_state()[0])
            self.pos.reset()
            self.position_output = None
            self.loop = _Loop.LAND

    def motors_on(self) -> None:
        self.armed = True

    def motors_off(self) -> None:
        self.armed = False
        self.loop = _Loop.IDLE

    # ---- the physics layer's RotorController ----------------------------------------------------------
    def rotor_thrusts(self, body: RigidBody) -> list[float] | None:
        loop = self.loop
        if not self.armed or loop is _Loop.IDLE or (loop is _Loop.LAND and self.detector.landed):
            self._held = None
            return None
        step = self._step
        self._step = step + 1
        if self._att_every > 1:
            # a loop switch takes effect at once (the commander's decision); otherwise the scheduler's phase
            if self._held is not None and self._held_loop is loop and step % self._att_every:
                return self._held
            self._held_loop = loop
            self._held = out = self._run_loops(body, loop, step)
            return out
        return self._run_loops(body, loop, step)

    def flown_state(self) -> tuple[list[float], list[float]]:
        """Position and velocity the position loops fly on: truth, or truth plus the estimate's errors."""
        body, est = self._body, self.estimate
        if est is None:
            return body.p, body.v
        (e0, e1, e2), (f0, f1, f2) = est.position_error().tolist(), est.velocity_error().tolist()
        p, v = body.p, body.v
        return [p[0] + e0, p[1] + e1, p[2] + e2], [v[0] + f0, v[1] + f1, v[2] + f2]

    def _attitude(self, body: RigidBody):  # noqa: ANN202 - 4 floats w, x, y, z
        """Attitude the attitude loop flies on: truth, or truth turned by the estimate's attitude bias."""
        est = self.estimate
        return body.q if est is None else rotate_body(body.q, est.attitude.value).tolist()

    def _run_loops(self, body: RigidBody, loop: _Loop, step: int) -> list[float]:
        integrate = not body.on_ground
        if loop is _Loop.RATES:
            sp = self.sp
            thrust = sp.thrust
            tx, ty, tz = self.att.update_rates(body.w, sp.rates_flu, integrate=integrate)
        else:
            if loop is _Loop.ATTITUDE:
                q_sp, thrust = self.sp.q_enu_flu, self.sp.thrust
            elif self.position_output is not None and step % self._pos_every:
                q_sp, thrust = self.position_output    # between position-loop runs: its last output
            elif loop is _Loop.POSITION:
                psp = self.psp
                yaw = self.yaw if psp.yaw_enu is None else psp.yaw_enu
                p, v = self.flown_state()
                q_sp, thrust = self.pos.update(p, v, psp.position_enu, yaw, v_ff=psp.velocity_enu)
                self.position_output = (q_sp, thrust)
            else:
                p, v = self.flown_state()
                q_sp, thrust = self.pos.update(p, v, self.hold_pos, self.yaw, descend=loop is _Loop.LAND)
                self.position_output = (q_sp, thrust)
            tx, ty, tz = self.att.update(self._attitude(body), body.w, q_sp, integrate=integrate)
        return self.mixer.mix(thrust * self.mass * self.amax, tx, ty, tz)

    def after_step(self, body: RigidBody) -> None:
        loop = self.loop
        may_land = loop in (_Loop.LAND, _Loop.IDLE) or (
            loop in (_Loop.ATTITUDE, _Loop.RATES) and self.sp.thrust <= self.hover)
        self.detector.update(body.on_ground, body.v, may_land)

    @property
    def landed(self) -> bool:
        return self.detector.landed

    @property
    def ground_contact_expected(self) -> bool:
        return self.loop is _Loop.LAND or self.detector.landed


class MotionSourceLoops:
    """A kinematic body has nothing to steer: Land and motors-off go to its motion source, the rest is kept."""

    def __init__(self, body: KinematicBody) -> None:
        self._body = body
        self.loop = _Loop.HOLD

    def fly(self, sp: OffboardSetpoint) -> None:
        self.loop = _Loop.RATES if sp.is_rates else _Loop.ATTITUDE

    def fly_position(self, sp: PositionSetpoint) -> None:
        self.loop = _Loop.POSITION   # a motion source follows its own path

    def hold(self, position: Sequence[float] | None = None) -> None:
        self.loop = _Loop.HOLD

    def land(self) -> None:
        self.loop = _Loop.LAND
        self._body.land()

    def motors_on(self) -> None:
        pass

    def motors_off(self) -> None:
        self.loop = _Loop.IDLE
        self._body.cut_motors()

    @property
    def landed(self) -> bool:
        return self._body.landed


class EmulatedFlightController:
    """One vehicle's PX4-like flight controller: commander, offboard setpoint and inner loops.

    Owns the vehicle's mode, arming and failsafe state and its one stored setpoint; drives its body only through
    the inner loops. Must not encode or decode MAVLink (the wire's job) nor step physics (the world's)."""

    def __init__(self, name: str, params: CommanderParams, loops: _Loops, hover_thrust: float) -> None:
        self.name = name
        self.hover_thrust = hover_thrust
        self.commander = Commander(params, armed=True, mode=FlightMode.HOLD)
        self._loops = loops
        self._setpoint: OffboardSetpoint | None = None
        self._position_setpoint: PositionSetpoint | None = None   # set when the latest setpoint was a position
        self._events: list[CommanderEvent] = []
        # boot armed in Hold where the world placed the vehicle
        loops.hold()

    def fly_on_estimate(self, errors: SensorErrors) -> None:
        """Fly the loops on the vehicle's own estimate (truth plus ``errors``, the ones its telemetry reports), as
        PX4 flies on EKF2's ([sitl.sensors] flight_controller_on_estimate). A motion source has no loops to fly."""
        loops = self._loops
        if isinstance(loops, RotorLoops):
            loops.estimate = errors
            if loops.loop is _Loop.HOLD:    # booted in Hold: where it believes it is
                loops.hold_pos = tuple(loops.flown_state()[0])

    # ---- state ----------------------------------------------------------------------------------------
    @property
    def mode(self) -> FlightMode:
        return self.commander.mode

    @property
    def armed(self) -> bool:
        return self.commander.armed

    @property
    def failsafe(self) -> bool:
        return self.commander.failsafe

    @property
    def landed(self) -> bool:
        return self._loops.landed

    @property
    def setpoint(self) -> OffboardSetpoint | None:
        """The latest accepted offboard attitude setpoint (kept across mode changes, as PX4 keeps its last one);
        while a position setpoint is flown, the attitude and thrust its position controller commands (PX4's
        ATTITUDE_TARGET then reports the position controller's output too)."""
        if self._position_setpoint is not None:
            out = getattr(self._loops, "position_output", None)
            if out is not None:
                return OffboardSetpoint(out[0], out[1], 7)   # ATTITUDE_TARGET: attitude + thrust, body rates ignored
        return self._setpoint

    @property
    def position_setpoint(self) -> PositionSetpoint | None:
        return self._position_setpoint

    @property
    def flying_offboard(self) -> bool:
        return self.commander.mode is FlightMode.OFFBOARD and self.commander.armed

    @property
    def inner_loop(self) -> str:
        """Which inner loop runs now: "idle" | "attitude" | "rates" | "hold" | "land" (for tests and logs)."""
        return self._loops.loop.value

    # ---- inputs from the wire -------------------------------------------------------------------------
    def offboard_setpoint(self, now_s: float, sp: OffboardSetpoint | None, *, proof_of_life: bool) -> None:
        """Store ``sp`` (None: a frame that set nothing), note offboard proof of life, fly it if in OFFBOARD.
        Bad values raise ValueError (the wire has validated them; a direct caller may not have)."""
        if sp is not None:
            thrust = float(sp.thrust)
            if not math.isfinite(thrust):
                raise ValueError("thrust must be finite")
            rates = sp.rates_flu
            if rates is not None:
                arr = np.asarray(rates, dtype=float).reshape(-1)
                if arr.shape != (3,) or not np.isfinite(arr).all():
                    raise ValueError("body rates must be 3 finite numbers (FLU rad/s)")
                rates = (float(arr[0]), float(arr[1]), float(arr[2]))
            self._setpoint = OffboardSetpoint(_unit_quaternion(sp.q_enu_flu), min(max(thrust, 0.0), 1.0),
                                              int(sp.type_mask), rates)
            self._position_setpoint = None
        if proof_of_life:
            self.commander.note_proof_of_life(now_s)
        self._fly_setpoint()

    def offboard_position(self, now_s: float, sp: PositionSetpoint) -> None:
        """Store a position setpoint (proof of offboard life, as PX4's offboard_control_mode position), fly it if in
        OFFBOARD. Bad values raise ValueError (the wire has validated them; a direct caller may not have)."""
        vals = np.asarray((*sp.position_enu, *sp.velocity_enu), dtype=float)
        if vals.shape != (6,) or not np.isfinite(vals).all() or (sp.yaw_enu is not None
                                                                   and not math.isfinite(sp.yaw_enu)):
            raise ValueError("a position setpoint must be finite (ENU m, m/s, rad)")
        self._position_setpoint = PositionSetpoint(
            tuple(float(x) for x in vals[:3]), tuple(float(x) for x in vals[3:]),
            None if sp.yaw_enu is None else float(sp.yaw_enu), int(sp.type_mask))
        self.commander.note_proof_of_life(now_s)
        self._fly_setpoint()

    def request_mode(self, now_s: float, mode: FlightMode | None) -> CommandResult:
        result = self.commander.request_mode(now_s, mode)
        self._apply_commander()
        return result

    def request_arming(self, now_s: float, arm: bool, *, force: bool = False) -> CommandResult:
        result = self.commander.request_arming(now_s, arm, force=force, landed=self.landed)
        self._apply_commander()
        return result

    def update(self, now_s: float) -> None:
        self.commander.update(now_s, landed=self.landed)
        self._apply_commander()

    def pop_events(self) -> list[CommanderEvent]:
        events, self._events = self._events, []
        return events

    # ---- direct flight, for tools and tests that drive a world without a wire --------------------------
    def fly_attitude(self, q_enu_flu, thrust: float, now_s: float = 0.0) -> None:
        """Offboard attitude + thrust, entering OFFBOARD if needed (as a companion would)."""
        self._fly_direct(now_s, OffboardSetpoint(tuple(q_enu_flu), thrust, 7))

    def fly_rates(self, rates_flu, thrust: float, now_s: float = 0.0) -> None:
        q = self._setpoint.q_enu_flu if self._setpoint is not None else (1.0, 0.0, 0.0, 0.0)
        self._fly_direct(now_s, OffboardSetpoint(q, thrust, 128 | 4, tuple(rates_flu)))

    def hold(self, position: Sequence[float] | None = None, now_s: float = 0.0) -> None:
        """Position hold at ``position`` (ENU; None = where it is now), start heading kept."""
        if position is not None:
            pos = np.asarray(position, dtype=float).reshape(-1)
            if pos.shape != (3,) or not np.isfinite(pos).all():
                raise ValueError("hold position must be 3 finite numbers")
        self.request_mode(now_s, FlightMode.HOLD)
        if position is not None:
            self._loops.hold(position)

    def land(self, now_s: float = 0.0) -> None:
        self.request_mode(now_s, FlightMode.LAND)

    def disarm(self, now_s: float = 0.0) -> None:
        """Motors off (forced: a vehicle disarmed in the air falls)."""
        self.request_arming(now_s, False, force=True)

    def _fly_direct(self, now_s: float, sp: OffboardSetpoint) -> None:
        self.offboard_setpoint(now_s, sp, proof_of_life=True)
        if self.commander.mode is not FlightMode.OFFBOARD:
            self.request_mode(now_s, FlightMode.OFFBOARD)

    # ---- the commander's decisions, applied to the loops ----------------------------------------------
    def _fly_setpoint(self) -> None:
        if not self.flying_offboard:
            return
        if self._position_setpoint is not None:
            self._loops.fly_position(self._position_setpoint)
        elif self._setpoint is not None:
            self._loops.fly(self._setpoint)

    def _apply_commander(self) -> None:
        loops = self._loops
        for event in self.commander.pop_events():
            if isinstance(event, ModeChanged):
                if event.new is FlightMode.HOLD:
                    loops.hold()
                elif event.new is FlightMode.LAND:
                    loops.land()
                elif event.new is FlightMode.OFFBOARD:
                    self._fly_setpoint()
            elif isinstance(event, ArmingChanged):
                if event.armed:
                    loops.motors_on()
                    loops.hold()
                else:
                    loops.motors_off()
            self._events.append(event)


def build_emulated(cfg: SitlConfig, name: str, body: RigidBody | KinematicBody) -> EmulatedFlightController:
    """The emulated flight controller of vehicle ``name`` over its body (the loops follow the body's kind)."""
    params = CommanderParams(
        com_of_loss_t=cfg.sitl.com_of_loss_t,
        hold_land_after_s=cfg.sitl.hold_land_after_s,
        com_disarm_prflt=cfg.sitl.com_disarm_prflt,
    )
    loops: _Loops = RotorLoops(cfg, name, body) if isinstance(body, RigidBody) else MotionSourceLoops(body)
    return EmulatedFlightController(name, params, loops, cfg.vehicle(name).hover_thrust)
