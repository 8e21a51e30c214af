"""`dock-characterise`: identify the autopilot on the other end of a MAVLink link (roll/pitch and thrust lags,
hover thrust, attitude-loop dead time) and write a config overlay the companion reads with ``--config``.

Fly it at a safe altitude with a geofence: it takes OFFBOARD, holds, and makes small roll, pitch and thrust steps.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from offboard.app.process import add_common_arguments, emit, start_process


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dock-characterise", description=__doc__)
    add_common_arguments(parser)
    parser.add_argument("--connection", default="udpin:127.0.0.1:14540",
                        help="pymavlink connection string to the autopilot (default: udpin:127.0.0.1:14540)")
    parser.add_argument("--vehicle", default="chaser", choices=("chaser", "target"),
                        help="which vehicle of the config this autopilot is (its sysid and hover thrust)")
    parser.add_argument("--out", type=Path, default=Path("characterised.toml"), help="config overlay to write")
    parser.add_argument("--timeout", type=float, default=120.0)
    return parser


def main(argv: list[str] | None = None) -> int:
    started = start_process(build_parser(), argv)
    args, cfg = started.args, started.cfg

    from offboard.app.characterise import CharacteriseSettings, run_on_link, write_overlay
    from offboard.app.preflight import PreflightSettings
    from offboard.link.vehicle_link import VehicleLink

    v = getattr(cfg.vehicles, args.vehicle)
    settings = CharacteriseSettings(hover_guess=v.hover_thrust, gravity=cfg.world.gravity)
    with VehicleLink(args.connection, cfg.link.source_system, cfg.link.source_component, v.sysid,
                     signing_key=cfg.link.signing_key) as link:
        # A vehicle found disarmed on the ground (PX4 boots there) is first flown to the scenario's start pose; it
        # stays in OFFBOARD there, so the steps' setpoints take over without a Hold in between (whose late mode
        # report would read as "left OFFBOARD").
        char = run_on_link(link, settings, started.stop, timeout_s=args.timeout,
                           preflight=PreflightSettings.for_vehicle(cfg, args.vehicle, hold_on_handover=False))
    if char.reason:
        emit("RESULT", {"ok": False, "reason": char.reason})
        return 1
    ident = char.identify()
    write_overlay(args.out, args.config, ident, args.vehicle, source=f"--connection {args.connection}")
    result = {
        "ok": True, "overlay": str(args.out), "hover_thrust": ident.hover_thrust,
        "tau_rp_s": ident.tau_rp.tau, "tau_rp_delay_s": ident.tau_rp.delay,
        "tau_rp_rms_deg": math.degrees(ident.tau_rp.rms), "tau_t_s": ident.tau_t.tau,
        "tau_t_delay_s": ident.tau_t.delay, "tau_t_rms_mps": ident.tau_t.rms,
        "tau_t_behind_dead_time_s": ident.tau_t_dead_time.tau, "tau_t_dead_time_s": ident.tau_t_dead_time.delay,
        "vertical_drag_per_mass": ident.vertical_drag_per_mass,
    }
    emit("RESULT", result)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
