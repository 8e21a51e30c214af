"""Plant and model apart (issue 13 item 3): a campaign case's ``sitl_overrides`` change the simulated vehicle and
never what the companion believes; the emulated attitude loop can be slowed on the plant side only."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from experiments.campaign import CampaignError, load_campaign, trial_specs
from experiments.lockstep import LockstepTrial
from sitl.config import AttitudeGains, load_sitl_config
from sitl.flight.emulated.attitude_controller import AttitudeController

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
PAPER = CONFIGS / "paper.toml"
HEAVY = {"vehicles": {"chaser": {"mass_kg": 1.44, "max_thrust_per_mass": 16.35, "hover_thrust": 0.6}}}


def _campaign(tmp_path: Path, case: str) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(f'[campaign]\nname = "c"\nconfig = "{PAPER}"\ntrials = 1\nfirst_seed = 1\n'
                    f'[[campaign.cases]]\nlabel = "plain"\n[[campaign.cases]]\n{case}\n')
    return path


def test_sitl_override_changes_the_plant_and_not_the_companions_config(tmp_path):
    trial = LockstepTrial(PAPER, 1, None, overrides={"wind": {"sigma": 0.3}}, sitl_overrides=HEAVY)
    try:
        plant = trial.sitl.world.bodies["chaser"]
        assert plant.mass == pytest.approx(1.44)
        assert plant.max_collective == pytest.approx(1.44 * 16.35)
        assert trial.cfg.vehicles.chaser.mass_kg == pytest.approx(1.2)        # the companion's belief
        assert trial.cfg.vehicles.chaser.hover_thrust == pytest.approx(0.5)
        assert trial.companion.thrust_map.to_normalised(9.81) == pytest.approx(0.5)
        assert trial.sitl.world.cfg.wind.sigma == pytest.approx(0.3)          # shared overrides reach both
        assert trial.cfg.wind["sigma"] == pytest.approx(0.3)
    finally:
        trial.close()


def test_campaign_case_carries_its_sitl_overrides_to_the_trial_and_the_run_folder(tmp_path):
    from experiments.run_folder import write_run_config

    case = ('label = "heavy"\nsitl_overrides = { vehicles = { chaser = { mass_kg = 1.44, '
            'max_thrust_per_mass = 16.35, hover_thrust = 0.6 } } }')
    camp = load_campaign(_campaign(tmp_path, case))
    plain, heavy = trial_specs(camp, tmp_path / "out")
    assert plain.sitl_overrides == {} and heavy.sitl_overrides == HEAVY and heavy.overrides == {}
    write_run_config(tmp_path / "run", PAPER, heavy.overrides, 1, sitl_overrides=heavy.sitl_overrides)
    assert json.loads((tmp_path / "run" / "run_config.json").read_text())["sitl_overrides"] == HEAVY


def test_bad_sitl_override_names_the_case_and_the_key(tmp_path):
    case = 'label = "typo"\nsitl_overrides = { sitl = { attitude = { time_scal = 2.0 } } }'
    with pytest.raises(CampaignError, match=r"cases\.1 \(typo\): sitl_overrides: .*time_scal"):
        load_campaign(_campaign(tmp_path, case))


def test_sitl_override_inconsistent_with_gravity_is_refused(tmp_path):
    case = 'label = "heavy only"\nsitl_overrides = { vehicles = { chaser = { hover_thrust = 0.7 } } }'
    with pytest.raises(CampaignError, match=r"cases\.1 \(heavy only\).*hover_thrust"):
        load_campaign(_campaign(tmp_path, case))


def test_shipped_mismatch_campaign_loads_with_plant_only_cases():
    camp = load_campaign(CONFIGS / "campaigns" / "mismatch.toml")
    assert camp.spec.trials == 10 and len(camp.spec.cases) == 16
    assert all(case.sitl_overrides for case in camp.spec.cases)
    old, new = camp.spec.cases[:8], camp.spec.cases[8:]
    assert not any(case.overrides for case in old)                        # the planner as configured ...
    assert [c.sitl_overrides for c in old] == [c.sitl_overrides for c in new]   # ... beside the new one
    assert all(c.overrides["planner"]["capture_hold_fraction"] > 0 for c in new)


def _pitch_rise_time(time_scale: float) -> float:
    """Time for a rigid body (one axis) flown by the attitude loop to reach 63 % of a 10 deg pitch step."""
    gains = AttitudeGains(time_scale=time_scale)
    inertia = (0.01, 0.01, 0.02)
    dt = 0.001
    ctl = AttitudeController(gains, inertia, dt)
    step = math.radians(10.0)
    q_sp = (math.cos(step / 2), 0.0, math.sin(step / 2), 0.0)
    theta = rate = 0.0
    for k in range(3000):
        tau = ctl.update((math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0), (0.0, rate, 0.0), q_sp)
        rate += tau[1] / inertia[1] * dt
        theta += rate * dt
        if theta >= 0.632 * step:
            return (k + 1) * dt
    return math.inf


def test_attitude_time_scale_slows_the_loop_by_its_factor():
    fast, slow = _pitch_rise_time(1.0), _pitch_rise_time(2.0)
    assert np.isfinite(slow)
    assert slow / fast == pytest.approx(2.0, rel=0.03)


def test_attitude_time_scale_below_one_is_refused():
    from sitl.config import SitlConfigError

    with pytest.raises(SitlConfigError, match=r"sitl\.attitude\.time_scale"):
        load_sitl_config(PAPER, {"sitl": {"attitude": {"time_scale": 0.5}}})


def test_companion_learns_the_heavier_plants_thrust_scale_online():
    over = {"estimator": {"hover_thrust_tau_s": 1.0}}
    trial = LockstepTrial(PAPER, 1, None, overrides=over, sitl_overrides=HEAVY)   # makes 1/1.2 of what is asked
    result = trial.run(duration_s=4.0)
    assert result.offboard_start_s is not None
    assert trial.companion.thrust_scale.scale == pytest.approx(1.0 / 1.2, rel=0.05)
    plain = LockstepTrial(PAPER, 1, None, sitl_overrides=HEAVY)
    plain.run(duration_s=1.0)
    assert plain.companion.thrust_scale is None                           # off unless configured
