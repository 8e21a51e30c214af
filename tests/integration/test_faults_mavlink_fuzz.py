"""10,000 random, truncated and bit-flipped MAVLink datagrams at dock-offboard's UDP port, and 10,000 more at the
SITL's chaser offboard port, while the stack flies a docking run (multi-process, speed factor 1).

No exception escapes either process, the flight continues and still docks, and both ends count what they
dropped (the offboard RESULT line's link counters; the SITL's STATS line). The SITL-only flood in Hold is
tests/integration/test_sitl_udp_fuzz.py.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from fault_harness import (
    PAPER, autopilot_frames, captured, collisions, garbage_datagrams, phase_is, result_line, stack_ports, start_all,
    udp_socket,
)
from experiments.orchestration.demo import is_capture
from experiments.orchestration.supervisor import Supervisor

pytestmark = pytest.mark.integration

N = 10_000
DROP_COUNTERS = ("rx_junk", "rx_bad_signature", "rx_truncated", "rx_dropped_nan", "rx_dropped_bad", "rx_other_source",
                 "rx_other_address")


def test_garbage_at_both_ends_of_the_chaser_link_is_dropped_counted_and_the_stack_still_docks(tmp_path):
    ports = stack_ports()
    seed = int.from_bytes(os.urandom(4), "little")
    rng = np.random.default_rng(seed)
    to_offboard = garbage_datagrams(rng, autopilot_frames(sysid=1), N)
    to_sitl = garbage_datagrams(rng, autopilot_frames(sysid=245), N)  # as if from the companion's ids
    junk = udp_socket()
    with Supervisor(tmp_path) as sup:
        start_all(sup, PAPER, tmp_path, ports, seed=1, speed_factor=1.0)
        ready = sup.wait_for(lambda l: l.process == "sitl" and l.tag == "READY", timeout=30)
        assert ready is not None
        sitl_port = ready.payload["vehicles"]["chaser"]["offboard_port"]
        flying = sup.wait_for(phase_is("standoff", "approach"), timeout=60)
        assert flying is not None, "never flew"
        t0 = time.monotonic()
        try:
            for k in range(N):
                junk.sendto(to_offboard[k], ("127.0.0.1", ports.chaser_listen))
                junk.sendto(to_sitl[k], ("127.0.0.1", sitl_port))
                if k % 100 == 99:
                    time.sleep(0.02)  # ~10k datagrams/s in all: a flood over the whole approach
        finally:
            junk.close()
        flood_s = time.monotonic() - t0
        assert sup.children["offboard"].alive and sup.children["sitl"].alive
        got = sup.wait_for(is_capture, timeout=40)
        offboard = sup.children["offboard"]
        if got is not None:
            offboard.popen.wait(timeout=10)
        sup.stop_all()
        sitl_lines = sup.children["sitl"].lines
        result = result_line(sup)
        stats = next((l.payload for l in reversed(sitl_lines) if l.tag == "STATS"), None)

    assert captured(sitl_lines), "not docked under the flood"
    assert collisions(sitl_lines) == []
    assert offboard.popen.returncode == 0
    for name in ("offboard", "sitl", "target"):
        assert "Traceback" not in (tmp_path / f"{name}.log").read_text(), f"{name} logged a traceback"
    assert result is not None, "dock-offboard wrote no RESULT line"
    link = result["link"]
    dropped = sum(link[k] for k in DROP_COUNTERS)
    # A starved reader lets the kernel drop part of a 10 000-datagram burst at its socket (a CI rehearsal received
    # 9903 datagrams in all): what arrived must be dropped and counted, not the kernel's share.
    assert link["rx_datagrams"] >= 0.8 * N
    assert dropped >= 0.8 * N, f"only {dropped} of {N} garbage datagrams counted: {link}"
    assert link["peer_latches"] == 1, "garbage moved the latched autopilot address"
    assert stats is not None
    sitl_link = {e["name"]: e for e in stats["links"]}["chaser/offboard"]
    assert sitl_link["rx_errors"] == 0
    assert sitl_link["rx_bad"] >= N
    print(f"MEASURED flood {2 * N} datagrams in {flood_s:.1f} s (seed {seed}); offboard link {link}; "
          f"SITL chaser/offboard {sitl_link}")
