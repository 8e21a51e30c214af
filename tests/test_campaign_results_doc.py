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
