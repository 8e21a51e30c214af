"""Closed-loop flight behaviour at the World API level (ENU world, FLU body)."""

import math
from pathlib import Path

import numpy as np
import pytest

from sitl.config import load_sitl_config
from sitl.flight.factory import world_with_controllers
from sitl.physics.truth import EventKind

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def _cfg(**wind):
    return load_sitl_config(PAPER, {"wind": wind} if wind else None)


def _quat_rp(roll: float, pitch: float) -> np.ndarray:
    """ZYX Euler (yaw 0) -> quaternion w, x, y, z."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    return np.array([cr * cp, sr * cp, cr * sp, -sr * sp])


def _roll_pitch(q) -> tuple[float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    return roll, pitch


def test_ten_degree_roll_step_settles_within_ten_percent_in_under_300_ms():
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    world.step(200)
    step = math.radians(10.0)
    fcs["chaser"].fly_attitude(_quat_rp(step, 0.0), 0.5 / math.cos(step))
    rolls = []
    for _ in range(600):
        world.step(1)
        rolls.append(_roll_pitch(world.truth("chaser").quaternion)[0])
    rolls = np.array(rolls)
    outside = np.nonzero(np.abs(rolls - step) > 0.1 * step)[0]
    settle_s = (outside[-1] + 1) * world.dt
    assert settle_s <= 0.3, f"settled after {settle_s:.3f} s"
    assert rolls[:50].max() < step          # it is a response, not a jump
    assert abs(rolls[-1] - step) < 0.02 * step


def test_hover_thrust_without_wind_holds_altitude_in_attitude_mode():
    cfg = _cfg(sigma=0.0)
    world, fcs = world_with_controllers(cfg, seed=0)
    fcs["chaser"].fly_attitude(np.array([1.0, 0.0, 0.0, 0.0]), cfg.vehicles.chaser.hover_thrust)
    z0 = world.truth("chaser").position[2]
    zs = []
    for _ in range(50):
        world.step(100)
        zs.append(world.truth("chaser").position[2])
    assert world.time_s == pytest.approx(5.0)
    assert np.max(np.abs(np.array(zs) - z0)) <= 0.05


def test_thrust_above_hover_climbs_and_below_sinks():
    cfg = _cfg(sigma=0.0)
    for thrust, sign in ((0.6, 1.0), (0.4, -1.0)):
        world, fcs = world_with_controllers(cfg, seed=0)
        fcs["chaser"].fly_attitude(np.array([1.0, 0.0, 0.0, 0.0]), thrust)
        world.step(500)
        assert sign * world.truth("chaser").velocity[2] > 0.3


def test_tilting_body_z_toward_plus_x_accelerates_plus_x():
    """Positive FLU pitch (nose down) tilts body z toward +x ENU: the paper's v_x' = a_T sin(theta)."""
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    theta = math.radians(5.0)
    q = _quat_rp(0.0, theta)
    body_z = np.array([2 * (q[1] * q[3] + q[0] * q[2]), 2 * (q[2] * q[3] - q[0] * q[1]), 1 - 2 * (q[1] ** 2 + q[2] ** 2)])
    assert body_z[0] > 0.08
    fcs["chaser"].fly_attitude(q, 0.5 / math.cos(theta))
    world.step(600)
    truth = world.truth("chaser")
    assert truth.velocity[0] > 0.3 and abs(truth.velocity[1]) < 0.01
    assert _roll_pitch(truth.quaternion)[1] == pytest.approx(theta, abs=math.radians(0.5))


def test_positive_roll_accelerates_minus_y():
    """The paper's v_y' = -a_T sin(phi) cos(theta): positive FLU roll (right side down) moves toward -y."""
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    phi = math.radians(5.0)
    fcs["chaser"].fly_attitude(_quat_rp(phi, 0.0), 0.5 / math.cos(phi))
    world.step(600)
    v = world.truth("chaser").velocity
    assert v[1] < -0.3 and abs(v[0]) < 0.01


def test_hold_keeps_position_in_wind():
    cfg = _cfg(sigma=0.3)
    world, fcs = world_with_controllers(cfg, seed=4)
    start = np.array(cfg.scenario.chaser_start)
    errs = []
    for _ in range(100):
        world.step(100)
        errs.append(np.linalg.norm(world.truth("chaser").position - start))
    assert np.linalg.norm(world.wind.velocity) > 0.3     # there was wind to reject
    assert max(errs) < 0.05, f"max hold error {max(errs):.3f} m"


def test_hold_moves_to_a_commanded_position():
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    goal = np.array([-2.0, 0.5, 2.0])
    fcs["chaser"].hold(goal)
    world.step(8000)
    assert np.linalg.norm(world.truth("chaser").position - goal) < 0.03


def test_land_descends_near_land_speed_and_reports_landed():
    cfg = _cfg()
    world, fcs = world_with_controllers(cfg, seed=2)
    fcs["chaser"].land()
    world.step(800)
    assert world.truth("chaser").velocity[2] == pytest.approx(-cfg.sitl.position.land_speed, abs=0.1)
    for _ in range(60):
        world.step(100)
        if world.truth("chaser").landed:
            break
    truth = world.truth("chaser")
    assert truth.landed and truth.position[2] < 0.05
    assert any(e.kind is EventKind.LANDED for e in world.pop_events())
    assert world.collisions == []            # touchdown in Land is not a collision
    world.step(500)
    assert world.truth("chaser").thrust_norm < 0.05     # motors cut after touchdown


def test_disarmed_in_the_air_falls_and_hitting_the_ground_is_a_collision():
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    fcs["chaser"].disarm()
    world.step(1000)
    assert world.truth("chaser").thrust_norm < 0.01
    assert any(c.geom2 == "ground" or c.geom1 == "ground" for c in world.collisions)


def test_bad_commands_are_rejected():
    world, fcs = world_with_controllers(_cfg(), seed=0)
    with pytest.raises(ValueError):
        fcs["chaser"].fly_attitude(np.array([np.nan, 0, 0, 1.0]), 0.5)
    with pytest.raises(ValueError):
        fcs["chaser"].fly_attitude(np.array([2.0, 0, 0, 0]), 0.5)
    with pytest.raises(ValueError):
        fcs["chaser"].fly_attitude(np.array([1.0, 0, 0, 0]), float("inf"))
    with pytest.raises(KeyError):
        world.truth("nobody")
    assert fcs["chaser"].inner_loop == "hold"     # still flying its Hold


def test_hold_keeps_a_non_zero_start_heading_in_wind():
    cfg = load_sitl_config(PAPER, {"scenario": {"yaw_deg": 90.0}, "wind": {"sigma": 0.3}})
    world, fcs = world_with_controllers(cfg, seed=5)
    world.step(5000)
    w, x, y, z = world.truth("chaser").quaternion
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert yaw == pytest.approx(math.pi / 2, abs=math.radians(1.0))
    assert np.linalg.norm(world.truth("chaser").position - cfg.scenario.chaser_start) < 0.05


def test_yaw_setpoint_is_reached_through_rotor_drag_torque():
    world, fcs = world_with_controllers(_cfg(sigma=0.0), seed=0)
    yaw = math.radians(20.0)
    fcs["chaser"].fly_attitude(np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), 0.5)
    world.step(1500)
    w, x, y, z = world.truth("chaser").quaternion
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(yaw, abs=math.radians(1.0))
    assert abs(world.truth("chaser").velocity[2]) < 0.05
