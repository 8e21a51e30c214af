"""SITL benchmark: lockstep real-time factor, and real-time tracking at a speed factor.

    python benchmarks/sitl.py [--runs 5] [--lockstep-seconds 10] [--realtime-seconds 30] [--speed-factor 1]

Lockstep: both vehicles, 1 kHz physics with the chaser's attitude loop flying 50 Hz SET_ATTITUDE_TARGET in
OFFBOARD (sent as MAVLink bytes through the pipe) and the full telemetry set encoded for both vehicles; the
client's bytes are read off the pipe each 20 ms (not decoded: this measures the SITL). Median of ``--runs``.
Real time: the UDP runtime (ephemeral loopback ports, nobody listening) for ``--realtime-seconds`` of wall time;
reports sim time / wall time and its error against the speed factor. Numbers on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import statistics
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from sitl.config import load_sitl_config  # noqa: E402
from sitl.lockstep import LockstepSitl  # noqa: E402
from sitl.runtime import SitlRuntime  # noqa: E402
from sitl.runtime_config import SitlWireConfig  # noqa: E402

LEVEL_EAST = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]


def lockstep_once(cfg, seed: int, sim_seconds: float) -> tuple[float, int]:
    with LockstepSitl(cfg, seed) as sim:
        enc = mavlink2.MAVLink(None, 245, 191)
        chaser = sim.link("chaser")
        target = sim.link("target")

        def pack(msg) -> bytes:
            data = msg.pack(enc)
            enc.seq = (enc.seq + 1) % 256
            return data

        chaser.write(pack(enc.set_attitude_target_encode(0, 1, 1, 7, LEVEL_EAST, 0, 0, 0, 0.5)))
        sim.advance(0.02)
        chaser.write(pack(enc.command_long_encode(1, 1, 176, 0, 129, 6, 0, 0, 0, 0, 0)))
        nbytes = 0
        steps = int(round(sim_seconds / 0.02))
        t0 = time.perf_counter()
        for k in range(steps):
            tilt = 0.05 * math.sin(0.5 * k * 0.02)
            q = [LEVEL_EAST[0] * math.cos(tilt), math.sin(tilt) * 0.7, 0.0, LEVEL_EAST[3] * math.cos(tilt)]
            n = math.sqrt(sum(v * v for v in q))
            chaser.write(pack(enc.set_attitude_target_encode(0, 1, 1, 7, [v / n for v in q], 0, 0, 0, 0.5)))
            sim.advance(0.02)
            nbytes += len(chaser.read()) + len(target.read())
        wall = time.perf_counter() - t0
        assert sim.stack.endpoints["chaser"].commander.mode.label == "OFFBOARD"
    return sim_seconds / wall, nbytes


def realtime_once(cfg, speed_factor: float, wall_seconds: float) -> tuple[float, float, int, float]:
    wire = SitlWireConfig(offboard_bind_base_port=0, gcs_bind_base_port=0)
    with SitlRuntime(cfg, wire, seed=1, speed_factor=speed_factor) as rt:
        stop = threading.Event()
        timer = threading.Timer(wall_seconds, stop.set)
        timer.start()
        cpu0 = time.process_time()
        try:
            stats = rt.run(stop)
        finally:
            timer.cancel()
        cpu = time.process_time() - cpu0
    return stats.sim_time_s, stats.wall_time_s, stats.lag_resets, cpu / stats.wall_time_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--lockstep-seconds", type=float, default=10.0)
    ap.add_argument("--realtime-seconds", type=float, default=30.0)
    ap.add_argument("--speed-factor", type=float, default=1.0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cfg = load_sitl_config(args.config)

    rtfs = []
    for run in range(args.runs):
        rtf, nbytes = lockstep_once(cfg, run + 1, args.lockstep_seconds)
        rtfs.append(rtf)
        print(f"  lockstep run {run + 1}: {rtf:6.2f}x real time ({nbytes / args.lockstep_seconds / 1000:.1f} kB/s telemetry)")
    sim, wall, resets, cpu_frac = realtime_once(cfg, args.speed_factor, args.realtime_seconds)
    factor = sim / wall
    err = 100.0 * (factor / args.speed_factor - 1.0)

    print()
    print(f"{'measure':<58} {'value':>12} {'target':>10}")
    print("-" * 82)
    print(f"{'lockstep real-time factor, both vehicles, 1 kHz (median of %d)' % args.runs:<58} "
          f"{statistics.median(rtfs):>11.2f}x {'>= 10x':>10}")
    print(f"{'lockstep real-time factor, min / max':<58} {min(rtfs):>5.2f}/{max(rtfs):<5.2f}x {'':>10}")
    print(f"{'real time at speed factor %g: sim %.2f s in wall %.2f s' % (args.speed_factor, sim, wall):<58} "
          f"{factor:>11.4f}x {'':>10}")
    print(f"{'real time tracking error':<58} {err:>+11.3f}% {'within 2%':>10}")
    print(f"{'real time CPU use of the SITL process (1.0 = one core busy)':<58} {cpu_frac:>12.2f} {'< 1':>10}")
    print(f"{'real time schedule re-anchors (could not keep up)':<58} {resets:>12d} {'0':>10}")
    ok = statistics.median(rtfs) >= 10.0 and abs(err) <= 2.0
    print(f"\nresult: {'PASS' if ok else 'BELOW TARGET'} (shared 2-core machine: timings are noisy)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
