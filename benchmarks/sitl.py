"""SITL benchmark: lockstep real-time factor, and real-time tracking at a speed factor.

    python benchmarks/sitl.py [--runs 5] [--lockstep-seconds 10] [--realtime-seconds 30] [--speed-factor 1]
                              [--px4-runs 3] [--px4-seconds 20]      # --px4-runs 0: skip PX4
                              [--realistic-runs 3]                   # 0: skip configs/realistic.toml

Lockstep: both vehicles, 1 kHz physics with the chaser's attitude loop flying 50 Hz SET_ATTITUDE_TARGET in
OFFBOARD (sent as MAVLink bytes through the pipe) and the full telemetry set encoded for both vehicles; the
client's bytes are read off the pipe each 20 ms (not decoded: this measures the SITL). Median of ``--runs``.
Real time: the UDP runtime (ephemeral loopback ports, nobody listening) for ``--realtime-seconds`` of wall time;
reports sim time / wall time and its error against the speed factor. Numbers on a shared machine are noisy.
PX4 lockstep: both vehicles flown by real PX4 SITL processes (``autopilot = "px4"``, the target a rigid body),
through the same SitlStack, no wire (PX4 owns its ports; nobody connects, so both PX4s idle disarmed on the
ground with their estimators, commanders and controllers running). After both PX4s answer their first step, the
stack is ticked as fast as PX4 answers for ``--px4-seconds``; the table splits the wall time into world (physics,
capture, contacts, truth log), bridge (sensor model, MAVLink encode/decode, socket send) and waiting for PX4.
Realistic (issue 14): the same SITL-only lockstep measure on ``configs/realistic.toml`` (Dryden turbulence, rotor
drag, wake, ground effect, rigid flying target, sensor errors), and the per-trial real-time factor of whole lockstep
docking trials on it and on ``configs/paper.toml`` (SITL + both companions + planner,
``experiments.lockstep.LockstepTrial``, built and run), seeds 1..N, on wall and CPU time, with the wall time split
into the SITL's physics world and wire, the two companions and the planner's Clarabel solves.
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
from sitl.stack import SitlStack  # noqa: E402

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
        assert sim.stack.controllers["chaser"].mode.label == "OFFBOARD"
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


def px4_lockstep_once(config: Path, seed: int, sim_seconds: float, run_dir: Path) -> dict[str, float]:
    """Both vehicles on PX4: lockstep real-time factor after boot, and where the wall time went."""
    from sitl.physics.world import World

    both = {name: {"autopilot": "px4", "dynamics": "rigid"} for name in ("chaser", "target")}
    cfg = load_sitl_config(config, {"vehicles": both})
    world = World(cfg, seed, run_dir=run_dir)
    stack = SitlStack(cfg, world, {}, seed=seed, chunk_steps=5, run_dir=run_dir)
    try:
        fcs = list(stack.controllers.values())
        boot_deadline = time.monotonic() + 60
        while not all(fc.bridge.got_first_actuator for fc in fcs):   # PX4 booting: paced at real time
            stack.tick()
            if time.monotonic() > boot_deadline:
                raise RuntimeError("PX4 did not answer within 60 s")
        stack.tick(20)   # the first answered cycles
        def snap(st):
            return (st.t_bridge, st.t_wait, st.t_pacing, st.answered, st.timeouts, st.t_send)

        before = [snap(fc.bridge.stats) for fc in fcs]
        sim0 = stack.time_s
        t0 = time.perf_counter()
        while stack.time_s - sim0 < sim_seconds - 1e-9:
            stack.tick()
        wall = time.perf_counter() - t0
        after = [snap(fc.bridge.stats) for fc in fcs]
        d = [sum(a[i] - b[i] for a, b in zip(after, before)) for i in range(6)]
        cycles = sim_seconds / fcs[0].bridge.cycle_s
        world_s = wall - d[0] - d[1] - d[2]
        return {"rtf": sim_seconds / wall, "wall": wall, "bridge": d[0], "wait": d[1], "world": world_s,
                "us_cycle_bridge": d[0] / cycles * 1e6, "us_cycle_wait": d[1] / cycles * 1e6,
                "us_cycle_world": world_s / cycles * 1e6, "answered": d[3], "timeouts": d[4],
                "send": d[5], "us_cycle_send": d[5] / cycles * 1e6}
    finally:
        stack.close()
        world.close()


class _Timed:
    """Wraps one bound method of an object in place, adding its wall and CPU time to ``totals[key]``."""

    def __init__(self, totals: dict[str, list[float]], key: str, obj: object, name: str) -> None:
        inner = getattr(obj, name)
        cell = totals.setdefault(key, [0.0, 0.0])

        def timed(*args, **kwargs):  # noqa: ANN002, ANN003
            w, c = time.perf_counter(), time.process_time()
            try:
                return inner(*args, **kwargs)
            finally:
                cell[0] += time.perf_counter() - w
                cell[1] += time.process_time() - c
        setattr(obj, name, timed)


def trial_split(config: Path, seed: int) -> dict[str, float]:
    """One whole lockstep trial (``experiments.lockstep.LockstepTrial``, built and run, as a campaign does), its
    real-time factor on wall and on CPU time, and where its wall time went: the SITL's physics world (1 kHz
    physics, flight controllers, wind, wake), the SITL's wire (sensor errors, telemetry encode, setpoint decode),
    the target companion, the chaser companion outside the planner's solves, and Clarabel's solves."""
    from experiments.lockstep import LockstepTrial

    w0, c0 = time.perf_counter(), time.process_time()
    trial = LockstepTrial(config, seed=seed)
    totals: dict[str, list[float]] = {}
    _Timed(totals, "sitl", trial.sitl, "advance")
    _Timed(totals, "world", trial.sitl.stack.world, "step")
    _Timed(totals, "target", trial.target, "step")
    _Timed(totals, "chaser", trial.companion, "step")
    _Timed(totals, "solve", trial.companion.planner.scp.solver, "solve")
    result = trial.run()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    t = {k: v[0] for k, v in totals.items()}
    return {"rtf": result.sim_time_s / wall, "rtf_cpu": result.sim_time_s / cpu, "wall": wall,
            "sim": result.sim_time_s, "docked": float(bool(result.docked)), "world": t["world"],
            "wire": t["sitl"] - t["world"], "target": t["target"], "chaser": t["chaser"] - t["solve"],
            "solve": t["solve"], "rest": wall - t["sitl"] - t["target"] - t["chaser"]}


def print_trials(label: str, runs: list[dict[str, float]]) -> None:
    """The per-trial real-time factors (median over the seeds) and the median share of each part."""
    med = statistics.median
    print(f"{label + ': per-trial lockstep RTF, wall (median of %d)' % len(runs):<58} "
          f"{med(r['rtf'] for r in runs):>11.2f}x {'>= 5x':>10}")
    print(f"{label + ': per-trial lockstep RTF, CPU time (median)':<58} {med(r['rtf_cpu'] for r in runs):>11.2f}x")
    print(f"{label + ': trials docked':<58} {int(sum(r['docked'] for r in runs)):>9d}/{len(runs):<2d}")
    parts = (("world", "SITL physics world (1 kHz physics, FCs, wind, wake)"),
             ("wire", "SITL wire (sensor errors, telemetry, setpoints)"),
             ("target", "target companion (link, publisher)"),
             ("chaser", "chaser companion, planner solves excluded"),
             ("solve", "planner: Clarabel solves"),
             ("rest", "trial loop, build, close"))
    print(f"  {'where the wall time goes':<56} {'ms / sim s':>12} {'share':>8}")
    for key, text in parts:
        ms = med(1000.0 * r[key] / r["sim"] for r in runs)
        print(f"  {text:<56} {ms:>12.1f} {100.0 * med(r[key] / r['wall'] for r in runs):>7.1f}%")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "paper.toml")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--lockstep-seconds", type=float, default=10.0)
    ap.add_argument("--realtime-seconds", type=float, default=30.0)
    ap.add_argument("--speed-factor", type=float, default=1.0)
    ap.add_argument("--px4-runs", type=int, default=3, help="PX4-backed lockstep runs (0 = skip; needs PX4)")
    ap.add_argument("--px4-seconds", type=float, default=20.0)
    ap.add_argument("--realistic-runs", type=int, default=3, help="runs on configs/realistic.toml (0 = skip)")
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
    if args.px4_runs > 0:
        import tempfile

        px4 = []
        for run in range(args.px4_runs):
            with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
                r = px4_lockstep_once(args.config, run + 1, args.px4_seconds, Path(tmp))
            px4.append(r)
            print(f"  px4 lockstep run {run + 1}: {r['rtf']:6.2f}x real time, {r['answered']} cycles answered, "
                  f"{r['timeouts']} timeouts")
        med = statistics.median(r["rtf"] for r in px4)
        print()
        print(f"{'lockstep, both vehicles on PX4 (median of %d, %g s sim)' % (args.px4_runs, args.px4_seconds):<58} "
              f"{med:>11.2f}x {'':>10}")
        print(f"{'lockstep, both vehicles emulated (above)':<58} {statistics.median(rtfs):>11.2f}x {'':>10}")
        print(f"\n{'PX4 lockstep: where the wall time goes':<44} {'us / 4 ms cycle':>16} {'share':>8}")
        print("-" * 70)
        for key, label in (("world", "world (physics, capture, contacts, truth log)"),
                           ("bridge", "bridge (sensors, MAVLink encode/decode, send)"),
                           ("send", "  of which socket send (wakes PX4's thread)"),
                           ("wait", "waiting for PX4 (its compute, both instances)")):
            us = statistics.median(r[f"us_cycle_{key}"] for r in px4)
            share = statistics.median(r[key] / r["wall"] for r in px4)
            print(f"{label:<44} {us:>16.0f} {100 * share:>7.1f}%")
    if args.realistic_runs > 0:
        realistic = REPO / "configs" / "realistic.toml"
        rcfg = load_sitl_config(realistic)
        sitl_rtfs = [lockstep_once(rcfg, run + 1, args.lockstep_seconds)[0] for run in range(args.realistic_runs)]
        # whole trials, realistic and paper profile alternated seed by seed (a shared machine's load then hits
        # both alike); the wall time split shows which part a change has to make faster
        trials: dict[str, list[dict[str, float]]] = {"realistic.toml": [], "paper.toml": []}
        for run in range(args.realistic_runs):
            for name in trials:
                trials[name].append(trial_split(REPO / "configs" / name, run + 1))
        print()
        print(f"{'realistic.toml: SITL-only lockstep RTF (median of %d)' % args.realistic_runs:<58} "
              f"{statistics.median(sitl_rtfs):>11.2f}x {'':>10}")
        for name, runs in trials.items():
            print_trials(name, runs)
    # the verdict covers every target printed above (issue 14's per-trial one included), and says which missed
    checks = {"lockstep RTF >= 10x": statistics.median(rtfs) >= 10.0, "real time within 2 %": abs(err) <= 2.0}
    if args.realistic_runs > 0:
        for name, runs in trials.items():
            checks[f"{name} per-trial RTF >= 5x"] = statistics.median(r["rtf"] for r in runs) >= 5.0
    missed = [k for k, v in checks.items() if not v]
    print(f"\nresult: {'PASS' if not missed else 'BELOW TARGET: ' + ', '.join(missed)} "
          "(shared 2-core machine: timings are noisy)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
