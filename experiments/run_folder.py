"""A run folder read back into typed, read-only records: SITL truth, offboard plans, events, and its config.

Layout (written by ``dock-demo`` and by the campaign runner)::

    RUN/sitl/truth.npz             SITL truth (sitl/truth_log.py documents the arrays)
    RUN/sitl/*.tlog                one per MAVLink link
    RUN/offboard/offboard.jsonl    companion log: ``plan`` / ``event`` / ``summary`` records (offboard/app/run_log.py)
    RUN/run_config.json            optional: {"config": "<toml path>", "overrides": {...}, "seed": n}; names the
                                   config the run used, so analysis and rendering rebuild the same world

Nothing here interprets the numbers (that is :mod:`experiments.metrics`); it only gives them names and types.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

TRUTH_FILE = Path("sitl") / "truth.npz"
OFFBOARD_LOG_FILE = Path("offboard") / "offboard.jsonl"
RUN_CONFIG_FILE = "run_config.json"
DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "paper.toml"


class RunFolderError(ValueError):
    """A run folder that cannot be read; the message names the file."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class VehicleTrack:
    """One vehicle's sampled truth: world ENU, quaternion w,x,y,z body FLU -> ENU, thrust normalised 0..1."""

    pos: np.ndarray      # (N, 3) m
    vel: np.ndarray      # (N, 3) m/s
    acc: np.ndarray      # (N, 3) m/s^2
    quat: np.ndarray     # (N, 4)
    rates: np.ndarray    # (N, 3) rad/s, body FLU
    thrust: np.ndarray   # (N,)
    landed: np.ndarray   # (N,) bool


