"""Monte-Carlo campaigns: cases x seeded trials, each a lockstep trial, on a process pool or a Dask cluster.

A campaign file (TOML) names a scenario config and lists cases, each a nested override of that config plus the
paper's numbers for the same case (for the side-by-side table)::

    [campaign]
    name = "wind-table"
    config = "../paper.toml"
    trials = 10
    first_seed = 1

    [[campaign.cases]]
    label = "sigma 0.1"
    overrides = { wind = { sigma = 0.1 } }
    paper = { dock_time_s = 5.68, peak_cone_violation_deg = 0.0, energy = 1.24 }

``overrides`` change the world both sides believe in. ``sitl_overrides`` (merged on top of them, for the
simulator only) change the plant without telling the companion: a heavier vehicle, weaker motors, a slower
attitude loop, telemetry latency (the mismatch campaign, issue 13). The companion's config never sees them.

A trial is a pure function of (config, overrides, seed): the executor only decides where it runs, so a process
pool and a Dask cluster give identical results (tests/test_campaign.py checks it on a LocalCluster). On a real
cluster (``--scheduler tcp://host:8786``) every worker needs this repository installed at the same path and the
output folder on a shared filesystem: a trial writes its run folder where it runs, and the outputs (CSV, table,
figures) are then read back from it.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import sys
import time
import tomllib
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from experiments.metrics import HOLD_S, is_held

log = logging.getLogger(__name__)


class CampaignError(ValueError):
    pass


class CaseSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    label: str = Field(min_length=1)
    overrides: dict[str, Any] = Field(default_factory=dict)
    # the simulated plant only, merged over ``overrides``: what the companion does not know about its vehicle
    sitl_overrides: dict[str, Any] = Field(default_factory=dict)
    paper: dict[str, float | str] = Field(default_factory=dict)
    sweep_value: float | None = None  # the swept parameter's value, for sweep figures (e.g. cone half-angle)


class CampaignSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = Field(min_length=1)
    config: str
    trials: int = Field(ge=1, le=10000)
    first_seed: int = Field(ge=0)
    sweep: str | None = None  # name of the swept quantity, e.g. "cone half-angle (deg)"
    cases: list[CaseSpec] = Field(min_length=1)


@dataclass(frozen=True)
class Campaign:
    spec: CampaignSpec
    path: Path

    @property
    def config_path(self) -> Path:
        return (self.path.parent / self.spec.config).resolve()


def load_campaign(path: str | Path) -> Campaign:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CampaignError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: not valid TOML: {exc}") from None
    if set(data) != {"campaign"}:
        raise CampaignError(f"{path}: expected exactly one [campaign] table, got {sorted(data)}")
    try:
        spec = CampaignSpec.model_validate(data["campaign"])
    except ValidationError as exc:
        lines = [f"{path}: campaign.{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()]
        raise CampaignError("\n".join(lines)) from None
    camp = Campaign(spec, path)
    if not camp.config_path.exists():
        raise CampaignError(f"{path}: campaign.config: {camp.config_path} does not exist")
    # Every case's overrides must give a valid config: fail before any trial runs, naming the case.
    from experiments.lockstep import plant_overrides
    from offboard.config import ConfigError, load_offboard_config
    from sitl.config import SitlConfigError, load_sitl_config

    for i, case in enumerate(spec.cases):
        try:
            load_offboard_config(camp.config_path, case.overrides)
            load_sitl_config(camp.config_path, plant_overrides(case.overrides, case.sitl_overrides))
        except (ConfigError, SitlConfigError) as exc:
            which = "sitl_overrides: " if case.sitl_overrides and isinstance(exc, SitlConfigError) else ""
            raise CampaignError(f"{path}: campaign.cases.{i} ({case.label}): {which}{exc}") from None
        kinds = autopilots(camp.config_path, plant_overrides(case.overrides, case.sitl_overrides))
        if len(kinds) > 1:
            raise CampaignError(f"{path}: campaign.cases.{i} ({case.label}): vehicles.*.autopilot: a trial flies "
                                f"every vehicle on one kind of flight controller, got {sorted(kinds)}")
        if kinds == {"px4"} and case.sitl_overrides:
            # the PX4 stack's processes read one config file; a plant apart from the companion's needs two
            raise CampaignError(f"{path}: campaign.cases.{i} ({case.label}): sitl_overrides: not supported for "
                                "cases on PX4 (the multi-process stack reads one config)")
    return camp



@dataclass(frozen=True)
class TrialSpec:
    case_index: int
    case_label: str
    config: str
    overrides: dict[str, Any]
    seed: int
    run_dir: str | None
    sitl_overrides: dict[str, Any] = field(default_factory=dict)   # plant only (CaseSpec.sitl_overrides)


def autopilots(config: str | Path, overrides: dict[str, Any]) -> set[str]:
    """The flight-controller kinds of a case's vehicles (``[vehicles.<name>] autopilot``)."""
    from sitl.config import VEHICLE_NAMES, load_sitl_config

    cfg = load_sitl_config(Path(config), overrides)
    return {cfg.vehicle(name).autopilot for name in VEHICLE_NAMES}


