"""dock-campaign as a user runs it: a subprocess on a one-seed campaign writes the CSV, the table beside the
paper, the summary and the figures (PNG)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]


def test_dock_campaign_writes_csv_table_summary_and_figures(tmp_path):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run(
        [sys.executable, "-m", "experiments.cli.campaign", str(REPO / "configs" / "campaigns" / "cone_sweep.toml"),
         "--out", str(out), "--trials", "1", "--workers", "2", "--quiet"],
        capture_output=True, text=True, timeout=240, env=env, cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| cone 10 deg | 1/1 |" in proc.stdout and "real-time factor" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert [s["label"] for s in summary] == [f"cone {a} deg" for a in (10, 20, 30, 40, 50, 60)]
    assert len((out / "trials.csv").read_text().splitlines()) == 1 + 6
    assert (out / "table.md").read_text().startswith("| case | docked |")
    pngs = sorted(p.relative_to(out / "figures").as_posix() for p in (out / "figures").rglob("*.png"))
    assert "cone_sweep.png" in pngs and "00-cone-10-deg/fig3_panels.png" in pngs
    assert all((out / "figures" / p).stat().st_size > 10_000 for p in pngs)


def test_dock_campaign_refuses_a_bad_campaign_file_with_exit_code_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[campaign]\nname = "x"\n')
    proc = subprocess.run([sys.executable, "-m", "experiments.cli.campaign", str(bad)], capture_output=True,
                          text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 2
    assert "campaign error" in proc.stderr and "bad.toml" in proc.stderr
