"""Docking through the seeded UDP fault proxy: 20 % loss and 50 ms delay in each direction of the chaser's
MAVLink link (multi-process, speed factor 1, so the 50 ms are 50 ms of vehicle time too).

    dock-sitl --(chaser offboard link)--> FaultProxy --> dock-offboard      (dock-target talks to the SITL directly)

Outcome from SITL truth: its capture and collision EVENT lines. Needs >= 9 of 10 seeds docked, no collision in any.
The seeds run two stacks at a time: at speed factor 1 a stack waits on the clock most of the time (the whole
integration run averaged 0.92 of 2 cores), and the ten seeds one after another were the longest test in CI (about 2 minutes).
"""

from __future__ import annotations

import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from fault_harness import (
    PAPER, captured, collisions, phase_is, result_line, stack_ports, start_offboard, start_proxy, start_sitl,
    start_target,
)
from experiments.orchestration.demo import is_capture
from experiments.orchestration.supervisor import Supervisor
from sitl.tools.fault_proxy import Faults

pytestmark = pytest.mark.integration

LOSSY = Faults(drop=0.2, delay_s=0.05)
SEEDS = range(1, 11)
CONCURRENT_STACKS = 2
WALL_LIMIT_S = 25.0  # a docking run takes ~5 s of flight here; the rest is start-up and a generous margin


def _one_seed(run_dir, seed: int) -> dict:
    ports = stack_ports(behind_proxy=True)
    proxy = start_proxy(ports, LOSSY, seed)
    try:
        with Supervisor(run_dir) as sup:
            start_sitl(sup, PAPER, run_dir, ports, seed, 1.0)
            start_target(sup, PAPER, ports)
            start_offboard(sup, PAPER, run_dir, ports)
            got = sup.wait_for(is_capture, timeout=WALL_LIMIT_S)
            if got is not None:
                try:  # it exits by itself once it has heard the capture STATUSTEXT (which a lossy link may eat)
                    sup.children["offboard"].popen.wait(timeout=3)
                except subprocess.TimeoutExpired:
                    pass
            sup.stop_all()  # SIGTERM: dock-offboard still prints its RESULT line
            lines = sup.children["sitl"].lines
            return {
                "seed": seed,
                "docked": captured(lines),
                "capture_t": None if got is None else got.payload["t"],
                "collisions": len(collisions(lines)),
                "offboard": result_line(sup),
            }
    finally:
        proxy.stop()
        counters = proxy.counters
        print(f"proxy seed {seed}: to companion {counters.to_companion}, to vehicle {counters.to_vehicle}")


def test_docks_in_9_of_10_seeds_through_20_percent_loss_and_50_ms_delay_without_collision(tmp_path):
    # Each seed has its own ports, proxy and Supervisor; a child's PR_SET_PDEATHSIG follows the thread that started
    # it, and the pool's threads outlive every stack (each is stopped inside _one_seed).
    with ThreadPoolExecutor(max_workers=CONCURRENT_STACKS) as pool:
        results = list(pool.map(lambda seed: _one_seed(tmp_path / f"seed{seed}", seed), SEEDS))
    for r in results:
        o = r["offboard"] or {}
        print(f"MEASURED seed {r['seed']}: docked={r['docked']} capture_t={r['capture_t']} "
              f"collisions={r['collisions']} offboard_phase={o.get('phase')} aborts={o.get('aborts')} "
              f"fallbacks={o.get('fallbacks')} plans={o.get('plans')} "
              f"rx_junk={(o.get('link') or {}).get('rx_junk')}")
    docked = sum(r["docked"] for r in results)
    assert docked >= 9, f"only {docked}/10 docked: {results}"
    assert all(r["collisions"] == 0 for r in results), [r for r in results if r["collisions"]]


def test_link_blackout_mid_approach_vehicle_holds_then_companion_reconnects_and_docks(tmp_path):
    """Both directions of the chaser's link cut for 3 s mid-approach (same SITL, no restart): the vehicle's
    failsafe Hold within COM_OF_LOSS_T, the companion back to "connect"; link restored -> mission re-entered, docked."""
    ports = stack_ports(behind_proxy=True)
    proxy = start_proxy(ports, Faults(), seed=1)
    try:
        with Supervisor(tmp_path) as sup:
            start_sitl(sup, PAPER, tmp_path, ports, 5, 1.0)
            start_target(sup, PAPER, ports)
            start_offboard(sup, PAPER, tmp_path, ports)
            assert sup.wait_for(phase_is("approach"), timeout=60) is not None
            blackout = Faults(drop=1.0)
            proxy.faults["to_companion"] = blackout  # the proxy reads its fault model per datagram
            proxy.faults["to_vehicle"] = blackout
            hold = sup.wait_for(lambda l: l.process == "sitl" and l.tag == "EVENT" and l.payload.get("kind") == "mode"
                                and l.payload.get("vehicle") == "chaser" and l.payload.get("failsafe") is True,
                                timeout=5)
            assert hold is not None and hold.payload["mode"] == "AUTO.LOITER", "no failsafe Hold in the blackout"
            assert sup.wait_for(phase_is("connect"), timeout=5) is not None, "companion did not notice the loss"
            time.sleep(1.0)
            proxy.faults["to_companion"] = proxy.faults["to_vehicle"] = Faults()
            assert sup.wait_for(phase_is("standoff", "approach"), timeout=10) is not None, "no re-entry"
            got = sup.wait_for(is_capture, timeout=40)
            assert got is not None, "not docked after the link came back"
            sup.stop_all()
            lines = sup.children["sitl"].lines
    finally:
        proxy.stop()
    assert collisions(lines) == []
    print(f"MEASURED blackout: failsafe Hold at t={hold.payload['t']:.2f} s, docked at t={got.payload['t']:.2f} s")