def on_px4(spec: TrialSpec) -> bool:
    from experiments.lockstep import plant_overrides

    return autopilots(spec.config, plant_overrides(spec.overrides, spec.sitl_overrides)) == {"px4"}


def run_trial_spec(spec: TrialSpec) -> dict[str, Any]:
    """One trial in the calling process; returns its metrics as plain data (picklable for any executor). A case
    whose vehicles are on PX4 runs the multi-process PX4 stack (experiments/px4_trial.py); any other a lockstep
    trial. Either way the metrics come from the run folder's truth log."""
    from experiments.metrics import compute_metrics
    from experiments.run_folder import load_run_folder, write_run_config
    from offboard.config import load_offboard_config

    run_dir = Path(spec.run_dir) if spec.run_dir else None
    if run_dir is None:
        raise CampaignError("a campaign trial needs a run folder (metrics come from the SITL truth log)")
    if on_px4(spec):
        from experiments.px4_trial import run_px4_trial

        px4 = run_px4_trial(Path(spec.config), spec.seed, run_dir, spec.overrides)
        # The processes read the overlay; the run folder names it (and no overrides on top of it).
        write_run_config(run_dir, px4.config_path, {}, spec.seed)
        cfg = load_offboard_config(Path(spec.config), spec.overrides)
        sim_time, wall_time = None, px4.wall_time_s   # sim time: from the truth log below (boot, preflight too)
        extra = {"autopilot": "px4", "px4_reason": px4.demo.reason}
    else:
        from experiments.lockstep import LockstepTrial

        write_run_config(run_dir, Path(spec.config), spec.overrides, spec.seed, sitl_overrides=spec.sitl_overrides)
        trial = LockstepTrial(Path(spec.config), spec.seed, run_dir, overrides=spec.overrides,
                              sitl_overrides=spec.sitl_overrides)
        result = trial.run()
        cfg = trial.cfg
        sim_time, wall_time = result.sim_time_s, result.wall_time_s
        extra = {"autopilot": "emulated"}
    run = load_run_folder(run_dir)
    metrics = compute_metrics(run, cfg)
    sim_time = float(run.truth.t[-1]) if sim_time is None else sim_time
    rtf = sim_time / wall_time if wall_time > 0 else math.inf
    row = {
        "case": spec.case_label,
        "case_index": spec.case_index,
        "seed": spec.seed,
        **metrics.to_dict(),
        **extra,
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "real_time_factor": rtf,
    }
    (run_dir / "metrics.json").write_text(json.dumps(row, indent=2, default=_plain))
    return row


def _plain(value: Any) -> Any:
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def trial_specs(camp: Campaign, out_dir: Path, trials: int | None = None) -> list[TrialSpec]:
    n = trials or camp.spec.trials
    specs = []
    for i, case in enumerate(camp.spec.cases):
        for k in range(n):
            seed = camp.spec.first_seed + k
            run_dir = out_dir / "runs" / f"{i:02d}-{_slug(case.label)}" / f"seed-{seed}"
            specs.append(TrialSpec(i, case.label, str(camp.config_path), case.overrides, seed, str(run_dir),
                                   dict(case.sitl_overrides)))
    return specs


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in text.lower()).strip("-")


# ---- executors -------------------------------------------------------------------------------------------------
def run_serial(specs: list[TrialSpec], on_done: Callable[[dict], None]) -> list[dict]:
    rows: list[dict] = []
    for spec in specs:
        rows.append(run_trial_spec(spec))
        on_done(rows[-1])
    return rows


def split_px4(specs: list[TrialSpec]) -> tuple[list[TrialSpec], list[TrialSpec]]:
    """(lockstep specs, PX4 specs): PX4 instances own fixed ports, so PX4 trials run one at a time, here."""
    flags = [on_px4(s) for s in specs]
    return [s for s, f in zip(specs, flags) if not f], [s for s, f in zip(specs, flags) if f]


def run_local(specs: list[TrialSpec], workers: int, on_done: Callable[[dict], None]) -> list[dict]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    specs, px4 = split_px4(specs)
    rows = run_serial(px4, on_done)   # first: a missing or broken PX4 shows before the long part
    if workers <= 1 or not specs:
        return rows + run_serial(specs, on_done)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_trial_spec, s) for s in specs]
        for fut in as_completed(futures):
            rows.append(fut.result())
            on_done(rows[-1])
    return rows


