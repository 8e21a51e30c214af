"""Frame conversions and thrust scaling against hand-worked cases and round trips."""

import math

import numpy as np
import pytest

from offboard.link import frames
from offboard.config import load_offboard_config
from offboard.link.frames import (
    ThrustMap,
    attitude_from_tilt,
    enu_to_ned,
    euler_zyx_from_quat,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_canonical,
    quat_enu_flu_to_ned_frd,
    quat_from_euler_zyx,
    quat_multiply,
    quat_ned_frd_to_enu_flu,
    quat_rotate,
    quat_to_matrix,
    thrust_accel_world,
    thrust_direction,
    tilt_from_attitude,
    yaw_from_attitude,
)

CONFIG = "configs/paper.toml"
RNG = np.random.default_rng(7)


def random_unit_quaternions(n: int) -> np.ndarray:
    return quat_canonical(RNG.normal(size=(n, 4)))


def test_position_enu_to_ned_swaps_x_y_and_flips_z():
    np.testing.assert_array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(ned_to_enu([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


def test_climb_makes_ned_z_decrease():
    climb_enu = np.array([0.0, 0.0, 1.5])
    assert enu_to_ned(climb_enu)[2] == -1.5


def test_vector_conversions_round_trip_and_vectorise():
    v = RNG.normal(size=(50, 3))
    np.testing.assert_allclose(ned_to_enu(enu_to_ned(v)), v)
    np.testing.assert_allclose(frd_to_flu(flu_to_frd(v)), v)
    np.testing.assert_allclose(enu_to_ned(v)[7], enu_to_ned(v[7]))


def test_body_rates_flu_to_frd_flip_y_and_z():
    np.testing.assert_array_equal(flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


def test_identity_attitude_facing_east_is_ned_yaw_plus_90_degrees():
    q_ned = quat_enu_flu_to_ned_frd(np.array([1.0, 0.0, 0.0, 0.0]))
    roll, pitch, yaw = euler_zyx_from_quat(q_ned)
    assert roll == pytest.approx(0.0, abs=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(q_ned, [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)], atol=1e-12)


def test_facing_north_in_enu_is_ned_identity():
    q_enu = attitude_from_tilt(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(quat_enu_flu_to_ned_frd(q_enu), [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_positive_pitch_is_nose_down_in_frd_when_facing_east():
    # Positive planner pitch accelerates +x (east); facing east that is nose down: negative FRD pitch.
    roll, pitch, yaw = euler_zyx_from_quat(quat_enu_flu_to_ned_frd(attitude_from_tilt(0.0, 0.2, 0.0)))
    assert roll == pytest.approx(0.0, abs=1e-12)
    assert pitch == pytest.approx(-0.2)
    assert yaw == pytest.approx(math.pi / 2)


def test_positive_roll_is_right_wing_down_in_frd_when_facing_east():
    # Positive planner roll accelerates -y (south); facing east the right wing points south: positive FRD roll.
    roll, pitch, yaw = euler_zyx_from_quat(quat_enu_flu_to_ned_frd(attitude_from_tilt(0.2, 0.0, 0.0)))
    assert roll == pytest.approx(0.2)
    assert pitch == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2)


def test_thrust_axis_agrees_between_enu_and_ned_attitudes():
    for q in random_unit_quaternions(20):
        z_enu = quat_rotate(q, [0.0, 0.0, 1.0])  # FLU up
        z_ned = quat_rotate(quat_enu_flu_to_ned_frd(q), [0.0, 0.0, -1.0])  # FRD up is -z
        np.testing.assert_allclose(enu_to_ned(z_enu), z_ned, atol=1e-12)


def test_quaternion_conversion_round_trips():
    q = random_unit_quaternions(100)
    np.testing.assert_allclose(quat_ned_frd_to_enu_flu(quat_enu_flu_to_ned_frd(q)), q, atol=1e-12)
    np.testing.assert_allclose(quat_enu_flu_to_ned_frd(quat_ned_frd_to_enu_flu(q)), q, atol=1e-12)


def test_quaternion_conversion_maps_vectors_consistently():
    # R_ned_frd v_frd must equal enu_to_ned(R_enu_flu v_flu) for every body vector.
    for q in random_unit_quaternions(20):
        v_flu = RNG.normal(size=3)
        lhs = quat_rotate(quat_enu_flu_to_ned_frd(q), flu_to_frd(v_flu))
        np.testing.assert_allclose(lhs, enu_to_ned(quat_rotate(q, v_flu)), atol=1e-12)


def test_quat_multiply_composes_rotations():
    a, b = random_unit_quaternions(2)
    np.testing.assert_allclose(quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12)


def test_euler_zyx_round_trip():
    for roll, pitch, yaw in RNG.uniform([-1, -1, -3], [1, 1, 3], size=(20, 3)):
        np.testing.assert_allclose(euler_zyx_from_quat(quat_from_euler_zyx(roll, pitch, yaw)), [roll, pitch, yaw])


def test_attitude_body_z_is_the_papers_thrust_direction():
    for roll, pitch, yaw in RNG.uniform([-0.6, -0.6, -3], [0.6, 0.6, 3], size=(50, 3)):
        r = quat_to_matrix(attitude_from_tilt(roll, pitch, yaw))
        d = thrust_direction(roll, pitch)
        np.testing.assert_allclose(r @ [0.0, 0.0, 1.0], d, atol=1e-12)
        np.testing.assert_allclose(
            d, [math.sin(pitch), -math.sin(roll) * math.cos(pitch), math.cos(roll) * math.cos(pitch)]
        )


def test_positive_pitch_accelerates_east_and_positive_roll_south():
    assert thrust_direction(0.0, 0.3)[0] > 0
    assert thrust_direction(0.3, 0.0)[1] < 0
    # independent of yaw: the world thrust direction does not turn with the heading
    np.testing.assert_allclose(
        thrust_accel_world(attitude_from_tilt(0.1, 0.2, 1.3), 9.81),
        thrust_accel_world(attitude_from_tilt(0.1, 0.2, -0.4), 9.81),
        atol=1e-12,
    )


def test_tilt_and_yaw_round_trip():
    for roll, pitch, yaw in RNG.uniform([-1.2, -1.2, -3.1], [1.2, 1.2, 3.1], size=(50, 3)):
        q = attitude_from_tilt(roll, pitch, yaw)
        r2, p2 = tilt_from_attitude(q)
        assert (r2, p2) == pytest.approx((roll, pitch), abs=1e-9)
        assert yaw_from_attitude(q) == pytest.approx(yaw, abs=1e-9)
        np.testing.assert_allclose(attitude_from_tilt(r2, p2, yaw_from_attitude(q)), q, atol=1e-9)


def test_attitude_from_tilt_rejects_nan():
    with pytest.raises(ValueError, match="pitch"):
        attitude_from_tilt(0.0, float("nan"), 0.0)


def test_unit_quaternion_check():
    assert frames.is_unit_quaternion(np.array([1.0, 0.0, 0.0, 0.0]))
    assert not frames.is_unit_quaternion(np.array([1.01, 0.0, 0.0, 0.0]))
    assert not frames.is_unit_quaternion(np.array([np.nan, 0.0, 0.0, 1.0]))
    assert not frames.is_unit_quaternion(np.array([1.0, 0.0, 0.0]))


def test_thrust_map_from_config_hovers_at_gravity():
    cfg = load_offboard_config(CONFIG)
    tm = ThrustMap.from_vehicle(cfg.vehicles.chaser)
    assert tm.hover_accel == pytest.approx(cfg.world.gravity, rel=0.05)
    assert tm.to_normalised(cfg.vehicles.chaser.hover_thrust * cfg.vehicles.chaser.max_thrust_per_mass) == (
        pytest.approx(cfg.vehicles.chaser.hover_thrust)
    )


def test_thrust_map_both_ways():
    tm = ThrustMap(max_thrust_per_mass=20.0, hover_thrust=0.49)
    assert tm.to_normalised(5.0) == pytest.approx(0.25)
    assert tm.to_accel(0.25) == pytest.approx(5.0)
    for n in np.linspace(0.0, 1.0, 11):
        assert tm.to_normalised(tm.to_accel(n)) == pytest.approx(n)


def test_thrust_map_clips_to_unit_range():
    tm = ThrustMap(max_thrust_per_mass=20.0, hover_thrust=0.49)
    assert tm.to_normalised(-3.0) == 0.0
    assert tm.to_normalised(45.0) == 1.0
    assert tm.to_accel(1.7) == 20.0
    assert tm.to_accel(-0.2) == 0.0


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_thrust_map_rejects_non_finite(bad):
    tm = ThrustMap(max_thrust_per_mass=20.0, hover_thrust=0.49)
    with pytest.raises(ValueError):
        tm.to_normalised(bad)
    with pytest.raises(ValueError):
        tm.to_accel(bad)


def test_thrust_map_rejects_bad_parameters():
    with pytest.raises(ValueError):
        ThrustMap(max_thrust_per_mass=0.0, hover_thrust=0.5)
    with pytest.raises(ValueError):
        ThrustMap(max_thrust_per_mass=19.62, hover_thrust=float("nan"))


def test_single_quaternion_fast_paths_are_bit_identical_to_the_numpy_forms():
    # the wire conversions of one quaternion run on Python floats; they must equal the broadcasting forms exactly
    from offboard.link import frames as F

    rng = np.random.default_rng(5)
    for _ in range(2000):
        q = rng.normal(size=4) * rng.choice([1.0, 1e-3, 10.0], 4)
        if rng.random() < 0.2:
            q[rng.integers(4)] = 0.0
        slow = F.quat_canonical(F.quat_multiply(F.quat_multiply(F.Q_NED_ENU, q), F.Q_FLU_FRD))
        assert F.quat_enu_flu_to_ned_frd(q).tobytes() == slow.tobytes()
        slow = F.quat_canonical(F.quat_multiply(F.quat_multiply(F.quat_conjugate(F.Q_NED_ENU), q),
                                                F.quat_conjugate(F.Q_FLU_FRD)))
        assert F.quat_ned_frd_to_enu_flu(q).tobytes() == slow.tobytes()
        r, p, y = rng.uniform(-3.0, 3.0, 3)
        cr, sr, cp, sp = math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2)
        cy, sy = math.cos(y / 2), math.sin(y / 2)
        slow = F.quat_canonical(np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                                          cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]))
        assert F.quat_from_euler_zyx(r, p, y).tobytes() == slow.tobytes()


def test_per_sample_rotations_are_bit_identical_to_scipy_rotation():
    # attitude_from_tilt / thrust_accel_world / tilt_from_attitude call scipy's kernels without Rotation's dispatch
    from scipy.spatial.transform import Rotation

    from offboard.link import frames as F

    rng = np.random.default_rng(7)
    for _ in range(2000):
        r, p, y = rng.uniform(-3.2, 3.2, 3) * rng.choice([1.0, 1e-3, 0.0], 3)
        assert F.attitude_from_tilt(r, p, y).tobytes() == F._wxyz(Rotation.from_euler("XYZ", [r, p, y])).tobytes()
        q = rng.normal(size=4)
        q = q / np.linalg.norm(q)
        d = F._rotation(q).apply(F._E3)
        assert F.thrust_accel_world(q, 9.5).tobytes() == (d * 9.5).tobytes()
        assert F.tilt_from_attitude(q) == (math.atan2(-d[1], d[2]), math.atan2(d[0], math.hypot(d[1], d[2])))


def test_single_rotations_equal_scipys_rotation_bit_for_bit():
    """The one-quaternion paths (each telemetry sample, setpoint and detection) skip Rotation's dispatch; the
    numbers must stay what Rotation gives, to the bit."""
    from scipy.spatial.transform import Rotation

    from offboard.link.frames import quat_rotate, thrust_accel_world

    rng = np.random.default_rng(3)
    for _ in range(500):
        q = rng.standard_normal(4)
        v = 10.0 * rng.standard_normal(3)
        ref = Rotation.from_quat(q[[1, 2, 3, 0]])
        assert quat_rotate(q, v).tobytes() == ref.apply(v).tobytes()
        assert thrust_accel_world(q, 9.0).tobytes() == (ref.apply(np.array([0.0, 0.0, 1.0])) * 9.0).tobytes()
    vs = rng.standard_normal((5, 3))
    q = rng.standard_normal(4)
    assert quat_rotate(q, vs).tobytes() == Rotation.from_quat(q[[1, 2, 3, 0]]).apply(vs).tobytes()
