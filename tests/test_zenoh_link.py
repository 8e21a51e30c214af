"""Zenoh adapter over real sessions on free loopback ports: target states arrive, bad ones are dropped and
counted by the receiver's validator, liveliness follows the publisher's session."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from offboard.config import load_offboard_config
from offboard.sharing.target_state import SCHEMA_VERSION, TargetState, TargetStateValidator, encode, new_epoch
from offboard.sharing.zenoh_link import ZenohLink, ZenohLinkError, session_config_json

REPO = Path(__file__).resolve().parents[1]
CFG = load_offboard_config(REPO / "configs/paper.toml")


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond, timeout: float = 5.0, period: float = 0.002):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(period)
    raise AssertionError(f"not within {timeout} s")


@pytest.fixture
def pair():
    """A listening peer (the target's companion) and a connecting peer (the chaser's), both closed at the end."""
    port = free_tcp_port()
    target = ZenohLink(CFG.zenoh.model_copy(update={"listen": [f"tcp/127.0.0.1:{port}"], "connect": []}))
    chaser = ZenohLink(CFG.zenoh.model_copy(update={"listen": [], "connect": [f"tcp/127.0.0.1:{port}"]}))
    try:
        target.open()
        chaser.open()
        yield target, chaser
    finally:
        chaser.close()
        target.close()


def state(seq: int, t: float, epoch: int, **over) -> TargetState:
    kw = dict(schema=SCHEMA_VERSION, vehicle="target", frame="ENU", seq=seq, time_utc_s=t,
              position=[1.0, 0.0, 1.0], velocity=[0.15, 0.1, 0.0], quaternion=[1.0, 0.0, 0.0, 0.0], epoch=epoch,
              origin=[17.5934, 78.1230, 540.0])
    kw.update(over)
    return TargetState(**kw)


def deliver(publish, latest, payload: bytes) -> tuple[bytes, float]:
    """Publish until the subscriber has it (the first samples may precede route propagation)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        publish(payload)
        retry_at = time.monotonic() + 0.05
        while time.monotonic() < retry_at:
            got = latest.take()
            if got is not None:
                return got
            time.sleep(0.002)
    raise AssertionError("sample never arrived")


def take_one(latest, timeout: float = 2.0) -> tuple[bytes, float]:
    return wait_for(latest.take, timeout=timeout)


def test_peer_config_is_loopback_without_multicast_scouting():
    doc = session_config_json(CFG.zenoh)
    assert doc["mode"] == "peer"
    assert doc["scouting"]["multicast"]["enabled"] is False
    assert doc["listen"]["endpoints"] == ["tcp/127.0.0.1:0"]  # not zenoh's all-interfaces default
    client = session_config_json(CFG.zenoh.model_copy(update={"mode": "client", "connect": ["tcp/127.0.0.1:7447"]}))
    assert client["mode"] == "client" and client["listen"]["endpoints"] == []
    with pytest.raises(ZenohLinkError, match="router"):
        session_config_json(CFG.zenoh.model_copy(update={"mode": "client", "connect": []}))


def test_constructor_does_not_open_and_close_is_idempotent():
    link = ZenohLink(CFG.zenoh)
    assert not link.is_open
    with pytest.raises(ZenohLinkError, match="not open"):
        link.publisher("dock/x")
    link.close()
    link.close()
    with pytest.raises(ZenohLinkError):
        link.open()


def test_context_manager_closes_on_exception():
    link = ZenohLink(CFG.zenoh)
    with pytest.raises(RuntimeError, match="boom"):
        with link:
            assert link.is_open
            link.declare_liveliness("dock/vehicles/ctx/alive")
            raise RuntimeError("boom")
    assert not link.is_open


def test_published_target_state_arrives_and_validates(pair):
    target, chaser = pair
    key = target.state_key("target")
    assert key == "dock/vehicles/target/state"
    latest = chaser.latest_subscriber(key)
    publish = target.publisher(key)
    s = state(1, 10.0, new_epoch(), position=[1.25, -0.5, 1.0])
    sent_at = time.monotonic()
    payload, recv_t = deliver(publish, latest, encode(s))
    assert recv_t >= sent_at
    v = TargetStateValidator(expected_frame=CFG.world.frame, max_age_s=CFG.zenoh.max_sample_age_s)
    got = v.accept_payload(payload, now_utc_s=10.01)
    assert got is not None and got.seq == 1
    np.testing.assert_array_equal(got.position, [1.25, -0.5, 1.0])
    assert v.counters.accepted == 1


