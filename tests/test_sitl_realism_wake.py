"""Issue 14, rotor wake and proximity: momentum theory, the jet's decay, the calibrated thrust loss, ground effect,
and the wash acting on a target below the chaser (rigid and kinematic)."""

import math
from pathlib import Path

import numpy as np
import pytest

from sitl.config import SitlConfigError, load_sitl_config
from sitl.flight.factory import world_with_controllers
from sitl.physics.wake import (RotorGeometry, ground_effect_ratio, induced_velocity, jet_velocity,
                               thrust_loss_fraction, wash_at_points)

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"
T_HOVER = 1.2 * 9.81 / 4          # N per rotor of the 1.2 kg quad
R = 0.38 * 0.17                   # rotor radius, m


def test_induced_velocity_by_hand():
    # v_h = sqrt(2.943 / (2 * 1.225 * pi * 0.0646^2)) = sqrt(2.943 / 0.032118) = 9.572 m/s
    assert induced_velocity(T_HOVER, R, 1.225) == pytest.approx(9.572, abs=1e-3)
    assert induced_velocity(0.0, R, 1.225) == 0.0


def test_jet_velocity_contracts_to_twice_v_h_then_decays_as_one_over_z():
    vh = 9.572
    assert jet_velocity(vh, R, 0.0, 0.0, 5.8, 0.113) == 0.0                # nothing above the disc
    assert jet_velocity(vh, R, R, 0.0, 5.8, 0.113) == pytest.approx(vh * (1 + 1 / math.sqrt(2)))
    core = 5.8 * math.sqrt(2) * R                                          # 0.530 m
    u1 = jet_velocity(vh, R, 2 * core, 0.0, 5.8, 0.113)
    u2 = jet_velocity(vh, R, 4 * core, 0.0, 5.8, 0.113)
    assert u1 / u2 == pytest.approx(2.0, rel=0.01)                         # 1/z (the slipstream term ~ 2 v_h)
    b = R / math.sqrt(2) + 0.113 * 1.0                                     # Gaussian radius at 1 m
    assert (jet_velocity(vh, R, 1.0, b, 5.8, 0.113) / jet_velocity(vh, R, 1.0, 0.0, 5.8, 0.113)
            == pytest.approx(math.exp(-1.0)))


def test_thrust_loss_is_a_third_in_the_contracted_wake():
    vh = induced_velocity(T_HOVER, R, 1.225)
    assert thrust_loss_fraction(2 * vh, T_HOVER, R, 1.225, 1 / 6) == pytest.approx(1 / 3)


def test_stacked_pair_loss_against_separation():
    cfg = load_sitl_config(PAPER)
    geom = RotorGeometry.from_config(cfg, "chaser")
    vh = induced_velocity(T_HOVER, R, 1.225)

    def loss(dz):
        rotor = list(geom.rotors[0])
        speeds, _ = wash_at_points([[rotor[0], rotor[1], 2.0 - dz]], [0.0, 0.0, 2.0 - rotor[2]], [1, 0, 0, 0],
                                   [T_HOVER] * 4, geom, 1.225, 5.8, 0.113)
        return thrust_loss_fraction(speeds[0], T_HOVER, R, 1.225, 1 / 6)
    close = [loss(dz) for dz in (0.13, 0.2, 0.3, 0.5)]
    assert all(0.30 < x < 0.34 for x in close)                     # "up to about a third at close separation"
    assert loss(1.0) < 0.2 and loss(3.0) < 0.1 and loss(1.0) > loss(2.0) > loss(3.0)
    # beside the chaser (1 m to the side) there is no wash
    speeds, _ = wash_at_points([[1.0, 0.0, 1.7]], [0.0, 0.0, 2.0], [1, 0, 0, 0], [T_HOVER] * 4, geom, 1.225, 5.8,
                               0.113)
    assert speeds[0] < 1e-3 * vh


def test_ground_effect_cheeseman_bennett_by_hand():
    assert ground_effect_ratio(R, R, 1.3) == pytest.approx(1 / (1 - 1 / 16))     # z = R: 1.0667
    assert ground_effect_ratio(2 * R, R, 1.3) == pytest.approx(1 / (1 - 1 / 64))
    assert ground_effect_ratio(0.3 * R, R, 1.3) == 1.3                            # capped
    assert ground_effect_ratio(10.0, R, 1.3) == pytest.approx(1.0, abs=1e-4)


