"""UDP transport latching with real loopback sockets, the in-memory pipe, the stream scheduler, the .tlog."""

from __future__ import annotations

import socket
import struct
import time

import pytest

from sitl.wire.streams import StreamScheduler
from sitl.wire.tlog import TlogWriter
from sitl.wire.transport import BytePipe, UdpTransport


def _recv_all(t: UdpTransport, want: int, timeout: float = 5.0):
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < want and time.monotonic() < deadline:
        got += t.receive()
        time.sleep(0.005)
    return got


def test_udp_sends_first_to_default_remote_then_keeps_the_first_latched_source():
    first = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    first.bind(("127.0.0.1", 0))
    other.bind(("127.0.0.1", 0))
    first.settimeout(5)
    other.settimeout(0.3)
    t = UdpTransport(("127.0.0.1", 0), first.getsockname())
    try:
        t.send(b"hello")
        assert first.recvfrom(100)[0] == b"hello"
        other.sendto(b"x", t.local_address)
        (rx,) = _recv_all(t, 1)
        t.latch(rx.source)
        assert t.remote == other.getsockname()
        first.sendto(b"y", t.local_address)
        (rx,) = _recv_all(t, 1)
        t.latch(rx.source)  # already latched: stays
        t.send(b"after")
        assert other.recvfrom(100)[0] == b"after"
    finally:
        t.close()
        first.close()
        other.close()


def test_udp_receive_never_blocks_and_send_to_nobody_is_counted_not_raised():
    t = UdpTransport(("127.0.0.1", 0), ("127.0.0.1", 9))
    try:
        t0 = time.monotonic()
        assert t.receive() == []
        assert time.monotonic() - t0 < 1.0   # a blocking socket would wait here for ever; 1 s spares a starved CI
        for _ in range(5):
            t.send(b"z" * 10)
        t.receive()
        t.send(b"z" * 70000)  # too large for a datagram
        assert t.tx_errors >= 1
    finally:
        t.close()


def test_udp_bind_conflict_raises_oserror():
    a = UdpTransport(("127.0.0.1", 0), ("127.0.0.1", 9))
    try:
        with pytest.raises(OSError):
            UdpTransport(a.local_address, ("127.0.0.1", 9))
    finally:
        a.close()


def test_pipe_carries_bytes_both_ways_in_order():
    pipe = BytePipe("chaser")
    pipe.client_end.write(b"ab")
    pipe.client_end.write(b"cd")
    (rx,) = pipe.sitl_end.receive()
    assert rx.data == b"abcd" and rx.source is None
    assert pipe.sitl_end.receive() == []
    pipe.sitl_end.send(b"1")
    pipe.sitl_end.send(b"23")
    assert pipe.client_end.read() == b"123"
    assert pipe.client_end.read() == b""


def test_pipe_with_an_uplink_delay_hands_the_clients_bytes_over_that_long_after_they_were_written():
    now = [10.0]
    pipe = BytePipe("chaser", clock=lambda: now[0], uplink_delay_s=0.03)
    pipe.client_end.write(b"ab")
    now[0] = 10.01
    pipe.client_end.write(b"cd")
    now[0] = 10.025
    assert pipe.sitl_end.receive() == []          # a lockstep companion's setpoint still "being computed"
    now[0] = 10.03
    assert [r.data for r in pipe.sitl_end.receive()] == [b"ab"]
    now[0] = 10.05
    assert [r.data for r in pipe.sitl_end.receive()] == [b"cd"]
    pipe.sitl_end.send(b"telemetry")              # the downlink is not delayed
    assert pipe.client_end.read() == b"telemetry"


def test_pipe_uplink_delay_needs_a_clock_and_a_nonnegative_delay():
    with pytest.raises(ValueError, match="uplink_delay_s"):
        BytePipe("chaser", uplink_delay_s=0.03)
    with pytest.raises(ValueError, match="uplink_delay_s"):
        BytePipe("chaser", clock=lambda: 0.0, uplink_delay_s=-0.01)


def test_scheduler_keeps_exact_rates_on_a_coarse_poll_grid():
    s = StreamScheduler({0: 1.0, 30: 100.0, 32: 50.0})
    counts = {0: 0, 30: 0, 32: 0}
    for k in range(0, 1000):  # [0, 5) s polled every 5 ms
        for msg_id in s.due(k * 0.005):
            counts[msg_id] += 1
    assert counts == {0: 5, 30: 500, 32: 250}


def test_scheduler_skips_rather_than_bursts_after_a_stall():
    s = StreamScheduler({30: 100.0})
    s.due(0.0)
    assert s.due(1.0) == [30]
    assert s.due(1.001) == []
    assert s.due(1.0101) == [30]


def test_set_interval_semantics():
    s = StreamScheduler({30: 100.0})
    s.set_interval_us(30, -1, 0.0)
    assert s.interval_s(30) is None and s.due(1.0) == []
    s.set_interval_us(30, 0, 1.0)
    assert s.interval_s(30) == pytest.approx(0.01)
    s.set_interval_us(24, 200_000, 1.0)
    assert s.interval_s(24) == pytest.approx(0.2)
    s.set_interval_us(24, 0, 1.0)  # no default for it: back to off
    assert s.interval_s(24) is None


def test_tlog_frames_carry_big_endian_microsecond_stamps(tmp_path):
    w = TlogWriter(tmp_path / "x.tlog")
    w.write(1_500_000, b"\xfdabc")
    w.write(2_000_000, b"\xfdde")
    w.close()
    w.write(3, b"late")  # after close: ignored, no exception
    data = (tmp_path / "x.tlog").read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == 1_500_000 and data[8:12] == b"\xfdabc"
    assert struct.unpack(">Q", data[12:20])[0] == 2_000_000 and data[20:] == b"\xfdde"


def test_pipe_hold_keeps_what_the_client_writes_next_until_the_hold_ends_and_keeps_the_order():
    now = [10.0]
    pipe = BytePipe("chaser", clock=lambda: now[0])
    pipe.client_end.write(b"before")              # written before the replan: at once
    pipe.client_end.hold_for(0.03)                # a replan of 30 ms has just been spent
    assert [r.data for r in pipe.sitl_end.receive()] == [b"before"]
    now[0] = 10.02
    pipe.client_end.write(b"during")              # the next sample's answer waits for the replan's end
    assert pipe.sitl_end.receive() == []
    now[0] = 10.03
    assert [r.data for r in pipe.sitl_end.receive()] == [b"during"]
    now[0] = 10.04
    pipe.client_end.write(b"after")               # the hold has ended: at once again
    assert [r.data for r in pipe.sitl_end.receive()] == [b"after"]
    # a shorter hold inside a longer one does not let later bytes overtake earlier ones
    pipe.client_end.hold_for(0.05)
    pipe.client_end.write(b"x")
    pipe.client_end.hold_for(0.01)
    pipe.client_end.write(b"y")
    now[0] = 10.08
    assert pipe.sitl_end.receive() == []
    now[0] = 10.09
    assert [r.data for r in pipe.sitl_end.receive()] == [b"xy"]


def test_pipe_hold_needs_a_clock_and_a_finite_nonnegative_time():
    with pytest.raises(ValueError, match="clock"):
        BytePipe("chaser").client_end.hold_for(0.03)
    pipe = BytePipe("chaser", clock=lambda: 0.0)
    for bad in (-0.01, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="hold"):
            pipe.client_end.hold_for(bad)