def test_latest_subscriber_keeps_only_the_newest_sample(pair):
    target, chaser = pair
    key = target.state_key("target")
    latest = chaser.latest_subscriber(key)
    publish = target.publisher(key)
    deliver(publish, latest, b"warm-up")
    for i in range(20):
        publish(f"sample {i}".encode())
    # The publisher drops under congestion (a late state is worthless), and a starved CI machine did drop some of
    # the burst: repeat the newest until 20 have arrived after the warm-up; the newest stays "sample 19".
    deadline = time.monotonic() + 5.0
    repeated = False
    while latest.counters.received < 21 and time.monotonic() < deadline:
        time.sleep(0.05)
        if latest.counters.received < 21:
            publish(b"sample 19")
            repeated = True
    assert latest.counters.received >= 21, latest.counters
    if repeated:
        time.sleep(0.2)   # a repeat still in flight must land before the take below
    payload, _ = latest.take()
    assert payload == b"sample 19"
    assert latest.take() is None
    assert latest.counters.overwritten >= 19


def test_bad_samples_over_a_real_session_are_dropped_and_counted(pair):
    target, chaser = pair
    key = target.state_key("target")
    latest = chaser.latest_subscriber(key)
    publish = target.publisher(key)
    epoch = new_epoch()
    v = TargetStateValidator(expected_frame="ENU", max_age_s=0.3)
    good = json.loads(encode(state(5, 20.0, epoch)))

    def raw(**over) -> bytes:
        return json.dumps({**good, **over}).encode()

    deliver(publish, latest, encode(state(4, 19.975, epoch)))  # route established
    time.sleep(0.05)
    latest.take()  # a late duplicate of the warm-up must not be mistaken for the next sample
    sequence = [
        (encode(state(5, 20.0, epoch)), True),
        (b"\x00\x01 not a target state", False),  # malformed
        (raw(seq=6, time_utc_s=20.025, frame="NED"), False),  # wrong frame
        (raw(seq=6, time_utc_s=20.025, schema=1), False),  # wrong schema
        (raw(seq=6, time_utc_s=20.025, position=[float("nan"), 0.0, 1.0]), False),  # NaN (JSON NaN literal)
        (raw(seq=3, time_utc_s=19.95), False),  # out of order
        (encode(state(5, 20.0, epoch)), False),  # replayed
        (raw(seq=6, time_utc_s=19.5), False),  # stale (0.55 s old at now = 20.05)
        (raw(seq=7, time_utc_s=20.05), True),
    ]
    results = []
    for payload, _ in sequence:
        publish(payload)
        got, _ = take_one(latest)
        assert got == payload  # each one really crossed the session
        results.append(v.accept_payload(got, now_utc_s=20.05) is not None)
    assert results == [ok for _, ok in sequence]
    c = v.counters
    assert (c.accepted, c.malformed, c.wrong_frame, c.wrong_schema, c.non_finite, c.out_of_order, c.replayed,
            c.stale) == (2, 1, 1, 1, 1, 1, 1, 1)


def test_liveliness_token_disappears_when_the_publishers_session_closes(pair):
    target, chaser = pair
    key = target.alive_key("target")
    watch = chaser.liveliness_watch(key)
    target.declare_liveliness(key)
    wait_for(lambda: watch.alive)
    assert chaser.liveliness_alive(key)
    target.close()
    wait_for(lambda: not watch.alive, timeout=3.0)
    assert watch.appeared == 1 and watch.disappeared == 1


def test_liveliness_already_present_is_seen_by_a_late_watcher(pair):
    target, chaser = pair
    key = target.alive_key("target")
    target.declare_liveliness(key)
    time.sleep(0.1)
    watch = chaser.liveliness_watch(key)
    wait_for(lambda: watch.alive, timeout=3.0)


