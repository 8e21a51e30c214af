"""Identify ``estimator.filter_thrust_delay_s`` from simulated run folders (either autopilot):
``python -m experiments.thrust_delay RUN_DIR [...]``.

The chaser filter propagates the interval before each position sample with the thrust its companion models
(``offboard/estimation/thrust_lag.py``). That thrust acts on the vehicle some time later (the command's way to the
motors), and the sample reports a state some time older than its stamp (the estimate's age), so the filter should be
fed the modelled thrust of ``actuation + age + half a sample interval`` before the stamp (the interval's middle).
Per run, against the SITL's truth log:

- ``actuation_s``: the lag at which the motors' collective thrust (truth ``thrust``) correlates best with the modelled
  thrust the companion logged with each plan (``a_T``, on the chaser's boot clock less ``boot_offset_s``);
- ``age_s``: the companion's ``estimator.telemetry_latency_s`` less the lag at which the plans' velocity estimate
  (carried over that latency) matches the truth best: the age it should have assumed;
- ``delay_s``: their sum plus half the 50 Hz position-sample interval (10 ms), the interval's middle.

Prints one row per run and the medians. The 5 ms grid is the resolution.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.run_folder import load_run_folder

SAMPLE_INTERVAL_S = 0.02      # LOCAL_POSITION_NED at 50 Hz: the interval each filter prediction spans
_GRID = np.arange(-0.08, 0.1201, 0.005)


@dataclass(frozen=True)
class ThrustDelay:
    run: str
    actuation_s: float
    age_s: float
    delay_s: float
    plans: int


def _plan_rows(run, boot_offset_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time on simulation time, modelled thrust a_T, estimated vertical velocity) of each logged plan that has
    them (the run folder's plan records)."""
    plans = run.offboard.plans if run.offboard is not None else ()
    rows = [(p.t - boot_offset_s, p.a_T, p.velocity[2]) for p in plans
            if np.isfinite(p.t) and np.isfinite(p.a_T) and np.isfinite(p.velocity[2])]
    t, a, vz = (np.array(c, dtype=float) for c in zip(*rows)) if rows else (np.zeros(0),) * 3
    return t, a, vz


def identify(run_dir: Path) -> ThrustDelay:
    run = load_run_folder(run_dir)
    cfg = run.load_offboard_config()
    tp, a_T, vz = _plan_rows(run, cfg.vehicles.chaser.boot_offset_s)
    truth = run.truth
    end = truth.capture_time_s if truth.capture_time_s is not None else float(truth.t[-1])
    keep = (tp > tp[0] + 1.0) & (tp < end - 0.1) if len(tp) else np.zeros(0, bool)
    tp, a_T, vz = tp[keep], a_T[keep], vz[keep]
    if len(tp) < 20:
        raise ValueError(f"{run_dir}: {len(tp)} plans in flight, too few to identify a delay")

    def corr(lag: float) -> float:
        true = np.interp(tp + lag, truth.t, truth.chaser.thrust)
        x, y = a_T - a_T.mean(), true - true.mean()
        return float(np.dot(x, y) / max(np.sqrt(np.dot(x, x) * np.dot(y, y)), 1e-12))

    def misfit(lag: float) -> float:
        return float(np.mean((vz - np.interp(tp + lag, truth.t, truth.chaser.vel[:, 2])) ** 2))

    grid = _GRID[_GRID >= 0.0]
    actuation = float(max(grid, key=corr))
    age = cfg.estimator.telemetry_latency_s - float(min(_GRID, key=misfit))
    delay = actuation + age + SAMPLE_INTERVAL_S / 2
    return ThrustDelay(str(run_dir), round(actuation, 3), round(age, 3), round(delay, 3), len(tp))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="trial run folders (with sitl/truth.npz and offboard/)")
    args = ap.parse_args(argv)
    rows = []
    for run in args.runs:
        try:
            rows.append(identify(run))
        except (OSError, ValueError) as exc:
            print(f"{run}: skipped ({exc})", file=sys.stderr)
    if not rows:
        print("no run could be identified", file=sys.stderr)
        return 1
    print(f"{'run':<60} {'plans':>6} {'actuation s':>12} {'age s':>8} {'delay s':>8}")
    for r in rows:
        print(f"{r.run[-60:]:<60} {r.plans:>6} {r.actuation_s:>12.3f} {r.age_s:>8.3f} {r.delay_s:>8.3f}")
    med = statistics.median
    print(f"{'median of %d' % len(rows):<60} {'':>6} {med(r.actuation_s for r in rows):>12.3f} "
          f"{med(r.age_s for r in rows):>8.3f} {med(r.delay_s for r in rows):>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
