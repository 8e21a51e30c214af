"""Byte transports under the MAVLink endpoints: UDP as PX4 SITL lays it out, and an in-memory pipe for lockstep.

Both give the endpoint the same three operations: ``receive()`` (everything that arrived since the last call,
never blocking), ``send(frame)`` and ``latch(source)`` (called by the endpoint once a packet from ``source``
decoded as valid MAVLink: PX4 learns its remote from the first valid packet and then keeps it, so junk from
another port never moves it).
"""

from __future__ import annotations

import errno
import logging
import math
import socket
from collections import deque
from dataclasses import dataclass
from typing import Callable, Protocol

log = logging.getLogger(__name__)

Address = tuple[str, int]


@dataclass(frozen=True)
class Received:
    data: bytes
    source: Address | None


class Transport(Protocol):
    """Bytes in and out of one channel (UDP socket or in-memory pipe); knows nothing of MAVLink."""

    datagram_mode: bool

    def receive(self) -> list[Received]: ...

    def send(self, frame: bytes) -> None: ...

    def latch(self, source: Address | None) -> None: ...

    def describe(self) -> str: ...

    def fileno(self) -> int | None: ...

    def close(self) -> None: ...


class UdpTransport:
    """Non-blocking UDP socket bound to ``bind``; sends to ``default_remote`` until a valid packet latches one."""

    datagram_mode = True
    _MAX_DATAGRAMS_PER_POLL = 512  # bound the work of one poll under a flood; the rest waits for the next poll

    def __init__(self, bind: Address, default_remote: Address) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind(bind)
        except OSError:
            sock.close()
            raise
        self._sock = sock
        self.local_address: Address = sock.getsockname()
        self.remote: Address = default_remote
        self.latched = False
        self.tx_errors = 0
        self._last_tx_error: int | None = None

    def fileno(self) -> int | None:
        return self._sock.fileno() if self._sock.fileno() >= 0 else None

    def receive(self) -> list[Received]:
        out: list[Received] = []
        for _ in range(self._MAX_DATAGRAMS_PER_POLL):
            try:
                data, source = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                # ICMP port-unreachable from an earlier send shows up here on some systems: not fatal.
                if exc.errno not in (errno.ECONNREFUSED, errno.ECONNRESET):
                    log.warning("udp %s: receive error: %s", self.local_address, exc)
                continue
            out.append(Received(data, (source[0], source[1])))
        return out

    def latch(self, source: Address | None) -> None:
        if not self.latched and source is not None:
            self.latched = True
            if source != self.remote:
                log.info("udp %s: remote latched to %s:%d", self.describe(), source[0], source[1])
            self.remote = source

    def send(self, frame: bytes) -> None:
        try:
            self._sock.sendto(frame, self.remote)
        except OSError as exc:
            # Nobody listening yet, or a full buffer: a real autopilot keeps flying; count and log once per kind.
            self.tx_errors += 1
            if exc.errno != self._last_tx_error:
                self._last_tx_error = exc.errno
                log.info("udp %s: send to %s failed: %s", self.describe(), self.remote, exc)

    def describe(self) -> str:
        host, port = self.local_address
        return f"udp {host}:{port} -> {self.remote[0]}:{self.remote[1]}"

    def close(self) -> None:
        self._sock.close()


class BytePipe:
    """Two in-memory byte queues: the SITL's end (a Transport) and the client's end (``write`` / ``read``).

    With ``clock`` and ``uplink_delay_s`` > 0 the client's bytes reach the SITL that long (on ``clock``) after they
    were written (``[sitl.wire] lockstep_command_delay_s``). With ``clock``, :meth:`PipeClientEnd.hold_for` holds
    what the client writes next until a given time: a computation the client has just finished, which real time
    spends and a lockstep client, whose clock stops while it computes, does not (``lockstep_replan_compute_s``).
    Bytes reach the SITL in the order they were written.
    """

    def __init__(self, name: str, clock: Callable[[], float] | None = None, uplink_delay_s: float = 0.0) -> None:
        if not uplink_delay_s >= 0.0 or (uplink_delay_s > 0.0 and clock is None):
            raise ValueError(f"BytePipe {name}: uplink_delay_s {uplink_delay_s} needs a clock and must be >= 0")
        self.name = name
        self._to_sitl: deque[bytes] = deque()
        self._to_client: deque[bytes] = deque()
        self._clock = clock
        self.uplink_delay_s = float(uplink_delay_s)
        self._delayed: deque[tuple[float, bytes]] = deque()   # (due time, bytes), in order of writing
        self._held_until = -math.inf   # clock time before which nothing the client writes from now on is handed over
        self.sitl_end = _PipeSitlEnd(self)
        self.client_end = PipeClientEnd(self)

    def _from_client(self, data: bytes) -> None:
        if self.uplink_delay_s <= 0.0 and not self._delayed and self._held_until == -math.inf:
            self._to_sitl.append(data)
            return
        now = self._clock()  # type: ignore[misc]
        # dues never decrease (the hold only grows), so the queue stays in the order of writing
        due = max(now + self.uplink_delay_s, self._held_until)
        if due > now + 1e-9 or self._delayed:
            self._delayed.append((due, data))
        else:
            self._to_sitl.append(data)

    def _hold_for(self, seconds: float) -> None:
        if self._clock is None:
            raise ValueError(f"BytePipe {self.name}: holding the client's bytes needs a clock")
        if not (math.isfinite(seconds) and seconds >= 0.0):
            raise ValueError(f"BytePipe {self.name}: hold of {seconds} s must be finite and >= 0")
        self._held_until = max(self._held_until, self._clock() + seconds)

    def _release_due(self) -> None:
        if not self._delayed:
            return
        now = self._clock() + 1e-9  # type: ignore[misc]
        while self._delayed and self._delayed[0][0] <= now:
            self._to_sitl.append(self._delayed.popleft()[1])


class PipeClientEnd:
    """What a lockstep client holds: real MAVLink frames in and out."""

    def __init__(self, pipe: BytePipe) -> None:
        self._pipe = pipe

    def write(self, data: bytes) -> None:
        if data:
            self._pipe._from_client(bytes(data))

    def hold_for(self, seconds: float) -> None:
        """What is written from now on reaches the SITL no sooner than ``seconds`` of the pipe's clock from now."""
        self._pipe._hold_for(seconds)

    def read(self) -> bytes:
        q = self._pipe._to_client
        out = b"".join(q)
        q.clear()
        return out


class _PipeSitlEnd:
    datagram_mode = False  # a byte stream: a frame split across writes is still one frame

    def __init__(self, pipe: BytePipe) -> None:
        self._pipe = pipe

    def receive(self) -> list[Received]:
        self._pipe._release_due()
        q = self._pipe._to_sitl
        if not q:
            return []
        data = b"".join(q)
        q.clear()
        return [Received(data, None)]

    def send(self, frame: bytes) -> None:
        self._pipe._to_client.append(frame)

    def latch(self, source: Address | None) -> None:
        pass

    def describe(self) -> str:
        return f"pipe {self._pipe.name}"

    def fileno(self) -> int | None:
        return None

    def close(self) -> None:
        pass
