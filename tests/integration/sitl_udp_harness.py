"""Test harness: a real `dock-sitl` process on free loopback ports and real pymavlink clients (mavutil udpin).

The clients bind first (two consecutive free ports, like PX4's 14540/14541), so the SITL's "send first to
14540+i" behaviour is what connects them. Every wait is on a condition with a generous timeout.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "paper.toml"
M = mavutil.mavlink


def consecutive_free_udp_ports() -> tuple[socket.socket, socket.socket]:
    for _ in range(100):
        a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        a.bind(("127.0.0.1", 0))
        port = a.getsockname()[1]
        b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            b.bind(("127.0.0.1", port + 1))
        except OSError:
            a.close()
            b.close()
            continue
        return a, b
    raise RuntimeError("no two consecutive free UDP ports")


@dataclass
class SitlProcess:
    proc: subprocess.Popen
    ready: dict[str, Any]
    lines: "queue.Queue[tuple[str, Any]]"
    events: list[dict[str, Any]] = field(default_factory=list)
    stats: dict[str, Any] | None = None
    stderr_path: Path | None = None

    def port(self, vehicle: str, link: str = "offboard") -> int:
        return int(self.ready["vehicles"][vehicle][f"{link}_port"])

    def wait_event(self, pred: Callable[[dict[str, Any]], bool], timeout: float) -> dict[str, Any] | None:
        deadline = time.monotonic() + timeout
        for ev in self.events:
            if pred(ev):
                return ev
        while time.monotonic() < deadline:
            self._drain(0.05)
            for ev in self.events:
                if pred(ev):
                    return ev
        return None

    def _drain(self, timeout: float) -> None:
        try:
            tag, payload = self.lines.get(timeout=timeout)
        except queue.Empty:
            return
        while True:
            if tag == "EVENT":
                self.events.append(payload)
            elif tag == "STATS":
                self.stats = payload
            try:
                tag, payload = self.lines.get_nowait()
            except queue.Empty:
                return

    def stop(self, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while self.stats is None and time.monotonic() < deadline:
            self._drain(0.1)
            if self.lines.empty() and self.proc.poll() is not None and self.stats is None:
                self._drain(0.2)
                break
        return rc

    def stderr_text(self) -> str:
        return self.stderr_path.read_text() if self.stderr_path and self.stderr_path.exists() else ""


def start_sitl(tmp: Path, remote_base: int, *extra: str, gcs_remote: int | None = None) -> SitlProcess:
    cmd = [
        sys.executable, "-m", "sitl.cli",
        "--config", str(CONFIG), "--seed", "1", "--speed-factor", "1",
        "--run-dir", str(tmp / "run"),
        "--offboard-bind-base-port", "0", "--offboard-remote-base-port", str(remote_base),
        "--gcs-bind-base-port", "0",
    ]
    if gcs_remote is not None:
        cmd += ["--gcs-remote-port", str(gcs_remote)]
    else:
        cmd += ["--no-gcs"]
    cmd += list(extra)
    return launch_sitl(cmd, tmp / "sitl.stderr")


def launch_sitl(cmd: list[str], stderr_path: Path, ready_timeout_s: float = 90.0) -> SitlProcess:
    """Start ``dock-sitl`` (``cmd``), read its stdout lines in a thread, return once it printed READY."""
    err = stderr_path.open("w")
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=err, text=True, bufsize=1,
                            start_new_session=True)
    err.close()
    lines: queue.Queue = queue.Queue()

    def reader() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            tag, _, rest = line.strip().partition(" ")
            try:
                lines.put((tag, json.loads(rest) if rest else None))
            except json.JSONDecodeError:
                lines.put((tag, rest))

    threading.Thread(target=reader, daemon=True).start()
    sp = SitlProcess(proc, {}, lines, stderr_path=stderr_path)
    deadline = time.monotonic() + ready_timeout_s
    while time.monotonic() < deadline:
        try:
            tag, payload = lines.get(timeout=0.2)
        except queue.Empty:
            if proc.poll() is not None:
                raise RuntimeError(f"dock-sitl exited early ({proc.returncode}): {sp.stderr_text()[-2000:]}")
            continue
        if tag == "READY":
            sp.ready = payload
            return sp
        if tag == "EVENT":
            sp.events.append(payload)
    sp.stop()
    raise RuntimeError(f"dock-sitl not ready in time: {sp.stderr_text()[-2000:]}")


class Client:
    """A pymavlink ground-side connection on an already-bound port (the SITL sends to it first).

    A reader thread drains the socket all the time, as a real ground station does: a test that pauses must not
    let the kernel's UDP buffer overflow and silently drop the one COMMAND_ACK it then waits for.
    """

    def __init__(self, sock: socket.socket, target_system: int) -> None:
        port = sock.getsockname()[1]
        sock.close()  # mavutil binds the same port at once; the pair was reserved only to find it free
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=245, source_component=191
        )
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.target_system = target_system
        self.port = port
        self._lock = threading.Lock()
        self.statustexts: list[str] = []
        self._inbox: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, daemon=True)
        self._reader.start()

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except Exception:  # socket closed under us at shutdown
                if self._stop.is_set():
                    return
                raise
            if msg is not None:
                self._inbox.put(msg)

    def get_nowait(self) -> Any:
        try:
            return self._inbox.get_nowait()
        except queue.Empty:
            return None

    def send(self, msg: Any) -> None:
        with self._lock:
            self.conn.mav.send(msg)

    def recv(self, types: str | list[str] | None, timeout: float, cond: Callable[[Any], bool] | None = None) -> Any:
        deadline = time.monotonic() + timeout
        wanted = [types] if isinstance(types, str) else types
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self._inbox.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            t = msg.get_type()
            if t == "STATUSTEXT":
                self.statustexts.append(msg.text)
            if msg.get_srcSystem() != self.target_system:
                continue
            if (wanted is None or t in wanted) and (cond is None or cond(msg)):
                return msg

    def command(self, command: int, *params: float, timeout: float = 10.0) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.conn.mav.command_long_encode(self.target_system, 1, command, 0, *p))
        return self.recv("COMMAND_ACK", timeout, lambda m: m.command == command)

    def set_mode(self, main: int, sub: int = 0, timeout: float = 10.0) -> Any:
        """The last COMMAND_ACK: a refused OFFBOARD is acked twice, ACCEPTED then TEMPORARILY_REJECTED, as by PX4."""
        ack = self.command(M.MAV_CMD_DO_SET_MODE, 129, main, sub, timeout=timeout)
        while ack is not None and ack.result == M.MAV_RESULT_ACCEPTED:
            again = self.recv("COMMAND_ACK", 0.3, lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
            if again is None:
                break
            ack = again
        return ack

    def setpoint(self, q: list[float], thrust: float, type_mask: int = 7) -> None:
        self.send(self.conn.mav.set_attitude_target_encode(0, self.target_system, 1, type_mask, q, 0, 0, 0, thrust))

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2)
        self.conn.close()


class SetpointStreamer:
    """Sends SET_ATTITUDE_TARGET at a fixed rate from a thread until stopped; the setpoint can be changed."""

    def __init__(self, client: Client, q: list[float], thrust: float, type_mask: int = 7, rate_hz: float = 20.0):
        self.client = client
        self.q, self.thrust, self.type_mask = list(q), thrust, type_mask
        self.period = 1.0 / rate_hz
        self._stop = threading.Event()
        self.last_send_wall = 0.0
        self.sent = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "SetpointStreamer":
        self._thread.start()
        return self

    def _run(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            self.client.setpoint(self.q, self.thrust, self.type_mask)
            self.sent += 1
            self.last_send_wall = time.monotonic()
            nxt += self.period
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