def run_dask(specs: list[TrialSpec], scheduler: str | object, on_done: Callable[[dict], None]) -> list[dict]:
    """`scheduler`: an address (tcp://host:8786) or a dask.distributed cluster object (LocalCluster in tests)."""
    from distributed import Client, as_completed

    specs, px4 = split_px4(specs)
    rows = run_serial(px4, on_done)   # PX4 trials on this machine: they need its PX4 build and its ports
    client = Client(scheduler)
    try:
        futures = client.map(run_trial_spec, specs, pure=False)
        for fut in as_completed(futures):
            rows.append(fut.result())
            on_done(rows[-1])
        return rows
    finally:
        client.close()


class Progress:
    """Campaign progress on stderr: a tqdm bar on a terminal; one plain line every ``plain_period_s`` (and at the
    end) otherwise, so a log file gets readable lines, not one line of carriage returns. Or silent."""

    def __init__(self, total: int, enabled: bool = True, stream=None,  # noqa: ANN001 - a text stream
                 plain_period_s: float = 5.0) -> None:
        self.total, self.done, self.docked = total, 0, 0
        self.enabled = enabled and total > 0
        self.stream = sys.stderr if stream is None else stream
        self.t0 = time.monotonic()
        self._last_plain = -math.inf
        self.plain_period_s = plain_period_s
        isatty = getattr(self.stream, "isatty", None)
        self._bar = None
        if self.enabled and callable(isatty) and isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=self.stream, unit="trial", dynamic_ncols=True)

    def __call__(self, row: dict) -> None:
        self.done += 1
        self.docked += bool(row.get("docked"))
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(f"{self.docked} docked")
            self._bar.update(1)
            if self.done == self.total:
                self._bar.close()
            return
        now = time.monotonic()
        if now - self._last_plain >= self.plain_period_s or self.done == self.total:
            self._last_plain = now
            elapsed = now - self.t0
            eta = elapsed / self.done * (self.total - self.done)
            self.stream.write(f"{self.done}/{self.total} trials, {self.docked} docked, {elapsed:.1f} s elapsed, "
                              f"~{eta:.0f} s left\n")
            self.stream.flush()


# ---- outputs ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseSummary:
    label: str
    trials: int
    docked: int
    dock_time_mean_s: float
    dock_time_max_s: float
    peak_cone_violation_mean_deg: float
    peak_cone_violation_max_deg: float
    energy_mean: float
    energy_hover_dev_mean: float
    min_clearance_m: float
    collisions: int
    held: int               # docked trials whose interface stayed within eps_p for HOLD_S before the latch
    fallbacks: int          # plans that were not an adopted SCP solution (failed solves + no step adopted)
    no_step_replans: int    # of them: replans whose every SCP step was rejected
    solve_iter_median_ms: float
    paper: dict[str, Any]
    sweep_value: float | None


