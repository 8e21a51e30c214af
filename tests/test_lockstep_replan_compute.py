"""A lockstep companion's replan costs vehicle time as a real-time one's does (``[sitl.wire]
lockstep_replan_compute_s``): the companion answers each position sample at once from its current plan and replans
after answering, so only what it sends while the replan is still "running" waits, until the replan is done."""

from pathlib import Path

import pytest

from experiments.lockstep import LockstepTrial

REALISTIC = Path(__file__).resolve().parents[1] / "configs" / "realistic.toml"
COMPUTE_S = 0.03


def _deliveries(overrides: dict, seconds: float) -> list[tuple[float, float, float | None]]:
    """(written at, reached the vehicle at, last replan before the write or None) per chaser-link write."""
    trial = LockstepTrial(REALISTIC, seed=1, overrides=overrides)
    client = trial.sitl.link("chaser")
    sitl_end = trial.sitl._pipes["chaser"].sitl_end
    writes: list[tuple[float, int, float | None]] = []     # (time, cumulative bytes after it, last replan)
    received: list[tuple[float, int]] = []                 # (time, cumulative bytes delivered)
    replans: list[float] = []
    write, receive, plan = client.write, sitl_end.receive, trial.companion.planner.plan

    def recording_write(data: bytes) -> None:
        total = (writes[-1][1] if writes else 0) + len(data)
        writes.append((trial.sitl.time_s, total, replans[-1] if replans else None))
        write(data)

    def recording_receive():
        got = receive()
        if got:
            received.append((trial.sitl.time_s, (received[-1][1] if received else 0) + sum(len(r.data) for r in got)))
        return got

    def recording_plan(*args, **kwargs):
        replans.append(trial.sitl.time_s)
        return plan(*args, **kwargs)

    client.write, sitl_end.receive = recording_write, recording_receive
    trial.companion.planner.plan = recording_plan
    try:
        trial.run(duration_s=seconds)
    finally:
        trial.close()
    out = []
    for t_w, end, replan in writes:
        t_rx = next((t for t, n in received if n >= end), None)
        if t_rx is not None:
            out.append((t_w, t_rx, replan))
    assert len(replans) >= 10
    return out


def test_only_what_the_companion_sends_while_a_replan_runs_waits_for_its_end():
    wire = {"lockstep_command_delay_s": 0.0, "lockstep_replan_compute_s": COMPUTE_S}
    rows = _deliveries({"sitl": {"wire": wire}}, 3.0)
    held = [(w, rx, r) for w, rx, r in rows if r is not None and w < r + COMPUTE_S - 1e-9]
    free = [(w, rx, r) for w, rx, r in rows if r is None or w >= r + COMPUTE_S - 1e-9]
    assert len(held) >= 10 and len(free) >= 2 * len(held)
    for w, rx, r in held:       # the sample 20 ms after a replan is answered when the replan is done: 10 ms late
        assert rx == pytest.approx(r + COMPUTE_S, abs=1e-6), (w, rx, r)
    for w, rx, _ in free:       # every other answer at once
        assert rx == pytest.approx(w, abs=1e-6), (w, rx)


def test_without_it_every_answer_reaches_the_vehicle_at_once():
    rows = _deliveries({"sitl": {"wire": {"lockstep_command_delay_s": 0.0, "lockstep_replan_compute_s": 0.0}}}, 2.0)
    assert rows and all(rx == pytest.approx(w, abs=1e-6) for w, rx, _ in rows)
