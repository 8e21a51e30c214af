"""experiments/estimate_errors.py: the statistics it reports, and its reading of an emulated run's telemetry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from experiments.estimate_errors import error_stats, estimate_errors, main

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_error_stats_of_a_first_order_gauss_markov_and_of_white_noise():
    rng = np.random.default_rng(1)
    dt, tau, std, n = 0.01, 0.8, 0.02, 200_000
    a = math.exp(-dt / tau)
    x = np.zeros((n, 3))
    for k in range(1, n):
        x[k] = a * x[k - 1] + std * math.sqrt(1 - a * a) * rng.standard_normal(3)
    t = dt * np.arange(n)
    s = error_stats(t, x)
    assert s.std == pytest.approx(std, rel=0.1)
    assert s.tau_s == pytest.approx(tau, rel=0.1)
    assert s.white == pytest.approx(std * math.sqrt(dt / tau), rel=0.1)   # its step per sample / sqrt(2)
    assert s.dt_s == pytest.approx(dt)
    w = error_stats(t, 0.02 * rng.standard_normal((n, 3)))
    assert w.white == pytest.approx(0.02, rel=0.05) and w.tau_s <= dt


def test_error_stats_refuses_too_few_samples():
    with pytest.raises(ValueError, match="too few samples"):
        error_stats(np.arange(3.0), np.zeros((3, 3)))


def test_reads_an_emulated_run_and_sees_the_configured_white_noise(tmp_path, capsys):
    from experiments.lockstep import LockstepTrial

    over = {"sitl": {"position_noise_std": 0.02, "velocity_noise_std": 0.02}}
    LockstepTrial(CONFIGS / "paper.toml", 1, tmp_path, overrides=over).run(duration_s=6.0)
    rows = {r.vehicle: r for r in estimate_errors(tmp_path)}
    assert set(rows) == {"chaser", "target"}
    for r in rows.values():
        assert r.source == "tlog" and r.samples > 100
        # the paper's white noise per message (the latency-free paper profile: nothing else in the error)
        assert r.position.white == pytest.approx(0.02, rel=0.25) and r.position.tau_s < 0.05
        assert r.velocity.white == pytest.approx(0.02, rel=0.25)
    assert main([str(tmp_path)]) == 0
    assert "| chaser | tlog |" in capsys.readouterr().out
