"""The emulated flight controller measured against real PX4, same airframe, same commands (issue 11 item 5).

``python -m experiments.autopilot_compare --autopilot emulated|px4 --out FILE.json`` starts ``dock-sitl`` (the
emulated flight controller, or PX4 SITL processes flying the MuJoCo world) and talks to the chaser's autopilot
only over its offboard MAVLink link, as a companion would (offboard/link), in real time:

1. **boot**: what the autopilot says unasked for ``boot_window_s`` after its first heartbeat (message names and
   rates), its HEARTBEAT (autopilot, type, mode, armed) and landed state;
2. (with ``--offboard-on-ground``) **OFFBOARD without setpoints** at boot: the COMMAND_ACK of DO_SET_MODE OFFBOARD;
3. **preflight**: the mode sequence of arm, takeoff and the flight to the start pose (offboard/app/preflight.py)
   when the vehicle is found on the ground; nothing when it is found flying;
4. **identification**: the attitude step and thrust responses (``dock-characterise``'s steps and fits,
   offboard/app/characterise.py): tau_rp and its dead time, tau_t, hover thrust, with the fit errors;
5. **OFFBOARD entry**: hover setpoints streamed, then DO_SET_MODE OFFBOARD: the ack and the vehicle time until the
   HEARTBEAT (asked for every 40 ms) shows OFFBOARD;
6. **OFFBOARD loss**: the setpoints stop; HEARTBEAT asked for every 40 ms (MAV_CMD_REQUEST_MESSAGE): the vehicle
   time from the last setpoint to the first mode that is not OFFBOARD, that mode, and the modes of the next
   ``after_loss_s``;
7. **OFFBOARD without setpoints** (unless asked at boot): the COMMAND_ACK of DO_SET_MODE OFFBOARD, in the air, with
   no setpoint stream since the loss.

``--compare A.json B.json`` prints the two side by side as a markdown table (docs/autopilot_differences.md).
PX4 instances own fixed ports: run one PX4 measurement at a time.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from experiments.orchestration.demo import (PX4_OFFBOARD_BASE, DemoOptions, pick_ports, px4_sitl_argv,
                                            require_px4_build, sitl_argv)
from experiments.orchestration.supervisor import Supervisor
from offboard.app.characterise import STREAMS_HZ, CharacteriseRun, CharacteriseSettings
from offboard.app.preflight import Preflight, PreflightSettings
from offboard.config import OffboardConfig, load_offboard_config
from offboard.link.frames import attitude_from_tilt
from offboard.link.session import VehicleSession
from offboard.link.telemetry import CommandAck, LocalPosition
from offboard.link.vehicle_link import VehicleLink

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "paper.toml"
CYCLE_S = 0.02
MAV_CMD_DO_SET_MODE = 176
MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
              5: "IN_PROGRESS", 6: "CANCELLED"}


@dataclass
class Observation:
    autopilot: str
    heartbeat: dict[str, Any] = field(default_factory=dict)
    boot_messages_hz: dict[str, float] = field(default_factory=dict)
    offboard_without_setpoints: str = ""
    found: str = ""                                   # "on the ground, disarmed" | "flying, armed"
    preflight_modes: list[tuple[float, str]] = field(default_factory=list)
    identification: dict[str, float] = field(default_factory=dict)
    offboard_entry_ack: str = ""
    offboard_entry_s: float | None = None             # request -> HEARTBEAT in OFFBOARD, vehicle time
    loss_to_mode_change_s: float | None = None        # last setpoint -> first non-OFFBOARD mode, vehicle time
    mode_after_loss: str = ""
    modes_after_loss: list[tuple[float, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Clocked:
    """The link polled every cycle; the newest vehicle time and the mode changes (vehicle time, mode name)."""

    def __init__(self, link: VehicleLink, session: VehicleSession | None) -> None:
        self.link, self.session = link, session
        self.t: float | None = None
        self.mode: str | None = None
        self.modes: list[tuple[float, str]] = []
        self.acks: list[CommandAck] = []
        self.newest: LocalPosition | None = None

    def cycle(self) -> list[object]:
        items = self.session.step() if self.session is not None else self.link.poll()
        self.newest = None
        for item in items:
            if isinstance(item, LocalPosition):
                self.t, self.newest = item.time_boot_s, item
            elif isinstance(item, CommandAck):
                self.acks.append(item)
        status = self.link.status
        if status is not None and status.mode_name != self.mode:
            self.mode = status.mode_name
            self.modes.append((math.nan if self.t is None else round(self.t, 3), self.mode))
        time.sleep(CYCLE_S)
        return items

    def wait_ack(self, command: int, window_s: float = 1.5) -> str:
        """Every COMMAND_ACK of ``command`` within ``window_s`` (PX4 may send two, the last one counts) and the
        mode at the end of the window."""
        self.acks.clear()
        deadline = time.monotonic() + window_s
        while time.monotonic() < deadline:
            self.cycle()
        results = [MAV_RESULT.get(a.result, str(a.result)) for a in self.acks if a.command == command]
        mode = self.link.status.mode_name if self.link.status is not None else "?"
        return f"{' then '.join(results) or 'no answer'}; mode {mode}"


def _level(cfg: OffboardConfig) -> np.ndarray:
    return attitude_from_tilt(0.0, 0.0, math.radians(cfg.scenario.yaw_deg))


def observe(link: VehicleLink, cfg: OffboardConfig, autopilot: str, boot_window_s: float = 6.0,
            after_loss_s: float = 4.0, timeout_s: float = 240.0, offboard_on_ground: bool = False) -> Observation:
    """The sequence of the module docstring. ``offboard_on_ground``: ask OFFBOARD before any setpoint right after
    boot (step 2) instead of at the end (step 7): PX4 on the ground, disarmed, then stopped answering the
    simulator's lockstep steps in every try here (dock-sitl stops the run; see docs/autopilot_differences.md)."""
    obs = Observation(autopilot)
    deadline = time.monotonic() + timeout_s
    raw = _Clocked(link, None)
    last_hb = -math.inf
    while link.status is None:                        # 1. boot: first heartbeat
        if time.monotonic() > deadline:
            raise TimeoutError("no HEARTBEAT from the autopilot")
        if time.monotonic() - last_hb >= 1.0:
            link.send_heartbeat()
            last_hb = time.monotonic()
        raw.cycle()
    base = dict(link.message_counts)
    t0 = time.monotonic()
    while time.monotonic() - t0 < boot_window_s:
        if time.monotonic() - last_hb >= 1.0:
            link.send_heartbeat()
            last_hb = time.monotonic()
        raw.cycle()
    span = time.monotonic() - t0
    obs.boot_messages_hz = {k: round((v - base.get(k, 0)) / span, 1) for k, v in sorted(link.message_counts.items())
                            if v - base.get(k, 0) > 0}
    s = link.status
    obs.heartbeat = {"autopilot": s.autopilot, "base_mode": s.base_mode, "custom_mode": s.custom_mode,
                     "mode": s.mode_name, "armed": s.armed, "landed_state": s.landed_state,
                     "system_status": s.system_status}
    obs.found = "flying, armed" if s.armed else "on the ground, disarmed"

    session = VehicleSession.for_config(cfg, link, STREAMS_HZ)
    clk = _Clocked(link, session)
    if offboard_on_ground:                            # 2. OFFBOARD before any setpoint, where PX4 boots
        link.set_offboard()
        obs.offboard_without_setpoints = f"at boot: {clk.wait_ack(MAV_CMD_DO_SET_MODE)}"

    # stays in OFFBOARD at the start (no Hold at the handover): the identification's setpoints take over from it
    preflight = Preflight(link, PreflightSettings.for_vehicle(cfg, "chaser", hold_on_handover=False),
                          place=session.place)
    n_modes = len(clk.modes)                          # 3. preflight with PX4's own modes
    while not preflight.done:
        if time.monotonic() > deadline:
            raise TimeoutError(f"preflight not done (phase {preflight.phase.value})")
        clk.cycle()
        if clk.newest is not None:
            preflight.update(clk.newest)
    obs.preflight_modes = clk.modes[n_modes:]

    run = CharacteriseRun(link, CharacteriseSettings(hover_guess=cfg.vehicles.chaser.hover_thrust,  # 4. identification
                                                     gravity=cfg.world.gravity), time.monotonic, session=session)
    while not run.step():
        if time.monotonic() > deadline:
            run.char.abort("timed out")
            break
        time.sleep(CYCLE_S)
    if run.char.reason:
        obs.notes.append(f"identification: {run.char.reason}")
    else:
        ident = run.char.identify()
        obs.identification = {
            "hover_thrust": round(ident.hover_thrust, 4),
            "tau_rp_s": round(ident.tau_rp.tau, 4), "tau_rp_rms_deg": round(math.degrees(ident.tau_rp.rms), 3),
            "tau_rp_dead_time_tau_s": round(ident.tau_rp_dead_time.tau, 4),
            "tau_rp_dead_time_s": round(ident.tau_rp_dead_time.delay, 4),
            "tau_t_s": round(ident.tau_t.tau, 4), "tau_t_rms_mps": round(ident.tau_t.rms, 4),
            "tau_t_dead_time_s": round(ident.tau_t_dead_time.delay, 4)}
    settle = time.monotonic()
    while time.monotonic() - settle < 3.0:            # back in Hold after the identification
        clk.cycle()

    q, thrust = _level(cfg), cfg.vehicles.chaser.hover_thrust
    stream0 = time.monotonic()                        # 5. OFFBOARD entry with setpoints streaming
    while time.monotonic() - stream0 < 1.0:
        clk.cycle()
        if clk.t is not None:
            link.send_attitude_target(q, thrust, int(clk.t * 1000))
    t_request = clk.t
    link.set_offboard()
    clk.acks.clear()
    entered = None
    wait0 = next_request = time.monotonic()
    while time.monotonic() - wait0 < 3.0 and entered is None:
        if time.monotonic() >= next_request:         # HEARTBEAT is 1 Hz: ask for it to time the mode change
            link.request_message("HEARTBEAT")
            next_request = time.monotonic() + 0.04
        clk.cycle()
        link.send_attitude_target(q, thrust, int(clk.t * 1000))
        if link.status is not None and link.status.offboard:
            entered = clk.t
    acks = [a for a in clk.acks if a.command == MAV_CMD_DO_SET_MODE]
    obs.offboard_entry_ack = MAV_RESULT.get(acks[0].result, str(acks[0].result)) if acks else "no answer"
    obs.offboard_entry_s = None if entered is None or t_request is None else round(entered - t_request, 3)
    hold0 = time.monotonic()
    while time.monotonic() - hold0 < 1.0:
        clk.cycle()
        link.send_attitude_target(q, thrust, int(clk.t * 1000))
    t_last = clk.t                                    # 6. OFFBOARD loss: the setpoints stop
    n_modes = len(clk.modes)
    next_request = 0.0
    loss0 = time.monotonic()
    while time.monotonic() - loss0 < 3.0 + after_loss_s:
        if time.monotonic() >= next_request:
            link.request_message("HEARTBEAT")
            next_request = time.monotonic() + 0.04
        clk.cycle()
        if obs.loss_to_mode_change_s is None and link.status is not None and not link.status.offboard:
            obs.loss_to_mode_change_s = round(clk.t - t_last, 3)
            obs.mode_after_loss = link.status.mode_name
    obs.modes_after_loss = [(round(t - t_last, 3), m) for t, m in clk.modes[n_modes:]]
    if not offboard_on_ground:                        # 7. OFFBOARD asked with no setpoint stream, in the air
        link.set_offboard()
        obs.offboard_without_setpoints = f"in the air, in {link.status.mode_name}: " \
                                         f"{clk.wait_ack(MAV_CMD_DO_SET_MODE)}"
    session.request_hold()
    return obs


