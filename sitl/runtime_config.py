"""The wire side's settings: ports, remotes and telemetry rates (PROTOCOL.md defaults), validated with pydantic.

These are not paper numbers: they are PX4 SITL's port layout and stream rates, so they have defaults here and the
CLI overrides them. ``SitlWireConfig.from_table`` reads an optional ``wire`` sub-table of ``[sitl]`` (plain dict)
once the physics side's ``SitlParams`` accepts it; until then the defaults and CLI flags are the only source.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from sitl.mavlink_codec import mavlink2

M = mavlink2

OFFBOARD_STREAMS_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
}

# PX4's "normal" GCS profile is lighter than the onboard one.
GCS_STREAMS_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
}


class SitlWireConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    bind_address: str = "127.0.0.1"
    # Per vehicle instance i (chaser 0, target 1): port = base + i. Base 0 = ephemeral ports (tests).
    offboard_bind_base_port: int = Field(default=14580, ge=0, le=65535)
    offboard_remote_host: str = "127.0.0.1"
    offboard_remote_base_port: int = Field(default=14540, ge=1, le=65535)
    gcs_enabled: bool = True
    gcs_bind_base_port: int = Field(default=18570, ge=0, le=65535)
    gcs_remote_host: str = "127.0.0.1"
    gcs_remote_port: int = Field(default=14550, ge=1, le=65535)
    # Physics steps per socket poll / telemetry tick: 5 ms at 1 kHz keeps 100 Hz ATTITUDE exact.
    chunk_steps: int = Field(default=5, ge=1, le=50)
    offboard_streams_hz: dict[int, float] = Field(default_factory=lambda: dict(OFFBOARD_STREAMS_HZ))
    gcs_streams_hz: dict[int, float] = Field(default_factory=lambda: dict(GCS_STREAMS_HZ))

    @classmethod
    def from_table(cls, table: dict[str, Any] | None, source: str = "<config>", **overrides: Any) -> "SitlWireConfig":
        data = dict(table or {})
        data.update({k: v for k, v in overrides.items() if v is not None})
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            lines = [
                f"{source}: sitl.wire.{'.'.join(str(p) for p in err['loc'])}: {err['msg']}" for err in exc.errors()
            ]
            raise ValueError("\n".join(lines)) from None
