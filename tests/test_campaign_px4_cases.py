"""Campaign cases on real PX4 without running PX4: the case's overrides reach the PX4 processes as a config file
that extends the campaign's (and loads to the same config), PX4 cases are split out to run one at a time, a case
that mixes flight-controller kinds is refused at load naming the key, and the metrics of a PX4 run read the
manoeuvre's start from the companion's mission-start event (its modes are on PX4's ports, not in the truth log)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dockconfig.overlay import toml_value, write_overlay_config
from experiments.campaign import CampaignError, TrialSpec, load_campaign, split_px4
from experiments.metrics import hold_before, mission_start_on_simulation_time
from experiments.run_folder import OffboardLog, RunFolder, TimedText
from offboard.app.run_log import MISSION_START_EVENT
from offboard.config import load_offboard_config
from sitl.config import load_sitl_config

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "paper.toml"
PX4 = {"vehicles": {"chaser": {"autopilot": "px4"}, "target": {"autopilot": "px4", "dynamics": "rigid"}}}


def test_an_overlay_config_loads_to_the_same_config_as_the_overrides(tmp_path):
    overrides = {"wind": {"sigma": 0.5}, "docking": {"capture_dwell_s": 0.5}, **PX4,
                 "scenario": {"target_velocity": [0.1, -0.2, 0.0], "target_motion": "constant_velocity"}}
    path = write_overlay_config(tmp_path / "c.toml", PAPER, overrides)
    assert load_offboard_config(path) == load_offboard_config(PAPER, overrides)
    a, b = load_sitl_config(path), load_sitl_config(PAPER, overrides)
    assert a.model_copy(update={"source_path": None}) == b.model_copy(update={"source_path": None})


def test_a_value_toml_cannot_hold_is_an_error_naming_its_key():
    with pytest.raises(ValueError, match="wind.sigma"):
        toml_value({"wind": {"sigma": float("nan")}})
    with pytest.raises(ValueError, match="scenario.x"):
        toml_value({"scenario": {"x": object()}})


def _campaign(tmp_path: Path, cases: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(f'[campaign]\nname = "t"\nconfig = "{PAPER}"\ntrials = 2\nfirst_seed = 1\n{cases}')
    return path


def test_px4_cases_are_split_out_and_mixed_flight_controllers_are_refused(tmp_path):
    ok = _campaign(tmp_path, '[[campaign.cases]]\nlabel = "e"\n[[campaign.cases]]\nlabel = "p"\noverrides = '
                             '{ vehicles = { chaser = { autopilot = "px4" }, target = { autopilot = "px4", dynamics = "rigid" } } }\n')
    camp = load_campaign(ok)
    specs = [TrialSpec(i, c.label, str(camp.config_path), c.overrides, 1, None) for i, c in enumerate(camp.spec.cases)]
    lockstep, px4 = split_px4(specs)
    assert [s.case_label for s in lockstep] == ["e"] and [s.case_label for s in px4] == ["p"]
    mixed = _campaign(tmp_path, '[[campaign.cases]]\nlabel = "m"\noverrides = '
                                '{ vehicles = { chaser = { autopilot = "px4" } } }\n')
    with pytest.raises(CampaignError, match=r"cases.0 \(m\): vehicles.\*.autopilot"):
        load_campaign(mixed)


def test_the_mission_start_event_is_moved_to_simulation_time_by_the_chasers_boot_offset():
    cfg = load_offboard_config(PAPER, PX4)
    events = (TimedText(13.0, "offboard", "something else"), TimedText(25.944, "offboard", MISSION_START_EVENT))
    run = RunFolder(Path("."), None, OffboardLog((), events, None), PAPER, PX4, 1)
    assert mission_start_on_simulation_time(run, cfg.vehicles.chaser.boot_offset_s) == pytest.approx(
        25.944 - cfg.vehicles.chaser.boot_offset_s)
    assert mission_start_on_simulation_time(RunFolder(Path("."), None, None, PAPER, {}, 1), 12.0) is None


def test_hold_before_capture_is_the_last_unbroken_stay_within_eps_p():
    t = np.arange(0.0, 3.0, 0.02)
    dp = np.zeros((len(t), 3))
    dp[:, 2] = np.where(t < 1.0, 0.5, 0.1)       # inside from t = 1.0 ...
    dp[(t > 1.5) & (t < 1.6), 2] = 0.3           # ... out again briefly: the stay that counts starts at 1.6
    assert hold_before(t, dp, 2.5, 0.21) == pytest.approx(2.5 - 1.6, abs=0.021)
    assert hold_before(t, dp, 0.5, 0.21) == 0.0  # outside at the capture: no hold