def run_measurement(autopilot: str, config: Path, run_dir: Path, seed: int = 1,
                    offboard_on_ground: bool = False) -> Observation:
    cfg = load_offboard_config(config)
    run_dir.mkdir(parents=True, exist_ok=True)
    ports = pick_ports()
    with Supervisor(run_dir) as sup:
        if autopilot == "px4":
            require_px4_build(None)
            sup.start("sitl", px4_sitl_argv(DemoOptions(config=config, run_dir=run_dir, seed=seed, autopilot="px4"),
                                            ports))
            connection = f"udpin:127.0.0.1:{PX4_OFFBOARD_BASE}"
        else:
            sup.start("sitl", sitl_argv(config, seed, 1.0, run_dir / "sitl", ports))
            connection = ports.chaser_connection
        with VehicleLink(connection, cfg.link.source_system, cfg.link.source_component, cfg.vehicles.chaser.sysid,
                         signing_key=cfg.link.signing_key) as link:
            return observe(link, cfg, autopilot, offboard_on_ground=offboard_on_ground)


# ---- the side-by-side table ------------------------------------------------------------------------------------
def _modes(seq: list) -> str:
    return " -> ".join(f"{m} ({t:g} s)" if isinstance(t, (int, float)) and math.isfinite(t) else str(m)
                       for t, m in seq) or "-"


