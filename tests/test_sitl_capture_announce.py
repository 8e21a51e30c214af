"""The SITL keeps announcing the capture latch (a lost STATUSTEXT must not hide it from the companion)."""

import os
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from experiments.lockstep import LockstepTrial  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_capture_is_announced_again_every_second_while_latched(tmp_path):
    result = LockstepTrial(CONFIGS / "paper.toml", 2, tmp_path, after_capture_s=3.2).run()
    assert result.docked
    log = mavutil.mavlink_connection(str(tmp_path / "sitl" / "chaser_offboard.tlog"))
    texts = []
    while (msg := log.recv_match(type="STATUSTEXT")) is not None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        if "captured" in text.lower():
            texts.append(text)
    assert len(texts) >= 3, texts  # the event itself plus one repeat a second
