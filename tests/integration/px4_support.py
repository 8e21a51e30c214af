"""Shared rules for tests that run real PX4 SITL processes (``@pytest.mark.px4``).

- No PX4 build: skip with the reason, except under ``CI=true``, where a missing PX4 is a failure (CI must run
  these, so a broken setup may not turn them into silent skips).
- PX4's ports are fixed per instance (TCP 4560+n, UDP 14580+n, 18570+n): a test may only use instances no other
  PX4 on the machine uses, so it checks those ports first and skips (CI: fails) when one is taken.
- After each test no PX4 it started may be left: :func:`px4_processes_under` finds them by their working folder.
"""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

import time

import pytest

from sitl.flight.px4.process import Px4NotFoundError, resolve_build_dir


def _unusable(reason: str) -> None:
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true: PX4 tests must run: {reason}")
    pytest.skip(reason)


def require_px4() -> Path:
    """The PX4 build the tests use (same rules as dock-sitl), or skip / fail as described above."""
    try:
        return resolve_build_dir(None)
    except Px4NotFoundError as exc:
        _unusable(str(exc))
        raise  # unreachable


def require_free_instances(*instances: int) -> None:
    """Skip (CI: fail) unless PX4's ports of every instance are free on loopback."""
    for n in instances:
        for kind, port in ((socket.SOCK_STREAM, 4560 + n), (socket.SOCK_DGRAM, 14580 + n),
                           (socket.SOCK_DGRAM, 18570 + n), (socket.SOCK_DGRAM, 14540 + n)):
            s = socket.socket(socket.AF_INET, kind)
            if kind == socket.SOCK_STREAM:   # as the bridge binds: a previous run's TIME_WAIT does not block it
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(("127.0.0.1", port))
                if kind == socket.SOCK_STREAM:
                    s.listen(1)
            except OSError:
                _unusable(f"PX4 instance {n}'s port {port} is in use (another PX4 or simulator is running)")
            finally:
                s.close()


def px4_processes_under(folder: Path) -> list[str]:
    """Command lines of running PX4 processes whose working folder is under ``folder``."""
    out = subprocess.run(["pgrep", "-af", "px4-sitl/bin/px4|bin/px4 -d"], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if str(folder) in line]


@pytest.fixture
def px4_free(tmp_path):
    """PX4 instances 0 and 1 usable (else skip / fail as above); afterwards none of the test's PX4s left."""
    require_px4()
    require_free_instances(0, 1)
    yield
    deadline = time.monotonic() + 15
    while px4_processes_under(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert px4_processes_under(tmp_path) == [], "a PX4 process outlived the test"
