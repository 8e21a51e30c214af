"""Figures are drawn from the run's data (not decoration): the plotted lines carry the truth series and limits."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure

from experiments.cli.plot import main as dock_plot
from experiments.figures import cone_sweep, draw_run_figures, fig3_panels, trajectory_3d, trial_series
from experiments.metrics import compute_metrics
from experiments.run_folder import load_run_folder
from test_metrics import CFG, attitude_command, straight_descent

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(tmp_path):
    run = straight_descent()
    run.modes = [(0.0, "chaser", "AUTO.LOITER"), (0.5, "chaser", "OFFBOARD")]
    run.commands = [(0.6 + 0.1 * k, "chaser", "set_attitude_target", attitude_command(0.05 * k, -0.02 * k, 9.0 + k)) for k in range(5)]
    run.capture_time_s = 2.6
    run.plans = [dict(t=0.6, phase="approach", status="Solved", fallback="NONE", iterations=2, solve_s=[0.002, 0.003],
                      replan_s=0.006, cone_slack=0.0, states_p=np.linspace([1.0, 0.0, 1.7], [1.0, 0.0, 1.2], 26))]
    return load_run_folder(run.write(tmp_path))


def _line(ax, label):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


def test_fig3_panels_plot_the_truth_series_from_offboard_entry_with_the_limits(tmp_path):
    run = _run(tmp_path)
    s = trial_series(run, CFG)
    fig = fig3_panels(s)
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_ylabel()]
    by_label = {ax.get_ylabel(): ax for ax in axes}
    assert set(by_label) == {"velocity (m/s)", "relative distance (m)", "tilt (deg)", "approach angle (deg)",
                             "thrust (m/s^2)", "obstacle clearance (m)"}
    dist = _line(by_label["relative distance (m)"], "|p_rel| interfaces")
    t, d = dist.get_data()
    assert t[0] == pytest.approx(0.0, abs=1e-9)  # time axis starts at OFFBOARD entry (0.5 s after boot)
    expected = np.linalg.norm(run.truth.dock_dp, axis=1)[run.truth.t >= 0.5 - 1e-9]
    np.testing.assert_allclose(d, expected)
    cone = _line(by_label["approach angle (deg)"], f"cone half-angle {CFG.docking.cone_half_angle_deg:g} deg")
    assert cone.get_ydata()[0] == CFG.docking.cone_half_angle_deg
    assert _line(by_label["obstacle clearance (m)"], f"clearance {CFG.planner.clearance:g} m").get_ydata()[0] == CFG.planner.clearance
    cmd = _line(by_label["thrust (m/s^2)"], "a_cmd")
    np.testing.assert_allclose(cmd.get_ydata(), 9.0 + np.arange(5), atol=1e-9)
    capture = _line(by_label["velocity (m/s)"], "capture")
    assert capture.get_xdata()[0] == pytest.approx(2.1)


def test_trajectory_3d_draws_both_paths_and_the_plans(tmp_path):
    run = _run(tmp_path)
    fig = trajectory_3d(trial_series(run, CFG))
    (ax,) = fig.axes
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert "chaser" in labels and "target" in labels and "plans" in labels
    x, y, z = _line(ax, "chaser").get_data_3d()
    np.testing.assert_allclose(z, run.truth.chaser.pos[:, 2])
    assert len(ax.collections) >= 2 + len(CFG.world.obstacles)  # obstacle sphere(s), cone, start markers


def test_cone_sweep_marks_docked_counts_and_means_over_docked_trials_only():
    fig = cone_sweep([(30.0, [5.0, 6.0, None]), (10.0, [7.0, math.nan]), (60.0, [None])], paper=[(10.0, 6.9), (30.0, 5.5)])
    (ax,) = fig.axes
    ours = _line(ax, "ours (mean of docked trials)")
    np.testing.assert_allclose(ours.get_xdata(), [10.0, 30.0])
    np.testing.assert_allclose(ours.get_ydata(), [7.0, 5.5])
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == ["0/1", "1/2", "2/3"]
    assert list(_line(ax, "paper").get_ydata()) == [6.9, 5.5]


def test_draw_run_figures_writes_png_files(tmp_path):
    paths = draw_run_figures(_run(tmp_path / "run"), CFG, tmp_path / "out")
    assert [p.name for p in paths] == ["fig3_panels.png", "trajectory_3d.png"]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000


def test_dock_plot_writes_figures_and_the_metrics_json_of_the_run(tmp_path, capsys):
    run = _run(tmp_path)
    assert dock_plot([str(tmp_path)]) == 0
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == ["fig3_panels.png", "trajectory_3d.png"]
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written == json.loads(json.dumps(compute_metrics(run, CFG).to_dict()))
    assert written["dock_time_s"] == pytest.approx(2.1)
    assert "docked in 2.10 s" in capsys.readouterr().out


def test_dock_plot_refuses_a_folder_without_truth(tmp_path, capsys):
    assert dock_plot([str(tmp_path)]) == 2
    assert "truth.npz" in capsys.readouterr().err