def _mean(values: Iterable[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else math.nan


def _max(values: Iterable[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return max(v) if v else math.nan


def _min(values: Iterable[float]) -> float:
    v = [x for x in values if x is not None and math.isfinite(x)]
    return min(v) if v else math.nan


def summarise(camp: Campaign, rows: list[dict]) -> list[CaseSummary]:
    out = []
    for i, case in enumerate(camp.spec.cases):
        rs = sorted((r for r in rows if r["case_index"] == i), key=lambda r: r["seed"])
        docked = [r for r in rs if r["docked"]]
        out.append(
            CaseSummary(
                label=case.label,
                trials=len(rs),
                docked=len(docked),
                dock_time_mean_s=_mean(r["dock_time_s"] for r in docked),
                dock_time_max_s=_max(r["dock_time_s"] for r in docked),
                peak_cone_violation_mean_deg=_mean(r["peak_cone_violation_deg"] for r in rs),
                peak_cone_violation_max_deg=_max(r["peak_cone_violation_deg"] for r in rs),
                energy_mean=_mean(r["energy"] for r in docked),
                energy_hover_dev_mean=_mean(r["energy_hover_deviation"] for r in docked),
                min_clearance_m=_min(r["min_obstacle_distance_m"] for r in rs),
                collisions=sum(int(r["collisions"]) for r in rs),
                held=sum(1 for r in docked if is_held(r.get("hold_before_capture_s"))),
                fallbacks=sum(int(r.get("planner_fallbacks") or 0) for r in rs),
                no_step_replans=sum(int(r.get("planner_no_step_replans") or 0) for r in rs),
                solve_iter_median_ms=_mean(r.get("planner_solve_ms_median") for r in rs),
                paper=dict(case.paper),
                sweep_value=case.sweep_value,
            )
        )
    return out


def _fmt(x: Any, nd: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and not math.isfinite(x):
        return "-"
    return f"{x:.{nd}f}"


def markdown_table(camp: Campaign, summaries: list[CaseSummary]) -> str:
    head = (
        "| case | docked | dock time (s) mean / max | paper dock time (s) | peak cone viol. (deg) mean / max | "
        "paper cone viol. (deg) | E = sum u^2 dt | paper E | E hover-dev | min obstacle distance (m) | "
        f"collisions | held {HOLD_S:g} s within eps_p before latch | fallbacks (of them no step adopted) | "
        "solve/iter median (ms) |"
    )
    lines = [head, "|" + "|".join(["---"] * 14) + "|"]
    for s in summaries:
        lines.append(
            f"| {s.label} | {s.docked}/{s.trials} | {_fmt(s.dock_time_mean_s)} / {_fmt(s.dock_time_max_s)} | "
            f"{_fmt(s.paper.get('dock_time_s'))} | {_fmt(s.peak_cone_violation_mean_deg)} / "
            f"{_fmt(s.peak_cone_violation_max_deg)} | {_fmt(s.paper.get('peak_cone_violation_deg'))} | "
            f"{_fmt(s.energy_mean)} | {_fmt(s.paper.get('energy'))} | {_fmt(s.energy_hover_dev_mean)} | "
            f"{_fmt(s.min_clearance_m)} | {s.collisions} | {s.held}/{s.docked} | {s.fallbacks} ({s.no_step_replans}) | "
            f"{_fmt(s.solve_iter_median_ms)} |"
        )
    return "\n".join(lines) + "\n"


def write_outputs(camp: Campaign, rows: list[dict], out_dir: Path, figures: bool = True) -> list[CaseSummary]:
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = sorted(rows, key=lambda r: (r["case_index"], r["seed"]))
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with (out_dir / "trials.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r.get(k) for k in keys})
    summaries = summarise(camp, rows)
    (out_dir / "summary.json").write_text(json.dumps([asdict(s) for s in summaries], indent=2, default=_plain))
    (out_dir / "table.md").write_text(markdown_table(camp, summaries))
    if figures:
        _figures(camp, rows, summaries, out_dir)
    return summaries


def _figures(camp: Campaign, rows: list[dict], summaries: list[CaseSummary], out_dir: Path) -> None:
    from experiments import figures
    from experiments.run_folder import load_run_folder
    from offboard.config import load_offboard_config

    fig_dir = out_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    # One representative run per case (the first docked seed, else the first): Fig. 3 panels and 3D trajectory.
    for i, case in enumerate(camp.spec.cases):
        rs = sorted((r for r in rows if r["case_index"] == i), key=lambda r: (not r["docked"], r["seed"]))
        if not rs:
            continue
        run_dir = out_dir / "runs" / f"{i:02d}-{_slug(case.label)}" / f"seed-{rs[0]['seed']}"
        cfg = load_offboard_config(camp.config_path, case.overrides)
        figures.draw_run_figures(load_run_folder(run_dir), cfg, fig_dir / f"{i:02d}-{_slug(case.label)}")
    if camp.spec.sweep:
        # None marks a trial that did not dock, so the figure can say docked/trials.
        points = [(s.sweep_value, [r["dock_time_s"] if r["docked"] else None for r in rows if r["case_index"] == i])
                  for i, s in enumerate(summaries) if s.sweep_value is not None]
        paper = [(s.sweep_value, float(s.paper["dock_time_s"])) for s in summaries
                 if s.sweep_value is not None and isinstance(s.paper.get("dock_time_s"), (int, float))]
        figures.save_png(figures.cone_sweep(points, paper), fig_dir / "cone_sweep.png")


def run_campaign(
    camp: Campaign,
    out_dir: Path,
    workers: int | None = None,
    scheduler: str | object | None = None,
    trials: int | None = None,
    progress: bool = True,
    figures: bool = True,
) -> tuple[list[dict], list[CaseSummary], float]:
    specs = trial_specs(camp, out_dir, trials)
    bar = Progress(len(specs), progress)
    t0 = time.perf_counter()
    if scheduler is not None:
        rows = run_dask(specs, scheduler, bar)
    else:
        rows = run_local(specs, workers or os.cpu_count() or 1, bar)
    wall = time.perf_counter() - t0
    summaries = write_outputs(camp, rows, out_dir, figures=figures)
    return rows, summaries, wall