def compare_table(a: dict[str, Any], b: dict[str, Any]) -> str:
    ia, ib = a.get("identification") or {}, b.get("identification") or {}
    rows = [
        ("found at boot", a["found"], b["found"]),
        ("HEARTBEAT autopilot / mode", f"{a['heartbeat'].get('autopilot')} / {a['heartbeat'].get('mode')}",
         f"{b['heartbeat'].get('autopilot')} / {b['heartbeat'].get('mode')}"),
        ("OFFBOARD asked with no setpoint stream", a["offboard_without_setpoints"], b["offboard_without_setpoints"]),
        ("preflight modes (vehicle time)", _modes(a["preflight_modes"]), _modes(b["preflight_modes"])),
        ("hover thrust (identified)", ia.get("hover_thrust"), ib.get("hover_thrust")),
        ("tau_rp first order (s), fit RMS (deg)", f"{ia.get('tau_rp_s')}, {ia.get('tau_rp_rms_deg')}",
         f"{ib.get('tau_rp_s')}, {ib.get('tau_rp_rms_deg')}"),
        ("tau_rp behind a dead time (s + s)", f"{ia.get('tau_rp_dead_time_tau_s')} + {ia.get('tau_rp_dead_time_s')}",
         f"{ib.get('tau_rp_dead_time_tau_s')} + {ib.get('tau_rp_dead_time_s')}"),
        ("tau_t (s), fit RMS (m/s)", f"{ia.get('tau_t_s')}, {ia.get('tau_t_rms_mps')}",
         f"{ib.get('tau_t_s')}, {ib.get('tau_t_rms_mps')}"),
        ("OFFBOARD with setpoints streaming: ack", a["offboard_entry_ack"], b["offboard_entry_ack"]),
        ("  request -> HEARTBEAT in OFFBOARD (s)", a["offboard_entry_s"], b["offboard_entry_s"]),
        ("setpoints stop -> mode leaves OFFBOARD (s)", a["loss_to_mode_change_s"], b["loss_to_mode_change_s"]),
        ("  then (s after the last setpoint)", _modes(a["modes_after_loss"]), _modes(b["modes_after_loss"])),
    ]
    names = sorted(set(a["boot_messages_hz"]) | set(b["boot_messages_hz"]))
    lines = [f"| | {a['autopilot']} | {b['autopilot']} |", "|---|---|---|"]
    lines += [f"| {k} | {x} | {y} |" for k, x, y in rows]
    lines += ["", "Streamed unasked after boot (Hz):", "", f"| message | {a['autopilot']} | {b['autopilot']} |",
              "|---|---|---|"]
    lines += [f"| {n} | {a['boot_messages_hz'].get(n, '-')} | {b['boot_messages_hz'].get(n, '-')} |" for n in names]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.autopilot_compare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--autopilot", choices=("emulated", "px4"))
    ap.add_argument("--config", type=Path, default=PAPER)
    ap.add_argument("--out", type=Path, help="observation JSON to write")
    ap.add_argument("--run-dir", type=Path, default=Path("runs/autopilot_compare"))
    ap.add_argument("--offboard-on-ground", action="store_true",
                    help="ask OFFBOARD without setpoints right after boot (PX4: stalls its lockstep, see the docs)")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"), help="print two observations side by side")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.compare:
        a, b = (json.loads(p.read_text()) for p in args.compare)
        sys.stdout.write(compare_table(a, b))
        return 0
    if args.autopilot is None:
        ap.error("--autopilot or --compare")
    obs = run_measurement(args.autopilot, args.config, args.run_dir / args.autopilot,
                          offboard_on_ground=args.offboard_on_ground)
    text = json.dumps(asdict(obs), indent=2)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
