"""The wire side's settings: ports, remotes and telemetry rates (PROTOCOL.md defaults), validated with pydantic.

These are not paper numbers: they are PX4 SITL's port layout and stream rates, so they have defaults here and the
CLI overrides them. ``SitlWireConfig.from_table`` reads the ``[sitl.wire]`` sub-table (kept opaque by
``sitl.config.SitlParams.wire``); CLI flags win over it, it wins over these defaults.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from sitl.wire.codec import mavlink2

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
    """The wire's ports, remotes, stream rates and signing, validated (``[sitl.wire]`` + CLI flags)."""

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
    # Lockstep only: every frame of the chaser companion reaches the vehicle this long after it wrote them, s. A
    # constant transport delay; it over-delays the companion's compute time, which real time spends only after a
    # replan (lockstep_replan_compute_s models that). Kept to reproduce the lockstep before it
    # (configs/campaigns/realistic_plant.toml, "every frame held 30 ms"). The target's link is not delayed. 0 = off.
    lockstep_command_delay_s: float = Field(default=0.0, ge=0, le=0.5)
    # Lockstep only: each replan costs the chaser companion this long of vehicle time. A real-time companion answers
    # every position sample at once from its current plan and replans after answering (offboard/app/companion.py),
    # so only the samples that arrive while it replans wait, until the replan is done; the vehicle flies the old
    # command meanwhile. In lockstep the frames the companion writes that long after a replan are held until then
    # (experiments/lockstep.py). 0 = off (the paper's profile).
    lockstep_replan_compute_s: float = Field(default=0.0, ge=0, le=0.5)
    # MAVLink 2 signing on the offboard (companion) links: 64 hex characters or a passphrase (SHA-256).
    # Default: the companion's own ``link.signing_key`` from the same config file, so both ends agree.
    signing_key: str | None = None
    offboard_streams_hz: dict[int, float] = Field(default_factory=lambda: dict(OFFBOARD_STREAMS_HZ))
    gcs_streams_hz: dict[int, float] = Field(default_factory=lambda: dict(GCS_STREAMS_HZ))

    @field_validator("offboard_streams_hz", "gcs_streams_hz", mode="before")
    @classmethod
    def _streams_by_name(cls, value: Any, info: Any) -> Any:
        """A table names streams by message (``ATTITUDE = 100``) and overrides only those; 0 turns one off."""
        if not isinstance(value, dict):
            return value
        defaults = OFFBOARD_STREAMS_HZ if info.field_name == "offboard_streams_hz" else GCS_STREAMS_HZ
        out: dict[int, float] = dict(defaults)
        for key, rate in value.items():
            if isinstance(key, str) and not key.isdigit():
                msg_id = getattr(M, f"MAVLINK_MSG_ID_{key.upper()}", None)
                if msg_id is None:
                    raise ValueError(f"unknown MAVLink message {key!r}")
            else:
                msg_id = int(key)
            if not isinstance(rate, (int, float)) or rate < 0 or rate > 1000:
                raise ValueError(f"{key}: rate must be 0..1000 Hz")
            out[msg_id] = float(rate)
        return {k: v for k, v in out.items() if v > 0}

    @classmethod
    def from_config(cls, cfg: Any, **overrides: Any) -> "SitlWireConfig":
        """From a loaded SitlConfig: ``[sitl.wire]``, the signing key falling back to ``[link] signing_key``."""
        table = dict(cfg.sitl.wire)
        link_key = (cfg.link or {}).get("signing_key")
        if table.get("signing_key") is None and link_key:
            table["signing_key"] = link_key
        return cls.from_table(table, str(getattr(cfg, "source_path", "<config>")), **overrides)

    @property
    def signing_secret(self) -> bytes | None:
        from sitl.wire.codec import signing_secret

        return signing_secret(self.signing_key) if self.signing_key else None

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
