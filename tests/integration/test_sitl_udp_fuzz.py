"""10,000 random, truncated and bit-flipped datagrams at a flying dock-sitl: nothing escapes, Hold holds."""

from __future__ import annotations

import os
import socket
import time

import numpy as np
import pytest

from sitl_udp_harness import M, Client, consecutive_free_udp_ports, start_sitl

pytestmark = pytest.mark.integration

HOLD = 0x03040000
N_DATAGRAMS = 10_000


def valid_frames(client: Client) -> list[bytes]:
    """Real frames a companion would send, packed by pymavlink (they are what gets truncated and bit-flipped)."""
    mav = client.conn.mav
    msgs = [
        mav.set_attitude_target_encode(0, 1, 1, 7, [0.7071, 0.0, 0.3, 0.7071], 0, 0, 0, 0.9),
        mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 129, 6, 0, 0, 0, 0, 0),
        mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
        mav.command_long_encode(1, 1, M.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0),
        mav.param_request_list_encode(1, 1),
    ]
    return [bytes(m.pack(mav)) for m in msgs]


def make_garbage(rng: np.random.Generator, frames: list[bytes], n: int) -> list[bytes]:
    out = []
    for k in range(n):
        kind = k % 3
        if kind == 0:  # random bytes, a third of them starting with a MAVLink 2 magic byte
            data = bytearray(rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8).tobytes())
            if k % 9 == 0:
                data[0] = 0xFD
        elif kind == 1:  # a real frame cut short
            f = frames[k % len(frames)]
            data = bytearray(f[: int(rng.integers(1, len(f)))])
        else:  # a real frame with 1..3 bits flipped (X.25 CRC catches every odd and every 2-bit error)
            data = bytearray(frames[k % len(frames)])
            for bit in rng.choice(len(data) * 8, size=int(rng.integers(1, 4)), replace=False):
                data[bit // 8] ^= 1 << (bit % 8)
        out.append(bytes(data))
    return out


@pytest.fixture
def sitl_with_gcs(tmp_path):
    a, b = consecutive_free_udp_ports()
    remote_base = a.getsockname()[1]
    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_sock.bind(("127.0.0.1", 0))
    chaser, target = Client(a, 1), Client(b, 2)
    proc = start_sitl(tmp_path, remote_base, gcs_remote=gcs_sock.getsockname()[1])
    try:
        yield proc, chaser
    finally:
        proc.stop()
        chaser.close()
        target.close()
        gcs_sock.close()


def test_garbage_datagrams_are_dropped_counted_and_the_vehicle_keeps_hold(sitl_with_gcs):
    proc, chaser = sitl_with_gcs
    start = chaser.recv("LOCAL_POSITION_NED", 15)
    assert start is not None
    # The companion talks first, so its address is latched; the junk then comes from another port.
    chaser.send(chaser.conn.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    rng = np.random.default_rng(int.from_bytes(os.urandom(4), "little"))
    garbage = make_garbage(rng, valid_frames(chaser), N_DATAGRAMS)
    targets = [("127.0.0.1", proc.port("chaser", "offboard")), ("127.0.0.1", proc.port("chaser", "gcs"))]
    sent = {t: 0 for t in targets}
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k, data in enumerate(garbage):
            dest = targets[k % 2]
            junk.sendto(data, dest)
            sent[dest] += 1
            if k % 200 == 199:
                time.sleep(0.02)  # ~10k datagrams/s at most: a flood, not a kernel-buffer overflow test
        # Even a valid packet from another port does not move the latched remote (PX4 latches once).
        junk.sendto(valid_frames(chaser)[4], targets[0])
        junk.settimeout(1.0)
        with pytest.raises(socket.timeout):
            junk.recvfrom(4096)
    finally:
        junk.close()
    time.sleep(0.5)
    # Still flying its Hold, still armed, telemetry still comes to the latched companion address.
    for _ in range(3):
        hb = chaser.recv("HEARTBEAT", 5)
        assert hb is not None
        assert hb.custom_mode == HOLD and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    now = chaser.recv("LOCAL_POSITION_NED", 5)
    assert now is not None
    drift = np.linalg.norm([now.x - start.x, now.y - start.y, now.z - start.z])
    assert drift < 0.3
    assert proc.proc.poll() is None

    assert proc.stop() == 0
    assert proc.stats is not None
    links = {entry["name"]: entry for entry in proc.stats["links"]}
    for name, dest in (("chaser/offboard", targets[0]), ("chaser/gcs", targets[1])):
        entry = links[name]
        assert entry["rx_errors"] == 0
        assert entry["rx_bad"] >= sent[dest]  # every junk datagram yields at least one counted bad piece
        assert entry["rx_ok"] <= 2  # the companion's and the late heartbeat; no corrupted frame decoded as valid
    stderr = proc.stderr_text()
    assert "Traceback" not in stderr
    assert "rx_bad=" in stderr  # reported at shutdown
