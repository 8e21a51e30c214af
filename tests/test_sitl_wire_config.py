"""[sitl.wire]: PX4 port layout and stream rates, validated; CLI values win over the table."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl.config import load_sitl_config
from sitl.runtime_config import OFFBOARD_STREAMS_HZ, SitlWireConfig, mavlink2

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


def test_paper_config_has_px4_port_layout():
    wire = SitlWireConfig.from_table(load_sitl_config(CONFIG).sitl.wire)
    assert (wire.offboard_bind_base_port, wire.offboard_remote_base_port) == (14580, 14540)
    assert (wire.gcs_bind_base_port, wire.gcs_remote_port) == (18570, 14550)
    assert wire.offboard_streams_hz == OFFBOARD_STREAMS_HZ


def test_stream_rates_override_by_message_name_and_zero_turns_off():
    wire = SitlWireConfig.from_table({"offboard_streams_hz": {"ATTITUDE": 50, "gps_raw_int": 0}})
    assert wire.offboard_streams_hz[mavlink2.MAVLINK_MSG_ID_ATTITUDE] == 50.0
    assert mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT not in wire.offboard_streams_hz
    assert wire.offboard_streams_hz[mavlink2.MAVLINK_MSG_ID_HEARTBEAT] == 1.0


def test_cli_overrides_win_and_none_means_not_given():
    wire = SitlWireConfig.from_table({"gcs_remote_port": 15000}, offboard_bind_base_port=0, gcs_remote_port=None)
    assert wire.offboard_bind_base_port == 0 and wire.gcs_remote_port == 15000


@pytest.mark.parametrize(
    "table, key",
    [
        ({"offboard_streams_hz": {"NOT_A_MESSAGE": 5}}, "offboard_streams_hz"),
        ({"gcs_remote_port": 70000}, "gcs_remote_port"),
        ({"chunk_steps": 0}, "chunk_steps"),
        ({"lockstep_command_delay_s": -0.01}, "lockstep_command_delay_s"),
        ({"lockstep_replan_compute_s": -0.01}, "lockstep_replan_compute_s"),
        ({"lockstep_replan_compute_s": 0.6}, "lockstep_replan_compute_s"),
        ({"ports": 1}, "ports"),
    ],
)
def test_bad_wire_table_is_an_error_naming_file_and_key(table, key):
    with pytest.raises(ValueError, match=rf"x\.toml: sitl\.wire\.{key}"):
        SitlWireConfig.from_table(table, "x.toml")
