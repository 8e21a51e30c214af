"""dock-results: docs/results.md is computed from campaign outputs (here a real one-seed scenarios campaign)."""

from __future__ import annotations

import csv
from pathlib import Path

from experiments.campaign import load_campaign, run_campaign
from experiments.results_doc import COMMANDS, check_goals, load_results, write_results, CAMPAIGNS

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_results_doc_is_generated_from_the_campaign_outputs(tmp_path):
    runs = tmp_path / "runs"
    camp = load_campaign(CONFIGS / "campaigns" / "scenarios.toml")
    rows, _, _ = run_campaign(camp, runs / "scenarios", workers=1, trials=1, progress=False, figures=False)
    out = tmp_path / "docs" / "results.md"
    text = write_results(runs, out)
    assert out.read_text() == text
    for cmd in COMMANDS:
        assert cmd in text
    # the static row carries the trial's own numbers, formatted as the table formats them
    static = next(r for r in rows if r["case"] == "static target")
    assert f"| static target | 1/1 | {static['dock_time_s']:.2f} / {static['dock_time_s']:.2f} | 6.00 |" in text
    # campaigns without outputs are named with the command that makes them, not silently left out
    assert "Not run: `.venv/bin/dock-campaign configs/campaigns/wind_table.toml --out runs/wind_table`" in text
    assert "E hover-dev" in text and "sum ||u||^2 dt" in text


def test_goal_checks_follow_the_trials(tmp_path):
    runs = tmp_path / "runs"
    camp = load_campaign(CONFIGS / "campaigns" / "scenarios.toml")
    run_campaign(camp, runs / "scenarios", workers=1, trials=1, progress=False, figures=False)
    entry = next(e for e in CAMPAIGNS if e.key == "scenarios")
    res = load_results(runs, entry)
    goals = {g.goal: g for g in check_goals({"scenarios": res}, None)}
    static = goals["static target: dock time <= 6.5 s (every trial)"]
    assert static.met
    # rewrite the static trial as a slow one: the same check must now report the miss and by how much
    path = runs / "scenarios" / "trials.csv"
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    rows[0]["dock_time_s"] = "7.25"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    goals = {g.goal: g for g in check_goals({"scenarios": load_results(runs, entry)}, None)}
    slow = goals["static target: dock time <= 6.5 s (every trial)"]
    assert not slow.met and slow.note == "over by 0.75 s"


def _row(seed: int, docked: bool, cone: float = 0.0, collisions: int = 0) -> dict:
    return {"seed": seed, "docked": docked, "outcome": "docked" if docked else "timeout", "collisions": collisions,
            "peak_cone_violation_deg": cone, "dock_time_s": 5.0 if docked else None}


def test_mismatch_goal_pools_the_new_planner_cases_and_fails_on_one_cone_crossing():
    from experiments.results_doc import CampaignResults, CaseRows

    entry = next(e for e in CAMPAIGNS if e.key == "mismatch")

    def results(cone_of_last: float) -> dict:
        old = CaseRows("mass +20 %", {}, tuple(_row(s, s != 1, cone=30.0) for s in range(1, 11)))
        new = CaseRows("mass +20 %, new planner", {},
                       tuple(_row(s, True, cone=cone_of_last if s == 10 else 0.0) for s in range(1, 11)))
        return {"mismatch": CampaignResults(entry, (old, new), "now")}

    goals = {g.goal: g for g in check_goals(results(1.5), None)}
    new_goal = goals["mismatch, new planner: >= 95 % docked, 0 collisions, peak cone violation <= 2 deg"]
    old_goal = goals["mismatch, old planner: >= 95 % docked, 0 collisions, peak cone violation <= 2 deg"]
    assert new_goal.met and new_goal.measured == "10/10 docked, 0 collisions, max 1.50 deg"
    assert not old_goal.met and old_goal.measured.startswith("9/10 docked")
    goals = {g.goal: g for g in check_goals(results(2.5), None)}
    assert not goals["mismatch, new planner: >= 95 % docked, 0 collisions, peak cone violation <= 2 deg"].met


def _previous_document(path, px4_title: str, extra_goal_rows: str = ""):
    """A results document of commit abc1234 with one PX4 goal row (and ``extra_goal_rows``) and a PX4 section."""
    path.write_text(
        "# Results\n\nCode: commit `abc1234`. 10 seeded trials\n\n## Goals\n\n"
        "| goal (from the issues) | measured | met | note |\n|---|---|---|---|\n"
        "| static target on PX4: 10/10 docked | 10/10 docked | yes |  |\n" + extra_goal_rows + "\n"
        f"## {px4_title}\n\n`configs/campaigns/px4.toml`, outputs of then.\n\n| case | docked |\n|---|---|\n"
        "| static target, PX4 | 10/10 |\n\n## Deviations from the paper's settings\n\nold text\n")
    return path


def test_a_campaign_not_rerun_carries_its_section_and_goal_rows_from_the_previous_document(tmp_path):
    from experiments.results_doc import Carried, render

    px4 = next(e for e in CAMPAIGNS if e.key == "px4")
    previous = _previous_document(tmp_path / "results.md", px4.title,
                                  "| static target: 10/10 docked | 10/10 docked | yes |  |\n")
    carried = Carried.parse(previous)
    assert carried.commit == "abc1234"
    text = render({}, None, [], "def5678", carried)
    section = text.split(f"## {px4.title}\n", 1)[1].split("\n## ", 1)[0]
    assert "Carried from the document of commit `abc1234`: not rerun for this commit" in section
    assert "| static target, PX4 | 10/10 |" in section
    goals = text.split("## Goals\n", 1)[1].split("\n## ", 1)[0]
    assert "| static target on PX4: 10/10 docked | 10/10 docked | yes | carried from commit `abc1234`" in goals
    # a campaign the previous document has no section for is still named with the command that makes it
    assert "Not run: `.venv/bin/dock-campaign configs/campaigns/px4_held.toml --out runs/px4_held`" in text
    # the document's own text (deviations) is this code's, never the previous one's
    assert "old text" not in text
    # without a previous document nothing is carried
    assert "Carried from" not in render({}, None, [], "def5678")


def test_carrying_a_carried_campaign_again_keeps_the_commit_its_numbers_came_from(tmp_path):
    from experiments.results_doc import Carried, render

    px4 = next(e for e in CAMPAIGNS if e.key == "px4")
    first = _previous_document(tmp_path / "first.md", px4.title)
    second = tmp_path / "second.md"
    second.write_text(render({}, None, [], "def5678", Carried.parse(first)))
    third = render({}, None, [], "0a0a0a0", Carried.parse(second))
    section = third.split(f"## {px4.title}\n", 1)[1].split("\n## ", 1)[0]
    assert "Carried from the document of commit `abc1234`" in section and "def5678" not in section
    goals = third.split("## Goals\n", 1)[1].split("\n## ", 1)[0]
    assert "carried from commit `abc1234`: campaign not rerun" in goals and "def5678" not in goals
