"""The error of the estimate a vehicle reports, against the SITL's truth, for either autopilot (issue 14):
``python -m experiments.estimate_errors RUN_DIR [...] [--json]``.

What a companion computer receives as the vehicle's position and velocity is an estimator's output. On a PX4
vehicle that is EKF2's ``vehicle_local_position`` (read from the vehicle's ULog, ``RUN/sitl/px4-<name>/log``; needs
pyulog, an analysis tool and not a dependency of the project); on the emulated flight controller it is the
LOCAL_POSITION_NED it sent (``RUN/sitl/<name>_offboard.tlog``), which ``[sitl.sensors]`` and
``sitl.position_noise_std`` shape. Both are compared with the truth log at the estimate's own time (the vehicle's
boot clock less its ``boot_offset_s``), airborne samples only (truth 0.5 m above the ground, from 2 s after it got
there, to 0.5 s before the log ends). The position error's mean is removed (each estimator has its own origin).

Per vehicle and per quantity (position m, velocity m/s), the median over the three axes of:
- ``std``: the error's standard deviation;
- ``tau_s``: its 1/e time, the first lag at which its autocorrelation falls under exp(-1) (a first-order
  Gauss-Markov error's correlation time);
- ``white``: its white part per sample, std(diff) / sqrt(2) (a white noise of std s gives s; a smooth error ~0);
- ``dt_s``: the median interval between samples.
This is what ``[sitl.sensors]`` ``filter_error_std`` / ``filter_error_tau_s`` are set from (configs/realistic.toml).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from experiments.run_folder import load_run_folder

__all__ = ["ErrorStats", "VehicleEstimateErrors", "error_stats", "estimate_errors"]

_AIRBORNE_M = 0.5
_SETTLE_S = 2.0
_TAIL_S = 0.5


@dataclass(frozen=True)
class ErrorStats:
    std: float        # median over the axes
    tau_s: float
    white: float
    dt_s: float


@dataclass(frozen=True)
class VehicleEstimateErrors:
    run: str
    vehicle: str
    source: str       # "px4 ulog" | "tlog"
    samples: int
    position: ErrorStats
    velocity: ErrorStats


def error_stats(t: np.ndarray, err: np.ndarray) -> ErrorStats:
    """``err`` (N, 3) sampled at ``t``: the median over the axes of std, 1/e time and white part."""
    if len(t) < 10:
        raise ValueError(f"too few samples ({len(t)}) for error statistics")
    dt = float(np.median(np.diff(t)))
    stds, taus, whites = [], [], []
    for i in range(err.shape[1]):
        x = err[:, i] - err[:, i].mean()
        var = float(x @ x)
        stds.append(x.std())
        whites.append(np.diff(x).std() / math.sqrt(2.0))
        if var == 0.0:
            taus.append(0.0)
            continue
        # autocorrelation by FFT (zero-padded), normalised to 1 at lag 0
        n = 1 << (2 * len(x) - 1).bit_length()
        f = np.fft.rfft(x, n)
        ac = np.fft.irfft(f * np.conj(f), n)[:len(x)] / var
        below = np.flatnonzero(ac < math.exp(-1.0))
        taus.append(float(below[0]) * dt if len(below) else float(len(x)) * dt)
    return ErrorStats(float(np.median(stds)), float(np.median(taus)), float(np.median(whites)), dt)


def _airborne(t: np.ndarray, truth_t: np.ndarray, truth_z: np.ndarray) -> np.ndarray:
    up = truth_z > truth_z[0] + _AIRBORNE_M if truth_z[0] < _AIRBORNE_M else truth_z > _AIRBORNE_M
    if not up.any():
        return np.zeros(len(t), dtype=bool)
    t_up = float(truth_t[np.flatnonzero(up)[0]])
    z_at = np.interp(t, truth_t, truth_z)
    return (t >= t_up + _SETTLE_S) & (t <= truth_t[-1] - _TAIL_S) & (t >= truth_t[0]) & (z_at > _AIRBORNE_M)


def _from_ulog(ulg: str, boot_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from pyulog import ULog  # an analysis tool, not a dependency of the project

    from experiments.sih_ekf_error import _topic

    d = _topic(ULog(ulg, ["vehicle_local_position"]), "vehicle_local_position")
    t = d["timestamp"] * 1e-6 - boot_s
    p = np.stack([d["y"], d["x"], -d["z"]], axis=1)        # NED -> ENU
    v = np.stack([d["vy"], d["vx"], -d["vz"]], axis=1)
    return t, p, v


def _from_tlog(tlog: Path, boot_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    rows = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        rows.append((m.time_boot_ms / 1000.0 - boot_s, m.y, m.x, -m.z, m.vy, m.vx, -m.vz))
    log.close()
    a = np.array(rows, dtype=float).reshape(-1, 7)
    # the tlog records what was sent on this link, once per message: keep the first of any repeated stamp
    _, first = np.unique(a[:, 0], return_index=True)
    a = a[np.sort(first)]
    return a[:, 0], a[:, 1:4], a[:, 4:7]


def estimate_errors(run_dir: str | Path, window_s: float | None = None) -> list[VehicleEstimateErrors]:
    """Both vehicles' estimate errors in one run folder (a vehicle with neither a ULog nor a tlog is skipped);
    ``window_s``: only the last this many seconds of the airborne samples (compare runs of different lengths on
    the same window: over a window a few correlation times long the 1/e time reads short)."""
    run = load_run_folder(run_dir)
    cfg = run.load_sitl_config()
    tr = run.truth
    out = []
    for name in ("chaser", "target"):
        vcfg = getattr(cfg.vehicles, name)
        ulogs = sorted(glob.glob(str(run.path / "sitl" / f"px4-{name}" / "log" / "*" / "*.ulg")))
        tlog = run.path / "sitl" / f"{name}_offboard.tlog"
        if ulogs:
            t, p, v = _from_ulog(ulogs[-1], vcfg.boot_offset_s)
            source = "px4 ulog"
        elif tlog.exists():
            t, p, v = _from_tlog(tlog, vcfg.boot_offset_s)
            source = "tlog"
        else:
            continue
        body = getattr(tr, name)
        keep = _airborne(t, tr.t, body.pos[:, 2])
        if window_s is not None and keep.any():
            keep &= t >= t[keep][-1] - window_s
        t, p, v = t[keep], p[keep], v[keep]
        tp = np.stack([np.interp(t, tr.t, body.pos[:, i]) for i in range(3)], axis=1)
        tv = np.stack([np.interp(t, tr.t, body.vel[:, i]) for i in range(3)], axis=1)
        out.append(VehicleEstimateErrors(str(run.path), name, source, len(t),
                                         error_stats(t, p - tp), error_stats(t, v - tv)))
    return out


def _median_stats(stats: list[ErrorStats]) -> ErrorStats:
    return ErrorStats(*(float(np.median([getattr(s, f) for s in stats])) for f in ("std", "tau_s", "white", "dt_s")))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders (a campaign's RUN/runs/<case>/seed-<n>)")
    ap.add_argument("--window", type=float, default=None, metavar="S",
                    help="only the last S seconds of each vehicle's airborne samples (default: all of them)")
    ap.add_argument("--json", action="store_true", help="one JSON object per vehicle instead of the table")
    args = ap.parse_args(argv)
    rows = [r for d in args.runs for r in estimate_errors(d, args.window)]
    if args.json:
        for r in rows:
            print(json.dumps(asdict(r)))
        return 0
    print("| run | vehicle | source | samples | pos std (cm) | pos 1/e (s) | pos white (mm) | vel std (cm/s) "
          "| vel 1/e (s) | vel white (mm/s) | dt (ms) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        p, v = r.position, r.velocity
        print(f"| {Path(r.run).parent.name}/{Path(r.run).name} | {r.vehicle} | {r.source} | {r.samples} "
              f"| {p.std * 100:.2f} | {p.tau_s:.2f} | {p.white * 1000:.2f} | {v.std * 100:.2f} | {v.tau_s:.2f} "
              f"| {v.white * 1000:.2f} | {p.dt_s * 1000:.1f} |")
    for vehicle in ("chaser", "target"):
        for src in sorted({r.source for r in rows}):
            sel = [r for r in rows if r.vehicle == vehicle and r.source == src]
            if len(sel) > 1:
                p, v = _median_stats([r.position for r in sel]), _median_stats([r.velocity for r in sel])
                print(f"| median of {len(sel)} | {vehicle} | {src} | | {p.std * 100:.2f} | {p.tau_s:.2f} "
                      f"| {p.white * 1000:.2f} | {v.std * 100:.2f} | {v.tau_s:.2f} | {v.white * 1000:.2f} | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
