"""PX4 as a flight controller, without running PX4: the [sitl.px4] table, the generated airframe, the clear error
for a missing build, and the world a px4 vehicle boots in (on the ground, motors off)."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dockconfig.hull import rotor_positions as hull_rotor_positions
from sitl.config import Px4NoiseConfig, SitlConfigError, load_sitl_config
from sitl.flight.px4.airframe import airframe_params, airframe_text, tuning_for
from sitl.flight.px4.hil_sensors import SensorNoise
from sitl.flight.px4.process import Px4NotFoundError, check_build, resolve_build_dir
from sitl.flight.px4.vehicle import vehicle_model
from sitl.physics.model import ROTOR_YAW_SIGN, vehicle_collision_shapes
from sitl.physics.world import World

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "paper.toml"


def _load(tmp_path: Path, body: str):
    f = tmp_path / "c.toml"
    f.write_text(f'extends = "{PAPER}"\n{body}\n')
    return load_sitl_config(f)


@pytest.mark.parametrize("body, key", [
    ("[sitl.px4]\ngps_rate_hz = 0", "sitl.px4.gps_rate_hz"),
    ("[sitl.px4]\nstartup_timeout_s = -1", "sitl.px4.startup_timeout_s"),
    ("[sitl.px4]\nparams = { bad_name = 1.0 }", "sitl.px4.params"),
    ("[sitl.px4]\nutc_epoch = 2026-01-01T00:00:00", "sitl.px4.utc_epoch"),
    ("[sitl.px4]\nno_such_key = 1", "sitl.px4.no_such_key"),
    ("[sitl.px4.noise]\naccel_std = -0.1", "sitl.px4.noise.accel_std"),
    ("[sitl.px4]\ninstance_base = 9", "sitl.px4.instance_base"),
    ('[vehicles.target]\nautopilot = "px4"', "vehicles.target.dynamics"),   # a kinematic body cannot be flown
    ('[vehicles.chaser]\nautopilot = "ardupilot"', "vehicles.chaser.autopilot"),
])
def test_px4_config_errors_name_the_key(tmp_path, body, key):
    with pytest.raises(SitlConfigError) as err:
        _load(tmp_path, body)
    assert f": {key}:" in str(err.value)


def test_px4_config_accepts_its_table(tmp_path):
    cfg = _load(tmp_path, '[sitl.px4]\nparams = { MPC_XY_VEL_MAX = 4.0 }\nutc_epoch = 2025-06-01T12:00:00Z\n'
                          'build_dir = "/opt/px4"\n[vehicles.target]\nautopilot = "px4"\ndynamics = "rigid"')
    assert cfg.sitl.px4.params == {"MPC_XY_VEL_MAX": 4.0}
    assert cfg.sitl.px4.utc_epoch_us == 1748779200 * 1_000_000
    assert cfg.vehicle("target").autopilot == "px4"


def test_sensor_noise_defaults_are_the_config_defaults():
    assert dataclasses.asdict(SensorNoise()) == Px4NoiseConfig().model_dump()


def test_airframe_rotors_match_the_hull_and_the_yaw_signs():
    cfg = load_sitl_config(PAPER)
    vm = vehicle_model(cfg, "chaser")
    p = airframe_params(vm)
    flu = hull_rotor_positions(cfg.airframe, cfg.vehicle("chaser").arm_length_m)
    assert p["CA_ROTOR_COUNT"] == 4
    ytpt = cfg.sitl.airframe.yaw_torque_per_thrust
    for i, (x, y, z) in enumerate(flu):   # body FLU -> PX4's FRD
        assert p[f"CA_ROTOR{i}_PX"] == pytest.approx(x, abs=1e-6)
        assert p[f"CA_ROTOR{i}_PY"] == pytest.approx(-y, abs=1e-6)
        assert p[f"CA_ROTOR{i}_PZ"] == pytest.approx(-z, abs=1e-6)
        # KM > 0 for a CCW rotor (PX4 control_allocator); ROTOR_YAW_SIGN is the reaction torque about +z FLU,
        # -1 for a CCW prop (it yaws the body clockwise seen from above)
        assert p[f"CA_ROTOR{i}_KM"] == pytest.approx(-ROTOR_YAW_SIGN[i] * ytpt)
        assert (p[f"CA_ROTOR{i}_KM"] > 0) == (ROTOR_YAW_SIGN[i] < 0)
    assert [p[f"CA_ROTOR{i}_KM"] > 0 for i in range(4)] == [True, True, False, False]   # PX4 quad X: 1, 2 CCW
    assert p["MPC_THR_HOVER"] == pytest.approx(cfg.world.gravity / cfg.vehicle("chaser").max_thrust_per_mass)
    assert "PX4_SIM_SPEED_FACTOR" not in airframe_text(vm)


def test_checked_in_reference_airframe_is_current():
    cfg = load_sitl_config(PAPER)
    ref = REPO / "sitl" / "flight" / "px4" / "airframes" / "22100_dronedock_quad"
    assert ref.read_text() == airframe_text(vehicle_model(cfg, "chaser"), tuning_for(cfg))


def test_px4_angle_gains_are_the_emulated_attitude_loops():
    # one tuning for both flight controllers: PX4's MC_ROLL_P / MC_PITCH_P / MC_YAW_P from [sitl.attitude] angle_p
    cfg = load_sitl_config(PAPER, {"sitl": {"attitude": {"angle_p": [9.0, 8.0, 3.0]}}})
    params = airframe_params(vehicle_model(cfg, "chaser"), tuning_for(cfg))
    assert (params["MC_ROLL_P"], params["MC_PITCH_P"], params["MC_YAW_P"]) == (9.0, 8.0, 3.0)


def test_missing_px4_build_says_where_to_get_one(tmp_path, monkeypatch):
    with pytest.raises(Px4NotFoundError) as err:
        check_build(tmp_path / "nowhere")
    text = str(err.value)
    for fragment in (str(tmp_path / "nowhere"), "scripts/setup.sh", "px4-sitl-x86_64.tar.xz", "--px4-dir",
                     "DRONEDOCK_PX4_DIR", "build/px4_sitl_default"):
        assert fragment in text
    monkeypatch.setenv("DRONEDOCK_PX4_DIR", str(tmp_path / "env-build"))
    with pytest.raises(Px4NotFoundError, match="env-build"):
        resolve_build_dir(None)
    fake = tmp_path / "fake"
    (fake / "bin").mkdir(parents=True)
    (fake / "etc" / "init.d-posix").mkdir(parents=True)
    (fake / "bin" / "px4").write_text("")
    (fake / "etc" / "init.d-posix" / "rcS").write_text("")
    assert resolve_build_dir(str(fake)) == fake      # the configured path wins over the environment


def test_dock_sitl_with_a_missing_px4_exits_with_the_clear_error(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DRONEDOCK_PX4_DIR"}
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "--autopilot", "px4", "--px4-dir", str(tmp_path / "none"),
                        "--run-dir", str(tmp_path / "run")], cwd=REPO, env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert "no PX4 SITL build at" in r.stderr and "scripts/setup.sh" in r.stderr
    assert "READY" not in r.stdout


def test_a_px4_vehicle_boots_on_the_ground_motors_off(tmp_path):
    cfg = _load(tmp_path, '[vehicles.chaser]\nautopilot = "px4"')
    world = World(cfg, 1)        # no flight controller attached: nothing drives the rotors
    chaser = world.bodies["chaser"]
    bottom = max(s.size[-1] - s.pos[2] for s in vehicle_collision_shapes(cfg, "chaser"))
    assert chaser.p[:2] == pytest.approx(cfg.scenario.chaser_start[:2])
    assert chaser.p[2] == pytest.approx(bottom + 0.001)
    assert np.all(world.physics.ctrl[0:4] == 0.0)
    world.step(500)              # it rests there: no fall through the ground, no lift, no "landed" event
    assert world.bodies["chaser"].p[2] == pytest.approx(bottom, abs=0.003)
    assert not [e for e in world.pop_events() if e.kind.value == "landed"]
    # the emulated target still boots airborne at its start
    assert world.bodies["target"].p == pytest.approx(cfg.scenario.target_start, abs=0.05)   # (drifts in wind)
