from pathlib import Path

import pytest

from sitl.config import SitlConfigError, load_sitl_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER = CONFIGS / "paper.toml"


def test_paper_config_loads_with_table_one_wind_and_physics_rate():
    cfg = load_sitl_config(PAPER)
    assert cfg.wind.sigma == 0.1 and cfg.wind.max_speed == 2.5
    assert cfg.sitl.physics_dt == 0.001
    assert cfg.world.obstacles[0].center == [-1.0, 0.0, 1.25]
    assert cfg.docking.eps_p == 0.21 and cfg.docking.eps_v == 0.15


def test_offboard_only_tables_are_accepted_opaquely():
    cfg = load_sitl_config(PAPER)
    assert cfg.planner["horizon"] == 25
    assert "connection" in cfg.link


def test_unknown_sitl_key_is_an_error_naming_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{PAPER}"\n[sitl]\nphysics_dtt = 0.001\n')
    with pytest.raises(SitlConfigError) as exc:
        load_sitl_config(bad)
    assert "sitl.physics_dtt" in str(exc.value) and "bad.toml" in str(exc.value)


def test_unknown_top_level_table_is_an_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{PAPER}"\n[sitll]\nx = 1\n')
    with pytest.raises(SitlConfigError, match="sitll"):
        load_sitl_config(bad)


@pytest.mark.parametrize(
    "table, body, key",
    [
        ("wind", "sigma = -0.1", "wind.sigma"),
        ("sitl", "physics_dt = 0.01", "sitl.physics_dt"),
        ("sitl.attitude", "angle_p = [1.0, 2.0]", "sitl.attitude.angle_p"),
        ("sitl.airframe", "motor_tau_s = \"fast\"", "sitl.airframe.motor_tau_s"),
        ("vehicles.chaser", "mass_kg = 0.0", "vehicles.chaser.mass_kg"),
        ("docking", "eps_p = nan", "docking.eps_p"),
    ],
)
def test_bad_values_are_errors_naming_the_key(tmp_path, table, body, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{PAPER}"\n[{table}]\n{body}\n')
    with pytest.raises(SitlConfigError) as exc:
        load_sitl_config(bad)
    assert f"bad.toml: {key}:" in str(exc.value)


def test_hover_thrust_inconsistent_with_gravity_is_an_error():
    with pytest.raises(SitlConfigError, match="vehicles.chaser.hover_thrust"):
        load_sitl_config(PAPER, {"vehicles": {"chaser": {"hover_thrust": 0.7}}})


def test_extends_and_overrides_change_only_what_they_name(tmp_path):
    child = tmp_path / "child.toml"
    child.write_text(f'extends = "{PAPER}"\n[wind]\nsigma = 0.5\n')
    cfg = load_sitl_config(child, {"sitl": {"truth_log_rate_hz": 50.0}})
    assert cfg.wind.sigma == 0.5 and cfg.wind.max_speed == 2.5
    assert cfg.sitl.truth_log_rate_hz == 50.0 and cfg.sitl.physics_dt == 0.001


def test_start_below_the_airframe_is_an_error_naming_the_key():
    with pytest.raises(SitlConfigError, match="scenario.target_start"):
        load_sitl_config(PAPER, {"scenario": {"target_start": [1.0, 0.0, 0.0]}})