def test_wake_config_errors_name_the_key():
    with pytest.raises(SitlConfigError, match=r"sitl\.wake\.thrust_loss_gain"):
        load_sitl_config(PAPER, {"sitl": {"wake": {"thrust_loss_gain": -0.1}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.ground_effect\.max_ratio"):
        load_sitl_config(PAPER, {"sitl": {"ground_effect": {"max_ratio": 0.5}}})
    with pytest.raises(SitlConfigError, match=r"sitl\.wake\.enable"):
        load_sitl_config(PAPER, {"sitl": {"wake": {"enable": True}}})


def _stacked(wake: bool, target: str = "rigid"):
    over = {"vehicles": {"target": {"dynamics": target}}, "wind": {"sigma": 0.0},
            # the chaser 0.3 m above the target (centre to centre): the capture tolerance shrunk so no latch closes
            "scenario": {"chaser_start": [1.0, 0.0, 1.3], "target_disturbance_std": 0.0},
            "docking": {"eps_p": 0.1}, "sitl": {"wake": {"enabled": wake}}}
    cfg = load_sitl_config(PAPER, over)
    return world_with_controllers(cfg, seed=1)


def test_chaser_above_pushes_a_rigid_target_down_and_its_flight_controller_recovers():
    zs = {}
    for wake in (False, True):
        world, _ = _stacked(wake)
        z = []
        for _ in range(100):
            world.step(100)
            z.append(world.truth("target").position[2])
        zs[wake] = np.array(z)
        assert not world.captured and world.collisions == []
    assert np.abs(zs[False] - 1.0).max() < 0.005                   # no wash: holds
    sag = 1.0 - zs[True].min()
    assert sag > 0.1                                               # a third of its thrust gone: it drops
    assert zs[True][-1] > zs[True].min() + 0.05                    # and its hold climbs back
    world, _ = _stacked(True)
    world.step(10)
    wash = world.aero.last_wash["target"]
    assert wash is not None and min(wash.rotors) > 10.0            # the wash speed on its rotors, m/s
    assert world.aero.last_wash["chaser"] is None                  # the target's wash never reaches up


def test_chaser_above_pushes_a_kinematic_target_down():
    world, _ = _stacked(True, target="kinematic")
    world.step(500)
    assert world.truth("target").velocity[2] < -0.1


def test_no_wake_after_capture():
    world, _ = _stacked(True)
    world.step(5)
    world._capture.captured = True            # as if the latch had closed
    world.step(2)
    assert world.aero.last_wash == {"chaser": None, "target": None}
    assert world.rigid["target"].extra_force is None


def test_realistic_config_loads_on_both_sides_and_turns_everything_on():
    from offboard.config import load_offboard_config

    path = PAPER.parent / "realistic.toml"
    off = load_offboard_config(path)                      # sitl and wind stay opaque there
    assert off.wind["model"] == "dryden" and off.vehicles.target.dynamics == "rigid"
    cfg = load_sitl_config(path)
    assert cfg.wind.model == "dryden" and cfg.sitl.airframe.drag_model == "rotor"
    assert cfg.sitl.wake.enabled and cfg.sitl.ground_effect.enabled and cfg.sitl.sensors.latency_s == 0.02
    world, _ = world_with_controllers(cfg, seed=1)
    world.step(200)
    assert world.aero is not None and world.collisions == []


def _wash_reference(points, src_p, src_q, src_thrusts, geom, rho, core_diameters, spread):
    """wash_at_points composed from the public formulas (the inlined hot path must match it bit for bit)."""
    w, x, y, z = src_q
    rot = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
           (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
           (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    ax = (rot[0][2], rot[1][2], rot[2][2])
    sources = [([src_p[k] + rot[k][0] * c[0] + rot[k][1] * c[1] + rot[k][2] * c[2] for k in range(3)],
                induced_velocity(t, geom.radius, rho)) for c, t in zip(geom.rotors, src_thrusts)]
    out = []
    for pt in points:
        acc = 0.0
        for c, v_h in sources:
            dx, dy, dz = pt[0] - c[0], pt[1] - c[1], pt[2] - c[2]
            along = dx * ax[0] + dy * ax[1] + dz * ax[2]
            if -along <= 0.0:
                continue
            r2 = max(dx * dx + dy * dy + dz * dz - along * along, 0.0)
            u = jet_velocity(v_h, geom.radius, -along, math.sqrt(r2), core_diameters, spread)
            acc += u * u
        out.append(math.sqrt(acc))
    return out, (-ax[0], -ax[1], -ax[2])


def test_inlined_wash_is_bit_identical_to_the_formulas():
    geom = RotorGeometry.from_config(load_sitl_config(PAPER), "chaser")
    rng = np.random.default_rng(3)
    for _ in range(300):
        q = rng.normal(size=4)
        q = (q / np.linalg.norm(q)).tolist()
        src = [float(v) for v in rng.normal(0.0, 0.3, 3) + [0.0, 0.0, 2.0]]
        pts = (rng.normal(0.0, 0.4, (5, 3)) + [0.0, 0.0, 1.5]).tolist()
        thrusts = (rng.uniform(-0.5, 6.0, 4)).tolist()
        assert wash_at_points(pts, src, q, thrusts, geom, 1.225, 5.8, 0.113) == _wash_reference(
            pts, src, q, thrusts, geom, 1.225, 5.8, 0.113)
