from pathlib import Path

import pytest

from offboard.config import ConfigError, load_offboard_config
from sitl.config import load_sitl_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_paper_config_loads_with_table_one_values():
    cfg = load_offboard_config(CONFIGS / "paper.toml")
    assert cfg.scenario.chaser_start == [-2.5, 0.0, 1.5]
    assert cfg.planner.horizon == 25 and cfg.planner.dt == 0.1
    assert cfg.world.obstacles[0].radius == 0.4


def test_unknown_key_is_an_error_naming_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{CONFIGS / "paper.toml"}"\n[planner]\nhorizonn = 3\n')
    with pytest.raises(ConfigError) as exc:
        load_offboard_config(bad)
    assert "planner.horizonn" in str(exc.value) and "bad.toml" in str(exc.value)


def test_wrong_type_and_range_name_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{CONFIGS / "paper.toml"}"\n[planner]\nhorizon = "x"\ndt = -1.0\n')
    with pytest.raises(ConfigError) as exc:
        load_offboard_config(bad)
    assert "planner.horizon" in str(exc.value) and "planner.dt" in str(exc.value)


def test_extends_overrides_only_what_differs(tmp_path):
    child = tmp_path / "cv.toml"
    child.write_text(f'extends = "{CONFIGS / "paper.toml"}"\n[scenario]\ntarget_motion = "constant_velocity"\n')
    cfg = load_offboard_config(child)
    assert cfg.scenario.target_motion == "constant_velocity"
    assert cfg.scenario.target_start == [1.0, 0.0, 1.0]


def test_broken_toml_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text("[planner\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_offboard_config(bad)


def test_real_px4_config_loads_and_names_a_serial_link():
    cfg = load_offboard_config(CONFIGS / "real_px4.toml")
    assert cfg.link.connection.startswith("serial:")
    assert abs(cfg.vehicles.chaser.hover_thrust * cfg.vehicles.chaser.max_thrust_per_mass - cfg.world.gravity) < 0.05


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_config_loads_on_both_sides(path):
    assert load_offboard_config(path).name
    assert load_sitl_config(path).name