_KILLED_PUBLISHER = textwrap.dedent(
    """
    import sys, time
    from offboard.config import load_offboard_config
    from offboard.sharing.zenoh_link import ZenohLink
    cfg = load_offboard_config(sys.argv[1]).zenoh.model_copy(update={"listen": [], "connect": [sys.argv[2]]})
    link = ZenohLink(cfg).open()
    link.declare_liveliness("dock/vehicles/target/alive")
    print("ready", flush=True)
    time.sleep(60)
    """
)


def test_liveliness_token_disappears_when_the_publisher_process_is_killed():
    port = free_tcp_port()
    chaser = ZenohLink(CFG.zenoh.model_copy(update={"listen": [f"tcp/127.0.0.1:{port}"], "connect": []}))
    proc = None
    try:
        chaser.open()
        watch = chaser.liveliness_watch("dock/vehicles/target/alive")
        proc = subprocess.Popen(
            [sys.executable, "-c", _KILLED_PUBLISHER, str(REPO / "configs/paper.toml"), f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE, cwd=REPO,
        )
        assert proc.stdout.readline().strip() == b"ready"
        wait_for(lambda: watch.alive, timeout=5.0)
        proc.kill()  # SIGKILL: no close() runs; the TCP link drop must end the token
        proc.wait(timeout=5)
        killed_at = time.monotonic()
        wait_for(lambda: not watch.alive, timeout=5.0)
        assert time.monotonic() - killed_at < 2.0
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)
        chaser.close()


def test_a_peer_that_starts_or_restarts_later_is_found_within_about_a_second():
    port = free_tcp_port()
    chaser = ZenohLink(CFG.zenoh.model_copy(update={"listen": [], "connect": [f"tcp/127.0.0.1:{port}"]}))
    target = None
    try:
        chaser.open()  # nobody listens yet: the session opens anyway and keeps retrying
        watch = chaser.liveliness_watch("dock/vehicles/target/alive")
        for _ in range(2):  # first start, then a restart
            time.sleep(1.2)
            target = ZenohLink(CFG.zenoh.model_copy(update={"listen": [f"tcp/127.0.0.1:{port}"], "connect": []}))
            target.open()
            target.declare_liveliness("dock/vehicles/target/alive")
            started = time.monotonic()
            wait_for(lambda: watch.alive, timeout=5.0)
            assert time.monotonic() - started < 2.0  # retry period is capped at 1 s
            target.close()
            wait_for(lambda: not watch.alive, timeout=3.0)
    finally:
        if target is not None:
            target.close()
        chaser.close()


def test_client_mode_through_a_router():
    import zenoh  # the router stands in for zenohd; only this test talks to zenoh directly

    port = free_tcp_port()
    router = zenoh.open(zenoh.Config.from_json5(json.dumps(
        {"mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
         "scouting": {"multicast": {"enabled": False}}})))
    client_cfg = CFG.zenoh.model_copy(update={"mode": "client", "connect": [f"tcp/127.0.0.1:{port}"]})
    try:
        with ZenohLink(client_cfg) as target, ZenohLink(client_cfg) as chaser:
            watch = chaser.liveliness_watch(chaser.alive_key("target"))
            latest = chaser.latest_subscriber(chaser.state_key("target"))
            target.declare_liveliness(target.alive_key("target"))
            payload, _ = deliver(target.publisher(target.state_key("target")), latest, b"via the router")
            assert payload == b"via the router"
            wait_for(lambda: watch.alive)
            target.close()
            wait_for(lambda: not watch.alive, timeout=3.0)
    finally:
        router.close()


def test_client_mode_without_a_router_fails_with_a_clear_error():
    cfg = CFG.zenoh.model_copy(update={"mode": "client", "connect": [f"tcp/127.0.0.1:{free_tcp_port()}"]})
    link = ZenohLink(cfg, client_connect_timeout_ms=300)
    try:
        started = time.monotonic()
        with pytest.raises(ZenohLinkError, match="client session"):
            link.open()
        assert time.monotonic() - started < 3.0
    finally:
        link.close()