@dataclass(frozen=True)
class CommandLog:
    """Every command the SITL received, in arrival order (payloads NaN-padded, see sitl/mavlink_endpoint.py)."""

    time: np.ndarray     # (M,) s, SITL time
    vehicle: np.ndarray  # (M,) str
    kind: np.ndarray     # (M,) str: "set_attitude_target" | "command_long" | ...
    payload: np.ndarray  # (M, 8)

    def select(self, vehicle: str, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """(times, payloads) of one vehicle's commands of one kind."""
        mask = (self.vehicle == vehicle) & (self.kind == kind)
        return self.time[mask], self.payload[mask]


@dataclass(frozen=True)
class TimedText:
    time_s: float
    kind: str      # event kind ("capture", "collision", "landed", "instability", "note") or the vehicle name
    text: str


@dataclass(frozen=True)
class ModeChange:
    time_s: float
    vehicle: str
    mode: str


@dataclass(frozen=True)
class Collision:
    time_s: float
    geom1: str
    geom2: str
    vehicle: str


@dataclass(frozen=True)
class Truth:
    t: np.ndarray              # (N,) s, SITL time since boot
    wind: np.ndarray           # (N, 3) m/s
    chaser: VehicleTrack
    target: VehicleTrack
    dock_dp: np.ndarray        # (N, 3) chaser docking interface minus the target's, m
    dock_dv: np.ndarray        # (N, 3) m/s
    commands: CommandLog
    events: tuple[TimedText, ...]
    modes: tuple[ModeChange, ...]
    contacts: tuple[TimedText, ...]   # kind = geom1, text = geom2
    collisions: tuple[Collision, ...]
    capture_time_s: float | None

    def first_mode_entry(self, vehicle: str, mode: str) -> float | None:
        for m in self.modes:
            if m.vehicle == vehicle and m.mode == mode:
                return m.time_s
        return None

    def events_of(self, kind: str) -> tuple[TimedText, ...]:
        return tuple(e for e in self.events if e.kind == kind)


@dataclass(frozen=True)
class PlanRecord:
    """One replan of the companion (offboard/app/companion.py ``_replan``)."""

    t: float                     # vehicle time of the replan, s
    phase: str
    status: str
    fallback: str                # "NONE" when the SCP solution was used
    iterations: int
    solve_times_s: tuple[float, ...]   # one per SCP iteration
    replan_s: float              # wall time of the whole replan
    cone_slack: float
    states_p: np.ndarray         # (H+1, 3) planned chaser positions, world ENU
    cone_active: bool = False    # the planner's cone switch (latched) in this plan
    corridor_blocked: bool = False  # an obstacle in the docking corridor held the approach at the standoff
    a_T: float = math.nan        # the companion's modelled thrust acceleration at the replan, m/s^2
    velocity: np.ndarray = field(default_factory=lambda: _readonly(np.full(3, np.nan)))  # the plan's start estimate


@dataclass(frozen=True)
class OffboardLog:
    plans: tuple[PlanRecord, ...]
    events: tuple[TimedText, ...]
    summary: dict[str, Any] | None    # the companion's closing summary, as written (free-form report)
    malformed_lines: int = 0          # lines dropped because they were not JSON objects


@dataclass(frozen=True)
class RunFolder:
    path: Path
    truth: Truth
    offboard: OffboardLog | None      # None when the run has no offboard log
    config_path: Path                 # the TOML the run used (run_config.json, else the caller's / the default)
    config_overrides: dict[str, Any]
    seed: int | None
    sitl_overrides: dict[str, Any] = field(default_factory=dict)   # the plant only, merged over config_overrides

    def load_offboard_config(self):
        from offboard.config import load_offboard_config

        return load_offboard_config(self.config_path, self.config_overrides or None)

    def load_sitl_config(self):
        from sitl.config import load_sitl_config

        from dockconfig.loader import merge

        over = merge(self.config_overrides, self.sitl_overrides) if self.sitl_overrides else self.config_overrides
        return load_sitl_config(self.config_path, over or None)


def _str(a: np.ndarray) -> list[str]:
    return [str(x) for x in a.tolist()]


def read_truth(path: Path) -> Truth:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise RunFolderError(f"{path}: no truth log (the SITL writes it when given --run-dir)") from None
    except (OSError, ValueError) as exc:
        raise RunFolderError(f"{path}: not a readable truth log: {exc}") from None
    try:
        tracks = {
            name: VehicleTrack(*(_readonly(d[f"{name}_{k}"])
                                 for k in ("pos", "vel", "acc", "quat", "rates", "thrust", "landed")))
            for name in ("chaser", "target")
        }
        capture = float(d["capture_time"])
        return Truth(
            t=_readonly(d["t"]),
            wind=_readonly(d["wind"]),
            chaser=tracks["chaser"],
            target=tracks["target"],
            dock_dp=_readonly(d["dock_dp"]),
            dock_dv=_readonly(d["dock_dv"]),
            commands=CommandLog(*(_readonly(d[k]) for k in ("cmd_time", "cmd_vehicle", "cmd_kind", "cmd_payload"))),
            events=tuple(TimedText(float(t), k, x) for t, k, x in
                         zip(d["event_time"].tolist(), _str(d["event_kind"]), _str(d["event_text"]))),
            modes=tuple(ModeChange(float(t), v, m) for t, v, m in
                        zip(d["mode_time"].tolist(), _str(d["mode_vehicle"]), _str(d["mode_name"]))),
            contacts=tuple(TimedText(float(t), a, b) for t, a, b in
                           zip(d["contact_time"].tolist(), _str(d["contact_geom1"]), _str(d["contact_geom2"]))),
            collisions=tuple(
                Collision(float(t), a, b, v)
                for t, a, b, v in zip(d["collision_time"].tolist(), _str(d["collision_geom1"]),
                                      _str(d["collision_geom2"]), _str(d["collision_vehicle"]))
            ),
            capture_time_s=capture if math.isfinite(capture) else None,
        )
    except KeyError as exc:
        raise RunFolderError(f"{path}: truth log lacks array {exc.args[0]!r}") from None


def _plan(rec: dict[str, Any]) -> PlanRecord:
    def num(key: str, default: float = math.nan) -> float:
        v = rec.get(key)
        return float(v) if isinstance(v, (int, float)) else default

    solve = tuple(float(x) for x in rec.get("solve_s") or () if isinstance(x, (int, float)))
    states = np.asarray(rec.get("states_p") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    return PlanRecord(
        t=num("t"),
        phase=str(rec.get("phase", "")),
        status=str(rec.get("status", "")),
        fallback=str(rec.get("fallback", "NONE")),
        iterations=int(num("iterations", 0)),
        solve_times_s=solve,
        replan_s=num("replan_s"),
        cone_slack=num("cone_slack"),
        states_p=_readonly(states),
        cone_active=rec.get("cone_active") is True,
        corridor_blocked=rec.get("corridor_blocked") is True,
        a_T=num("a_T"),
        velocity=_readonly(_vector3(rec.get("v"))),
    )


def _vector3(value: Any) -> np.ndarray:
    """A logged 3-vector, NaNs when it is absent or malformed."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return np.full(3, np.nan)
    return v if v.shape == (3,) else np.full(3, np.nan)


def read_offboard_log(path: Path) -> OffboardLog:
    """Lines that are not JSON objects (a crash cuts the last one short) are dropped, counted and logged."""
    records: list[dict[str, Any]] = []
    malformed = 0
    with Path(path).open(encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                rec = None
                log.warning("%s: line %d: not JSON (%s): dropped", path, lineno, exc.msg)
            if isinstance(rec, dict):
                records.append(rec)
            else:
                malformed += 1
    plans, events, summary = [], [], None
    for rec in records:
        kind = rec.get("kind")
        if kind == "plan":
            plans.append(_plan(rec))
        elif kind == "event":
            t = rec.get("t")
            events.append(TimedText(float(t) if isinstance(t, (int, float)) else math.nan, "offboard",
                                    str(rec.get("text", ""))))
        elif kind == "summary":
            summary = {k: v for k, v in rec.items() if k != "kind"}
    return OffboardLog(tuple(plans), tuple(events), summary, malformed)


def write_run_config(run_dir: Path, config: Path, overrides: dict[str, Any] | None = None,
                     seed: int | None = None, sitl_overrides: dict[str, Any] | None = None) -> Path:
    """Record which config (and overrides, plant-only overrides, seed) a run used, so ``load_run_folder``
    rebuilds the same world."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    out = run_dir / RUN_CONFIG_FILE
    meta = {"config": str(Path(config).resolve()), "overrides": overrides or {}, "seed": seed}
    if sitl_overrides:
        meta["sitl_overrides"] = sitl_overrides
    out.write_text(json.dumps(meta, indent=2))
    return out


def load_run_folder(path: str | Path, config: str | Path | None = None) -> RunFolder:
    """Read ``path``. The config is ``config`` if given, else the one ``run_config.json`` names, else
    ``configs/paper.toml`` (a ``dock-demo`` run does not record its config: pass the one you gave it)."""
    path = Path(path)
    if not path.is_dir():
        raise RunFolderError(f"{path}: not a run folder (no such directory)")
    truth = read_truth(path / TRUTH_FILE)
    off_path = path / OFFBOARD_LOG_FILE
    offboard = read_offboard_log(off_path) if off_path.exists() else None
    overrides: dict[str, Any] = {}
    plant: dict[str, Any] = {}
    seed: int | None = None
    cfg_path: Path | None = Path(config) if config is not None else None
    rc = path / RUN_CONFIG_FILE
    if rc.exists():
        try:
            meta = json.loads(rc.read_text())
        except json.JSONDecodeError as exc:
            raise RunFolderError(f"{rc}: not JSON: {exc.msg}") from None
        overrides = dict(meta.get("overrides") or {})
        plant = dict(meta.get("sitl_overrides") or {})
        seed = meta.get("seed")
        if cfg_path is None and meta.get("config"):
            cfg_path = Path(meta["config"])
    if cfg_path is None:
        log.warning("%s: no %s; assuming %s", path, RUN_CONFIG_FILE, DEFAULT_CONFIG)
        cfg_path = DEFAULT_CONFIG
    return RunFolder(path, truth, offboard, cfg_path, overrides, seed, plant)
