"""`dock-results`: docs/results.md generated from the campaigns' output folders (never written by hand).

Reads, under ``--runs`` (default ``runs/``), the folders ``dock-campaign`` wrote for each campaign in
:data:`CAMPAIGNS` (``trials.csv`` and ``summary.json``), and ``benchmark.json`` from
``python benchmarks/campaign.py --json``. Writes the markdown with every table computed from those files, the
issue's goals checked against them (met or missed, by how much), the metric definitions, and the commands that
regenerate it; copies a few figures (PNG, each < 300 KB) to ``docs/img/``. ``--run`` first reruns everything.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[1]
MAX_FIGURE_BYTES = 300_000


@dataclass(frozen=True)
class CampaignEntry:
    key: str        # output folder under --runs
    toml: str       # campaign file, repo-relative
    title: str
    needs_px4: bool = False   # has cases on real PX4 SITL (serial, ~25 s each): `--run` skips it without a build
    note: str = ""            # a paragraph under the title


CAMPAIGNS = (
    CampaignEntry("scenarios", "configs/campaigns/scenarios.toml",
                  "Cases 1 and 2: static and constant-velocity target"),
    CampaignEntry("wind_table", "configs/campaigns/wind_table.toml", "Table II: wind"),
    CampaignEntry("cone_sweep", "configs/campaigns/cone_sweep.toml", "Fig. 4: cone half-angle sweep (wind sigma 0.1)"),
    CampaignEntry("ablation", "configs/campaigns/ablation.toml", "Ablation: the paper's settings where we deviate"),
    CampaignEntry("realistic", "configs/campaigns/realistic.toml",
                  "A world that fights back (configs/realistic.toml): turbulence, wash, a flying target, sensor errors "
                  "(emulated flight controller, with the planner and estimator switches of configs/realistic.toml)"),
    CampaignEntry("realistic_ablation", "configs/campaigns/realistic_ablation.toml",
                  "Realistic world: each planner and estimator switch of configs/realistic.toml off, and all of them"),
    CampaignEntry("realistic_plant", "configs/campaigns/realistic_plant.toml",
                  "Realistic world: the emulated vehicle before it was measured against PX4 (the paper's white "
                  "estimate noise, paper.toml's stiff Hold, every loop at 1 kHz, the flight controller on truth), "
                  "each step undone alone, and the first three"),
    CampaignEntry("realistic_px4", "configs/campaigns/realistic_px4.toml",
                  "Realistic world on real PX4: both vehicles on PX4 SITL firmware beside the emulated flight "
                  "controller, moderate turbulence, with and without the docking camera "
                  "(configs/campaigns/realistic_px4.toml)",
                  needs_px4=True),
    CampaignEntry("realistic_px4_precision", "configs/campaigns/realistic_px4_precision.toml",
                  "Realistic world on real PX4: the precision case (eps 0.05 m / 0.05 m/s, light, wash on, camera)",
                  needs_px4=True),
    CampaignEntry("mismatch", "configs/campaigns/mismatch.toml",
                  "Plant and model apart (issue 13): the simulated chaser is not what the companion believes, "
                  "old planner and new planner"),
    CampaignEntry("px4", "configs/campaigns/px4.toml",
                  "Real PX4 in the loop: the emulated flight controller beside PX4 SITL firmware flying the same "
                  "MuJoCo world (configs/campaigns/px4.toml)", needs_px4=True, note=(
                      "The PX4 rows are not lockstep trials in one process: each is the `dock-demo --autopilot px4` "
                      "stack (dock-sitl as PX4's simulator, lockstepped to two PX4 SITL processes, dock-target and "
                      "dock-offboard on PX4's own ports), run once per seed, the metrics read from its run folder "
                      "like any other. Both vehicles boot on the ground, disarmed; the companions fly them to the "
                      "scenario's start with PX4's own modes first, so a PX4 trial's dock time runs from the "
                      "companion's mission start (its first plan), an emulated trial's from OFFBOARD entry (about "
                      "one cycle later). The emulated rows fly the same world: the target a rigid body held (or, "
                      "for the constant-velocity case, flown along its path) by its own flight controller, commanded "
                      "by its companion as against PX4. Energy is not measured on PX4 (the setpoints go to PX4, not "
                      "through the SITL). \"Capture held 0.5 s\": the latch closes only after the capture rule has "
                      "held for 0.5 s without a break (`docking.capture_dwell_s`), so a fly-through does not count; "
                      "the \"held 0.5 s within eps_p\" column measures the same on every row from truth.")),
    CampaignEntry("px4_held", "configs/campaigns/px4_held.toml",
                  "A held capture on real PX4 (issue 13): the capture-hold glide and the hover-thrust estimate",
                  needs_px4=True),
)
# campaigns whose rows switch things off on purpose: not counted in the no-collision goal
_ABLATIONS = frozenset({"ablation", "realistic_ablation", "realistic_plant"})
# (source under --runs, name under docs/img, caption)
FIGURES = (
    ("scenarios/figures/00-static-target/fig3_panels.png", "results_static_fig3.png",
     "Static target, first docked seed: the paper's Fig. 3 panels from SITL truth"),
    ("scenarios/figures/00-static-target/trajectory_3d.png", "results_static_trajectory.png",
     "Static target: 3D trajectory with the obstacle, the cone and the planned trajectories"),
    ("wind_table/figures/03-sigma-1-0/fig3_panels.png", "results_sigma1_fig3.png",
     "Wind sigma 1.0 (the paper's failing case), first docked seed"),
    ("cone_sweep/figures/cone_sweep.png", "results_cone_sweep.png",
     "Fig. 4: dock time against the cone half-angle (ours: mean and spread over 10 seeds; paper where given)"),
)
COMMANDS = [
    ".venv/bin/dock-campaign configs/campaigns/scenarios.toml --out runs/scenarios",
    ".venv/bin/dock-campaign configs/campaigns/wind_table.toml --out runs/wind_table",
    ".venv/bin/dock-campaign configs/campaigns/cone_sweep.toml --out runs/cone_sweep",
    ".venv/bin/dock-campaign configs/campaigns/ablation.toml --out runs/ablation",
    ".venv/bin/dock-campaign configs/campaigns/realistic.toml --out runs/realistic",
    ".venv/bin/dock-campaign configs/campaigns/realistic_ablation.toml --out runs/realistic_ablation",
    ".venv/bin/dock-campaign configs/campaigns/realistic_plant.toml --out runs/realistic_plant",
    ".venv/bin/dock-campaign configs/campaigns/realistic_px4.toml --out runs/realistic_px4 --workers 1   # PX4: ~30 min",
    ".venv/bin/dock-campaign configs/campaigns/realistic_px4_precision.toml --out runs/realistic_px4_precision "
    "--workers 1   # PX4: ~5 min",
    ".venv/bin/dock-campaign configs/campaigns/mismatch.toml --out runs/mismatch",
    ".venv/bin/dock-campaign configs/campaigns/px4.toml --out runs/px4 --workers 1   # PX4 SITL: ~25 min",
    ".venv/bin/dock-campaign configs/campaigns/px4_held.toml --out runs/px4_held --workers 1   # PX4 SITL: ~10 min",
    ".venv/bin/python benchmarks/campaign.py --json runs/benchmark.json",
    ".venv/bin/dock-results --runs runs --out docs/results.md",
]


# ---- reading ---------------------------------------------------------------------------------------------------
def _value(text: str) -> Any:
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


@dataclass(frozen=True)
class CaseRows:
    label: str
    paper: dict[str, Any]
    rows: tuple[dict[str, Any], ...]

    def values(self, key: str, docked_only: bool = False) -> list[float]:
        out = []
        for r in self.rows:
            v = r.get(key)
            if (docked_only and not r["docked"]) or not isinstance(v, (int, float)) or isinstance(v, bool):
                continue
            if math.isfinite(v):
                out.append(float(v))
        return out

    @property
    def docked(self) -> int:
        return sum(1 for r in self.rows if r["docked"])

    @property
    def trials(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class CampaignResults:
    entry: CampaignEntry
    cases: tuple[CaseRows, ...]
    modified: str

    def case(self, label: str) -> CaseRows:
        for c in self.cases:
            if c.label == label:
                return c
        raise KeyError(f"{self.entry.key}: no case {label!r} (have {[c.label for c in self.cases]})")


def load_results(runs: Path, entry: CampaignEntry) -> CampaignResults | None:
    folder = runs / entry.key
    if not (folder / "trials.csv").exists() or not (folder / "summary.json").exists():
        log.warning("%s: no campaign output (run: dock-campaign %s --out %s)", folder, entry.toml, folder)
        return None
    with (folder / "trials.csv").open() as fh:
        rows = [{k: _value(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    summary = json.loads((folder / "summary.json").read_text())
    cases = []
    for i, s in enumerate(summary):
        rs = tuple(sorted((r for r in rows if r["case_index"] == i), key=lambda r: r["seed"]))
        cases.append(CaseRows(s["label"], dict(s.get("paper") or {}), rs))
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime((folder / "trials.csv").stat().st_mtime))
    return CampaignResults(entry, tuple(cases), stamp)


# ---- formatting ------------------------------------------------------------------------------------------------
def _f(x: Any, nd: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, str):
        return x
    return f"{x:.{nd}f}"


def _mean(v: list[float]) -> float | None:
    return sum(v) / len(v) if v else None


def _max(v: list[float]) -> float | None:
    return max(v) if v else None


def _min(v: list[float]) -> float | None:
    return min(v) if v else None


def _pair(v: list[float], nd: int = 2) -> str:
    return f"{_f(_mean(v), nd)} / {_f(_max(v), nd)}"


def case_table(res: CampaignResults) -> str:
    head = ("| case | docked | dock time (s) mean / max | paper | peak cone viol. (deg) mean / max | paper | "
            "min obstacle dist. (m) | collisions | E = sum u^2 dt | E hover-dev | paper E | peak speed (m/s) max | "
            "terminal dp (m) / dv (m/s) max | held 0.5 s within eps_p | solve/iter (ms) median / p95 | fallbacks |")
    lines = [head, "|" + "---|" * 16]
    for c in res.cases:
        outcomes = Counter(r["outcome"] for r in c.rows if not r["docked"])
        docked = f"{c.docked}/{c.trials}" + ("".join(f", {n} {o}" for o, n in outcomes.items()) if outcomes else "")
        solve_med, solve_p95 = c.values("planner_solve_ms_median"), c.values("planner_solve_ms_p95")
        lines.append(
            f"| {c.label} | {docked} | {_pair(c.values('dock_time_s', True))} | {_f(c.paper.get('dock_time_s'))} | "
            f"{_pair(c.values('peak_cone_violation_deg'))} | {_f(c.paper.get('peak_cone_violation_deg'))} | "
            f"{_f(_min(c.values('min_obstacle_distance_m')), 3)} | {int(sum(c.values('collisions')))} | "
            f"{_f(_mean(c.values('energy', True)), 0)} | {_f(_mean(c.values('energy_hover_deviation', True)))} | "
            f"{_f(c.paper.get('energy'))} | {_f(_max(c.values('peak_speed_mps')))} | "
            f"{_f(_max(c.values('terminal_dp_m', True)), 3)} / {_f(_max(c.values('terminal_dv_mps', True)), 3)} | "
            f"{_held(c)} | {_f(_mean(solve_med), 1)} / {_f(_max(solve_p95), 1)} | {int(sum(c.values('planner_fallbacks')))} |"
        )
    return "\n".join(lines) + "\n"


def _held(c: CaseRows) -> str:
    """Docked trials that held the docking point (experiments/metrics.py: hold before the latch >= 0.5 s)."""
    if not any("hold_before_capture_s" in r for r in c.rows):
        return "-"
    from experiments.metrics import is_held

    return f"{sum(1 for v in c.values('hold_before_capture_s', True) if is_held(v))}/{c.docked}"


# ---- goals -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GoalCheck:
    goal: str
    measured: str
    met: bool
    note: str = ""


def _goal_docked(c: CaseRows, need: int, goal: str) -> GoalCheck:
    met = c.docked >= need
    note = "" if met else f"missed by {need - c.docked} trial(s): " + ", ".join(
        f"seed {r['seed']} {r['outcome']}" for r in c.rows if not r["docked"])
    return GoalCheck(goal, f"{c.docked}/{c.trials} docked", met, note)


def check_goals(results: dict[str, CampaignResults], bench: dict | None) -> list[GoalCheck]:
    out: list[GoalCheck] = []
    sc = results.get("scenarios")
    if sc is not None:
        st = sc.case("static target")
        t_max = _max(st.values("dock_time_s", True))
        cone = _max(st.values("peak_cone_violation_deg")) or 0.0
        clear = _min(st.values("min_obstacle_distance_m"))
        coll = int(sum(st.values("collisions")))
        out.append(_goal_docked(st, 10, "static target: 10/10 docked"))
        out.append(GoalCheck("static target: dock time <= 6.5 s (every trial)", f"max {_f(t_max)} s",
                             t_max is not None and t_max <= 6.5,
                             "" if t_max is None or t_max <= 6.5 else f"over by {t_max - 6.5:.2f} s"))
        out.append(GoalCheck("static target: zero peak cone violation", f"max {_f(cone)} deg", cone == 0.0,
                             "" if cone == 0.0 else f"over by {cone:.2f} deg"))
        out.append(GoalCheck("static target: obstacle clearance >= 0.5 m (chaser centre to obstacle centre)",
                             f"min {_f(clear, 3)} m, {coll} collisions",
                             clear is not None and clear >= 0.5 and coll == 0,
                             "" if clear is None or clear >= 0.5 else f"short by {0.5 - clear:.3f} m"))
        out.append(_goal_docked(sc.case("constant-velocity target"), 10, "constant-velocity target: 10/10 docked"))
    wt = results.get("wind_table")
    if wt is not None:
        for label in ("sigma 0.1", "sigma 0.3", "sigma 0.5"):
            c = wt.case(label)
            out.append(_goal_docked(c, 10, f"wind {label}: 10/10 docked"))
            t_mean, p_t = _mean(c.values("dock_time_s", True)), c.paper.get("dock_time_s")
            if isinstance(p_t, (int, float)):
                ok = t_mean is not None and t_mean <= p_t
                out.append(GoalCheck(f"wind {label}: mean dock time <= paper's {p_t:.2f} s", f"{_f(t_mean)} s", ok,
                                     "" if ok or t_mean is None else f"over by {t_mean - p_t:.2f} s"))
            cone, p_c = _max(c.values("peak_cone_violation_deg")) or 0.0, c.paper.get("peak_cone_violation_deg")
            if isinstance(p_c, (int, float)):
                ok = cone <= p_c
                out.append(GoalCheck(f"wind {label}: peak cone violation (max over trials) <= paper's {p_c:.1f} deg",
                                     f"{_f(cone)} deg", ok, "" if ok else f"over by {cone - p_c:.2f} deg"))
        out.append(_goal_docked(wt.case("sigma 1.0"), 8, "wind sigma 1.0 (the paper fails): >= 8/10 docked"))
    cs = results.get("cone_sweep")
    if cs is not None:
        out.append(_goal_docked(cs.case("cone 10 deg"), 10, "10 deg cone: 10/10 docked"))
    out += _robust_goals(results)
    px = results.get("px4")
    if px is not None:
        out += px4_goals(px)
    ph = results.get("px4_held")
    if ph is not None:
        for c in ph.cases:
            if ", PX4," not in c.label:
                continue
            out.append(_goal_docked(c, 10, f"{c.label}: 10/10 docked"))
            cone = _max(c.values("peak_cone_violation_deg")) or 0.0
            out.append(GoalCheck(f"{c.label}: peak cone violation <= 1 deg", f"max {_f(cone)} deg", cone <= 1.0,
                                 "" if cone <= 1.0 else f"over by {cone - 1.0:.2f} deg"))
    all_rows = [r for res in results.values() if res.entry.key not in _ABLATIONS for c in res.cases for r in c.rows]
    if all_rows:
        coll = sum(int(r["collisions"] or 0) for r in all_rows)
        # campaigns not rerun have no trials here: say which, so a partial count never reads as the whole
        absent = [e.key for e in CAMPAIGNS if e.key not in results and e.key not in _ABLATIONS]
        out.append(GoalCheck("no collision in any trial (all campaigns but the ablations)",
                             f"{coll} collisions in {len(all_rows)} trials", coll == 0,
                             f"counts the campaigns rerun; not counted (not rerun): {', '.join(absent)}"
                             if absent else ""))
    if bench is not None:
        ok = bench["wall_s"] <= bench["limit_s"]
        out.append(GoalCheck(f"40-trial wind table <= {bench['limit_s']:.0f} s wall ({bench['cores']} cores)",
                             f"{bench['wall_s']:.1f} s", ok,
                             "" if ok else f"over by {bench['wall_s'] - bench['limit_s']:.1f} s"))
    return out


def px4_goals(px: CampaignResults) -> list[GoalCheck]:
    """Issue 11: 10/10 on PX4 and a dock time within 20 % of the emulated one; issue 13: a held capture on PX4 with
    the cone within 1 deg."""
    out: list[GoalCheck] = []
    for case in ("static target", "wind sigma 0.5", "constant-velocity target"):
        pc, ec = px.case(f"{case}, PX4"), px.case(f"{case}, emulated")
        out.append(_goal_docked(pc, 10, f"{case} on PX4: 10/10 docked"))
        t_px4, t_emu = _mean(pc.values("dock_time_s", True)), _mean(ec.values("dock_time_s", True))
        if t_px4 is not None and t_emu is not None:
            ratio = t_px4 / t_emu
            out.append(GoalCheck(f"{case}: PX4 mean dock time within 20 % of the emulated one",
                                 f"{t_px4:.2f} s vs {t_emu:.2f} s ({(ratio - 1) * 100:+.0f} %)", abs(ratio - 1) <= 0.2))
    # the held capture with the paper's planner: the baseline of configs/campaigns/px4_held.toml, whose cases carry
    # issue 13's cone goal
    for case in ("static target, PX4, capture held 0.5 s", "constant-velocity target, PX4, capture held 0.5 s"):
        out.append(_goal_docked(px.case(case), 10, f"{case} (paper's planner): 10/10 docked"))
    return out


def _pooled_goal(goal: str, cases: list[CaseRows], share: float, cone_max: float | None) -> GoalCheck:
    """One goal over several cases pooled: >= ``share`` docked, no collision, and (if given) every trial's peak
    cone violation <= ``cone_max``."""
    trials = sum(c.trials for c in cases)
    docked = sum(c.docked for c in cases)
    coll = int(sum(sum(c.values("collisions")) for c in cases))
    cone = max((_max(c.values("peak_cone_violation_deg")) or 0.0 for c in cases), default=0.0)
    ok = trials > 0 and docked >= share * trials and coll == 0 and (cone_max is None or cone <= cone_max)
    measured = f"{docked}/{trials} docked, {coll} collisions" + ("" if cone_max is None else f", max {_f(cone)} deg")
    return GoalCheck(goal, measured, ok)


def _robust_goals(results: dict[str, CampaignResults]) -> list[GoalCheck]:
    """Issue 13's mismatch goal and issue 14's realistic ones."""
    out: list[GoalCheck] = []
    mm = results.get("mismatch")
    if mm is not None:
        for which, pick in (("new planner", lambda c: c.label.endswith(", new planner")),
                            ("old planner", lambda c: not c.label.endswith(", new planner"))):
            cases = [c for c in mm.cases if pick(c)]
            if cases:
                out.append(_pooled_goal(f"mismatch, {which}: >= 95 % docked, 0 collisions, peak cone violation "
                                        "<= 2 deg", cases, 0.95, 2.0))
    re_ = results.get("realistic")
    if re_ is not None:
        moderate = [c for c in re_.cases if "moderate, wash on" in c.label]
        if moderate:
            out.append(_pooled_goal("realistic, moderate, wash on: >= 95 % docked, 0 collisions, peak cone violation "
                                    "<= 2 deg", moderate, 0.95, 2.0))
        precision = [c for c in re_.cases if c.label.startswith("precision")]
        if precision:
            out.append(_pooled_goal("realistic precision (eps 0.05): >= 90 % docked", precision, 0.90, None))
    rx = results.get("realistic_px4")
    if rx is not None:
        camera = [c for c in rx.cases if c.label.endswith("camera, PX4") and "no camera" not in c.label]
        if camera:
            out.append(_pooled_goal("realistic, moderate, on real PX4, camera: >= 95 % docked, 0 collisions, peak cone "
                                    "violation <= 2 deg", camera, 0.95, 2.0))
    rp = results.get("realistic_px4_precision")
    if rp is not None and rp.cases:
        out.append(_pooled_goal("realistic precision (eps 0.05) on real PX4, camera: >= 90 % docked", list(rp.cases),
                                0.90, None))
    return out


def goals_table(checks: list[GoalCheck]) -> str:
    lines = ["| goal (from the issues) | measured | met | note |", "|---|---|---|---|"]
    for g in checks:
        lines.append(f"| {g.goal} | {g.measured} | {'yes' if g.met else '**no**'} | {g.note} |")
    return "\n".join(lines) + "\n"


def _strip_blank(lines: list[str]) -> list[str]:
    while lines and not lines[0].strip():
        lines = lines[1:]
    return lines


def _with_carried(checks: list[GoalCheck], results: dict[str, CampaignResults],
                  carried: Carried | None) -> list[GoalCheck]:
    """The goal rows, plus the carried document's rows for its campaigns that were not rerun (none when every
    campaign ran or nothing is carried)."""
    if carried is None or all(e.key in results for e in CAMPAIGNS):
        return checks
    return checks + carried.goals(checks)


def benchmark_section(bench: dict | None) -> str:
    if bench is None:
        return "No `runs/benchmark.json`: run `.venv/bin/python benchmarks/campaign.py --json runs/benchmark.json`.\n"
    lines = [
        f"`python benchmarks/campaign.py` ({bench['measured_at']}): {bench['trials']} trials of `{bench['campaign']}` "
        f"on {bench['workers']} worker processes, {bench['cores']} cores: **{bench['wall_s']:.1f} s wall** "
        f"(goal <= {bench['limit_s']:.0f} s), {bench['sim_s']:.0f} s simulated. The machine is shared with other "
        "work, so these timings are noisy.",
        "",
        "| case | trials | docked | sim s / trial (median) | wall s / trial (median) | real-time factor median / min |",
        "|---|---|---|---|---|---|",
    ]
    for c in bench["cases"]:
        lines.append(f"| {c['case']} | {c['trials']} | {c['docked']} | {c['sim_s_median']:.2f} | "
                     f"{c['wall_s_median']:.2f} | {c['rtf_median']:.1f}x / {c['rtf_min']:.1f}x |")
    return "\n".join(lines) + "\n"


# ---- the document ----------------------------------------------------------------------------------------------
DEFINITIONS = """\
All metrics come from SITL truth (`sitl/truth.npz` of each trial), never from the companion's own estimates
(`experiments/metrics.py` holds the code and the same definitions):

- **Dock time**: capture (the SITL's latch: interface offset <= eps_p = 0.21 m, relative speed <= eps_v =
  0.15 m/s) minus the chaser's first OFFBOARD entry. Means over docked trials.
- **Peak cone violation** (the paper's "maximum instantaneous angular violation"): with r = chaser interface minus
  target interface and a the docking axis, the approach angle is angle(-a, r); the violation is
  max(0, approach angle - cone half-angle), maxed over the samples from the first one whose lateral distance is
  under `planner.cone_lateral_threshold` (0.25 m, scaled to the cone for 10 and 20 deg, see Deviations; the
  paper's "activated when the relative lateral distance falls below a threshold") until capture; samples
  while the planner reports its docking corridor blocked do not open it, and a planner go-around restarts it
  (see the end of Deviations; neither happens in the paper's scenarios). "mean / max" are over the trials.
- **Control energy**, two forms, both over the time the chaser is in OFFBOARD until capture, with
  u = (roll_cmd rad, pitch_cmd rad, a_cmd m/s^2) decoded from the SET_ATTITUDE_TARGET frames the SITL received,
  each held until the next:
  - `E = sum ||u||^2 dt`, the paper's formula taken literally. It is dominated by g^2 x duration
    (9.81^2 x 4.4 s ~ 420), so it is ~400, two orders of magnitude above the paper's 1.24-2.87.
  - `E hover-dev = sum ||u - (0, 0, g)||^2 dt`, the deviation from hover, which shows control effort.
  Neither matches the paper's Table II column, whose units and normalisation the paper does not give; both are
  reported beside it for what they are, not as a reproduction of it.
- **Min obstacle distance**: min over the manoeuvre of |chaser centre - obstacle centre|; the paper's line is
  R_o + r_safe = 0.5 m. **Collisions**: new MuJoCo contact episodes the SITL reports of a chaser or target geom
  with an obstacle, the other vehicle before the latch, or the ground (outside a landing).
- **Terminal dp / dv**: |interface offset| and |relative velocity| the SITL's capture check measured at the latch.
- **Planner**: one Clarabel SOCP solve per SCP iteration (up to 4 per replan at 10 Hz), wall time in the
  trial's worker; fallbacks = replans whose plan is not an adopted SCP solution: no subproblem solved (the
  shifted previous plan, or brake and hover) or every step was rejected by the ratio test (the warm start is
  flown; in brackets).
"""

DEVIATIONS = """\
Three settings differ from what the paper states or implies (1-3 below: in `configs/paper.toml` with the reason
in the comment, and the ablation campaign above reruns the same seeds without them). The cost and the SCP differ
from the paper's formulation in more ways, listed first:

- **Input cost on u - (0, 0, g)**, not on u: R u'u pulls the thrust below hover at every knot, a bias the
  position cost must fight (ablation row "input cost R u'u (paper)", the same seeds as the static target;
  `planner.input_cost_about_hover`).
- **Velocity cost relative to the target's velocity** (its prediction at each knot), not towards zero: a moving
  target is tracked without a steady velocity error (ablation row "velocity cost towards zero (paper)", the same
  seeds as the constant-velocity target; `planner.velocity_cost_relative`).
- **Position tracks a standoff point, then an exponential glide down the docking axis** (1.4 s time constant),
  not the docking point: the glide arrives at capture range with a speed proportional to the remaining height
  (ablation rows "glide 1.0 s"; the standoff is the paper's "standoff point on the docking axis").
- **Trust region on the inputs only** (an infinity-norm box, in units of each input's range): the states follow
  from the inputs through the exact rows, so a box on them adds nothing the input box does not bound; at the
  initial radius 0.5 it already spans the tilt box, so it acts mainly after a rejected step.
- **Virtual control on the velocity rows only**: the position rows are the exact integration of the velocity, so
  a virtual control there is never needed for feasibility.
- **Zero-order-hold actuator-lag model**: the first-order roll/pitch and thrust lags (tau_rp, tau_t, which the
  paper does not give; `python -m sitl.tools.characterise`) are discretised exactly under held inputs.
- **One shared slack per constraint family** (obstacle rows; chaser-target distance rows), an exact L-infinity
  penalty, instead of a slack per row.
- **Capture on relative velocity** |v_c - v_t| <= eps_v, not on the chaser's own speed: for a moving target the
  latch needs the two interfaces to move together.
- **Ratio test**: a step is accepted when actual / predicted reduction >= 0; a non-positive predicted reduction
  accepts only a step that does not make the merit worse, and a replan whose every step was rejected flies its
  warm start and counts as a fallback (in brackets in the tables).

1. **Target prediction follows a wind-drifting target** (`estimator.target_drift_window_s = 0.5`, not in the
   paper). The target drifts with the wind, so it accelerates (drag k (w - v)). The constant-velocity filter,
   tuned smooth for a steady target, lags that by ~0.04 m/s and its straight-line prediction falls behind over
   the 2.5 s horizon; the chaser then descends 5-9 cm off the docking axis, and in the last centimetres before
   capture, where a few cm subtend many degrees, the approach angle leaves the cone (ablation rows "CV
   prediction"). A least-squares line through the target's reported velocities over the last 0.5 s gives the
   prediction's velocity and acceleration (`offboard/estimation/target_filter.py`); nothing else changed and no
   tolerance was loosened.
2. **Obstacle clearance 0.65 m instead of Table I's 0.5 m** (`planner.clearance`). Table I's R_o + r_safe =
   0.4 + 0.1 m bounds the chaser's *centre*, but this airframe's rotor tips reach 0.235 m from it, so a pass at
   0.5 m with a rotor towards the sphere touches it (ablation row "clearance 0.5": collisions with the rotor
   geoms). 0.65 m = R_o + the hull's bounding radius, and the planner adds `planner.obstacle_margin` = 0.10 m at
   its knots for the chord between knots and the chaser's tracking and estimation error, which the plan cannot
   see (with 0.02 m a chaser docking a target that drifts under the sphere rides the boundary: ablation row
   "margin 0.02, no corridor check", closest centre distance 0.633 m, where a rotor tip can reach the surface).
   The wider detour costs control effort (compare the hover-deviation energy of the "clearance 0.5" row with the
   constant-velocity row above).
3. **Cone sweep: the cone switch scaled to the cone** (`configs/campaigns/cone_sweep.toml`, 10 and 20 deg only).
   The cone switches on below `planner.cone_lateral_threshold` = 0.25 m of lateral offset; at the 0.6 m standoff
   height that is 22.6 deg off the axis, so for narrower cones the metric's window would open while the chaser is
   still aligning outside the cone (the planner itself latches the cone only 3 deg inside it; the dock times are
   the same either way). Those cases use standoff_height x tan(half-angle). The ablation row "cone switch at
   0.25 m" shows the unscaled numbers: its violation is that alignment phase.

One setting the paper does not give was retuned: the time constant of the final glide down the docking axis
(`planner.approach_time_constant`, 1.0 -> 1.4 s). At 1.0 s the chaser still descends at 0.21 m/s when its
interface reaches eps_p = 0.21 m, so the latch (eps_v = 0.15 m/s) waits until ~0.15 m, and in those last
centimetres a 10 deg cone leaves ~2.5 cm of lateral room, about the chaser's position-estimate noise (its 2 cm
measurements; Table I's position process noise makes the filter follow each sample). At 1.4 s it arrives at
0.21 m with 0.15 m/s and the latch closes on arrival. Ablation rows "glide 1.0 s": the same seeds before.
Even so, the 10 deg cone is crossed in the last ~20 cm of a few trials: that band is about the chaser's
position-estimate noise. With less position process noise in the chaser filter than Table I gives, the estimate
is smoother (ablation row "chaser position process noise 0.01"); that would be another deviation from Table I,
and it is not taken.

One behaviour the paper does not have was added, for a case it does not run (scenario "target passing under the
obstacle"): the planner does not start the final descent, and releases a latched cone, while an obstacle is
within its clearance + `planner.corridor_margin` of the segment from a predicted docking point up to its standoff
point (`planner.corridor_check`). Without it the descent beside the sphere trades the cone and the chaser-target
distance against the obstacle (ablation rows "no corridor check"). It changes nothing in the paper's scenarios,
whose target is 2 m from the sphere. The cone-violation window follows the planner there: it stays shut while
the planner reports the corridor blocked (the chaser is holding beside the standoff, not approaching).

A manoeuvring target, which the paper does not fly either (scenario "circling target": 0.5 m/s on a 0.8 m radius,
0.31 m/s^2 towards the centre, plus the wind drift), is where the target-drift fit of deviation 1 matters most:
the same fit that follows a wind-drifting target follows the turn (ablation row "circling target, CV
prediction": the straight-line prediction of the plain CV state, which crosses the cone). Since the kinematic
target's disturbance is mean-reverting (`[sitl.target_hold]`: its deviation from the nominal motion relaxes back
instead of random-walking), the circling case docks in 4.59 / 4.86 s (mean / max) on the same seeds where it took
5.88 / 11.61 s with the unbounded random walk, whose two long trials had begun with the docking corridor blocked.
**A plant and a world the model does not know** (issues 13 and 14). Campaign cases can change the simulated
vehicle without telling the companion (`sitl_overrides`, merged over `overrides` for the SITL only), and the
emulated attitude loop can be detuned on the plant side (`sitl.attitude.time_scale`: every pole of the cascade
divided by it). On the paper's world the planner as it was already holds such a plant: the mismatch campaign (mass
+-20 %, hover thrust +-15 %, attitude loop twice as slow, 40 ms more telemetry latency, 0.5 deg attitude noise,
and all of it at once in the bad direction) docks 80/80 with no collision and 0.00 deg peak cone violation, dock
time 4.51-5.11 s (the disturbance state w absorbs the thrust and mass errors: it is an acceleration, not a wind
through drag). The realistic world is where it fails: turbulence, the wash, a flying target and sensor errors
(campaign "realistic" before the switches below: moderate turbulence with the wash on, static target 9/10 with
25.75 / 79.16 deg mean / max peak cone violation, constant-velocity target 10/10 with 43.04 / 105.19 deg and 9
collisions; 37 collisions in its 90 trials). Six planner and estimator switches, a relative sensor (10), a turning
target prediction (11) and a velocity-bias state in the relative track (12), all off in `configs/paper.toml` and on
in `configs/realistic.toml`; `configs/campaigns/realistic_ablation.toml` turns
each off alone on the moderate, wash-on static and constant-velocity cases (below, "off:" docked, peak cone
violation mean / max, static then constant-velocity, measured with all the others on, on the emulated vehicle before
the two steps of the next paragraph; all on: 10/10, 1.38 /
13.83 deg and 10/10, 0.00 / 0.00 deg; the planner before them all: 10/10, 24.21 / 77.53 deg, 3 collisions and
10/10, 57.56 / 105.18 deg, 11 collisions). No tolerance changed (eps_p, eps_v, the cone and the margins are the
configured ones). On these seeds several switches are no longer a clear gain: without the capture hold (5) the
static case's maximum is lower and the constant-velocity case worse; without the standoff dwell (8) or the
hover-thrust estimate (9) both cases are about as good; without the velocity-bias state (12) both are better here
(and the same over seeds 1-20). Each difference is one or two trials, and over seeds 1-20 about one trial in ten of
every variant crosses the cone by more than 2 deg; they are kept on for the reasons given and not claimed as gains.
The ablation table is the run of 2026-12-25 with 20 and 21 (each row one switch off, the others on; all on is campaign
"realistic": static 10/10, 0.00 / 0.00 deg, mean dock time 6.57 s; constant velocity 10/10, 0.00 / 0.00 deg, 6.31
s; precision 10/10, 9.60 s). On these ten seeds the rows read: the planner before them all 10/10, 42.76 / 95.91 deg
with 3 collision episodes and 10/10, 51.87 / 117.47 deg with 5; without the docking camera (10) 10/10, 2.22 / 14.52
and 9/10, 3.45 / 17.45 deg; with Table I's lateral weight (13) 10/10, 2.36 / 17.43 and 10/10, 2.31 / 15.89 deg;
with Table I's disturbance noise (4) or the held prediction acceleration (6) one trial over 2 deg in one or both
cases (up to 8.65 deg); without the target keep-out (17) 57 collision episodes (moderate, the target's rotors on
the obstacle) and 1 (severe). With the filter fed the thrust of now (20) the two moderate cases are at 0.00 deg as
with it (6.58 and 6.31 s), and the precision case docks 8/10 (6 of 10 over 2 deg, 9.13 s) against 10/10. Without
the capture hold (5) both cases dock sooner (4.96 and 5.08 s), one trial over 2 deg in the constant-velocity one;
without the latency compensation (7), the standoff dwell (8), the hover-thrust estimate (9), the turn prediction or
the looser target process noise (11) or the velocity-bias state (12) the rows are at or within a trial of all on:
on this lockstep those are not measured gains on these seeds, and they are kept on for the reasons given in their
items, not claimed. The rows "command-latency lead and lateral weight 10" (left off for PX4's sake, the end of
"Deviations") read 0.29 / 2.91 and 0.86 / 5.31 deg here (static, flying circling). The table before (on the lockstep
that held every frame 30 ms, with 20 at 0.07 s): all on static 2.46 / 24.55 deg, constant velocity 0.64 / 6.45;
the planner before them all 36.20 / 101.62 and 62.27 / 114.59 deg with 4 and 4 collision episodes; without the
camera 9/10 and 9/10; without the latency compensation 4.22 / 27.09 and 9/10, 5.36 / 53.57 deg; with the filter fed
the thrust of now 5.99 / 59.86 and 1.82 / 18.21 deg, precision 9/10 either way. The one before that (commit
`6887a06`, on the lockstep whose commands acted at once) had every row but four at 10/10 and 0.00 deg.

**The emulated vehicle measured against PX4** (issue 14; `configs/campaigns/realistic_plant.toml`, table above).
The precision case docked 5/5 on real PX4 and 1/10 on the emulated flight controller, so for it the emulator was
the harder plant, not the upper bound it is meant to be. Two of its parts were not PX4's, and both are now measured
against PX4 SITL (`../shared/px4`, both vehicles, the same MuJoCo world) and set from it in `configs/realistic.toml`:
- *The estimate's error.* `python -m experiments.estimate_errors RUN...` compares the position and velocity a
  vehicle reports with the truth log: EKF2's `vehicle_local_position` from a PX4 vehicle's ULog, the
  LOCAL_POSITION_NED an emulated vehicle sent from its tlog. PX4's (moderate, the 30 camera trials of
  `realistic_px4`, whole flights, medians, chaser / target): position 1.13 / 0.95 cm with a 1/e time of 1.8 s,
  velocity 1.08 / 1.10 cm/s and 1.3 / 1.6 s, and no white part to speak of (0.07 mm and 0.2 mm/s from one 8 ms
  sample to the next). The emulated vehicle sent the paper's white noise instead, 2 cm and 2 cm/s per message (on the last 6 s of
  each flight: std 2.1 cm, 1/e time 0.02 s, 20 mm from one message to the next, against PX4's 0.7-0.8 cm, 0.7 s and
  0.07 mm). It now sends a smooth, correlated filter error (`[sitl.sensors] filter_error_std / filter_error_tau_s`:
  1 cm / 1.7 s and 1 cm/s / 1.4 s, a second-order Gauss-Markov process, `sitl/wire/sensor_errors.py`) and no white
  noise, on top of the slow 3 cm bias it had. On the same 6 s windows: 0.7-0.9 cm, 0.5-0.6 s; with the profile's
  20 ms latency switched off 0.7 cm, 0.6-0.7 s and velocity 0.6-0.7 cm/s, 0.5-0.6 s, PX4's figures (the 20 ms
  latency, which PX4's own stamps do not have, adds the acceleration times 20 ms; the remaining 0.6 mm of white part
  is, by my estimate and not measured, the tlog's millisecond stamps at these speeds, 0.5 m/s x 1 ms). The paper's white noise stays in `paper.toml` for the
  reproduction.
- *The Hold.* The emulated position controller flew `paper.toml`'s gains (P 2 / 2.5, velocity PI 4-5 / 2), about
  twice PX4's defaults, which our PX4 build's ULog lists (MPC_XY_P 0.95, MPC_Z_P 1.0, MPC_XY_VEL_P/I/D_ACC 1.8 /
  0.4 / 0.2, MPC_Z_VEL_P/I_ACC 4.0 / 2.0, MPC_TILTMAX_AIR 45). It now has PX4's D term on the measured velocity's
  derivative (MPC_VELD_LP 5 Hz) and `configs/realistic.toml` flies PX4's gains. The flying target's horizontal speed
  over the last 8 s of a trial (median / 95th percentile, medians over 10 seeds), static target at moderate: PX4
  0.13 / 0.27 m/s, emulated before 0.08 / 0.17, now 0.17 / 0.35; circling: PX4 0.58 / 0.80, before 0.53 / 0.67, now
  0.67 / 0.87 m/s. The emulated target was held 1.5-2 times tighter than PX4 holds it; it is now a little looser.
- *And the other way: PX4's GNSS.* The emulated vehicles' estimates carry a slowly wandering 3 cm offset over 60 s
  (`[sitl.sensors.position] bias_*`, a GNSS- or vision-like error); our PX4 vehicles' simulated GNSS had none (white
  2 cm per fix), so EKF2's output had no slow error. HIL_GPS now carries the same offset (`[sitl.px4.noise]
  gps_bias_std_m / gps_bias_tau_s`, 3 cm / 60 s in `configs/realistic.toml`; EKF2's position follows the GNSS one).
  The PX4 tables are measured with it. Without it (the run before, same code otherwise): moderate with the camera
  static 10/10, 0.95 / 9.20 deg, flying constant velocity 10/10, 6.79 / 49.56, flying circling 10/10, 1.90 / 12.71
  (1, 2 and 2 of 10 over 2 deg; with it 1, 2 and 3); precision 10/10 either way. EKF2's position error over whole
  flights grows from 1.13 / 0.95 to 1.29 / 1.10 cm (chaser / target).
- *The loop rates.* The emulated flight controller ran its rate, attitude and position loops on every 1 kHz physics
  step. PX4 runs its rate and attitude controllers on each gyro sample (HIL_SENSOR every 4 ms here: 250 Hz) and its
  position controller on each local-position estimate (vehicle_local_position is logged at 125 Hz in our PX4 SITL's
  ULog; the logged rate, which I take for the estimate's), the motors holding the last
  output in between. `[sitl.attitude] loop_rate_hz` and `[sitl.position] loop_rate_hz` now set them (0: physics
  rate, as `paper.toml` keeps); `configs/realistic.toml` runs 250 and 125 Hz. The loops are the same; the cascade's
  response to a 10 deg roll step settles within 0.3 s either way (tests/test_sitl_loop_rates.py). Over seeds 1-20 of
  the five moderate cases 2 of 100 trials cross the cone by more than 2 deg with them, 1 of 100 without (probes, on
  the planner of 14, before 15 and 16), and the rows "1 kHz loops" above are within a trial of the rows with them.
  It also makes the emulated vehicle cheaper to simulate: the per-trial real-time factor on `configs/realistic.toml`
  went from 4.83 / 4.51x to 5.23 / 5.28x (`benchmarks/sitl.py --runs 1 --px4-runs 0 --realistic-runs 3`, the
  commit before and this one alternated in one run); on the final code (with 15 and 16) 4.93, 5.32 and 5.04x in three runs, against 4.87 and 4.70x for the code before this step alternated with the first two. A week later
  the machine ran about 1.7x slower (the same commit's realistic campaign: 118 s against 71 s): 3.04x on the code of
  17-18 against 3.12x for the code before them, alternated in one run (paper profile 3.97 and 3.88x): below 5x that
  day, and no slower than before.
- *The flight controller on its estimate.* PX4 flies on EKF2's estimate. The emulated flight controller flew on
  truth, and only its telemetry carried the estimate's errors: its Hold stood still where PX4's wanders with its
  estimate's error, and its attitude loop levelled the true attitude where PX4's levels its estimated one.
  `[sitl.sensors] flight_controller_on_estimate` (on in `configs/realistic.toml`) now flies the position loops (Hold,
  Land, OFFBOARD position) on the position and velocity with their bias and filter error, and the attitude loop on
  the attitude with its bias. It leaves out the per-message white noise and the telemetry's latency: the controller
  reads the estimator's current output (tests/test_sitl_realism_sensors.py: a Hold told to a point flies it off by
  the bias and reports the point, on truth the reverse; a level attitude command flies the attitude bias). On the
  planner before 19, rows "flight controller on truth" against campaign "realistic": precision 10/10 either way,
  7.98 s mean dock time and 5 of 10 over 2 deg on truth, 8.10 s and 3 of 10 on the estimate; static 5.93 and 6.01 s,
  none over 2 deg; circling flying target 6.54 and 7.50 s, none and 1 of 10 over 2 deg. That one (seed 4, 22.7 deg) is PX4's kind of crossing,
  seen on the emulated vehicle for the first time on these seeds: after a go-around, the target sank in the wash at
  0.3 m/s and then rose at 0.39 m/s into a chaser 8 cm off its axis, 6 cm above the docking point (19 answers
  it). With 19-21 (the table above): precision 9/10 on truth, 9.87 s, 8 of 10 over 2 deg, against 10/10, 9.60 s
  and 7 of 10 on the estimate; static 6.77 and 6.57 s and circling flying target 7.59 and 7.39 s, none over either
  way (with 19 and 20 on the lockstep that held every frame 30 ms: precision 8/10 on truth with a rotor contact, 9.55
  s, 2 of 10 over, against 9/10, 11.36 s and 5 of 10 on the estimate; static and circling 1 and 2 of 10 over either
  way).
- *The companion's compute time.* A lockstep trial steps the physics one telemetry period (20 ms), then the
  companions, on a clock that stops while they compute: the chaser's commands acted the moment it had them. In real
  time (the multi-process runs, PX4) the companion answers each sample at once from the plan in force and replans
  after answering (set-up and Clarabel solves: 17-21 ms median, 23-27 ms p90 in two runs of the PX4 camera rows of `realistic_px4`;
  29-30 ms median in earlier PX4 runs), so the sample that arrives meanwhile is answered when the replan is done.
  `[sitl.wire] lockstep_replan_compute_s` (0.03 s in `configs/realistic.toml`, 0 in `paper.toml`) holds what the
  chaser companion writes for that long after each replan (Deviations 21); before it, `lockstep_command_delay_s`
  (0.03 s) held every frame that long, also those of the four samples between replans, for which real time computes
  nothing long (the target's companion computes in well under a millisecond and is not held; the multi-process runs
  ignore both). Rows "commands act at once" undo both, rows "every frame held 30 ms" put the lockstep before back,
  with the filter's delay identified on it (0.07 s). Precision: 9/10 (9.39 s, 4 of 10 over 2 deg) at once, 10/10
  (9.60 s, 7 of 10) with the replan's time, 9/10 (9.61 s, 2 of 10) with every frame held; static and circling
  flying target none over 2 deg at once and with the replan's time, 1 of 10 each with every frame held (seed 3, 24.6
  deg; seed 5, 46.1), which repeats the campaign run on commit `649964b` trial for trial (40 trials, six metrics each). The lockstep of every frame
  held was harder than PX4 by 30 ms on four samples of five; the one before it (at once) easier by the replan.

Each step alone and both (the same seeds; "both" is campaign "realistic"), first with Table I's lateral weight (as
the steps were made; probes on the same campaign file): the precision case docks 1/10 before both, 3/10 with the
white noise and PX4's Hold, 8/10 with the smooth error and the stiff Hold, and 10/10 with both (19/20 over seeds
1-20; on PX4 10/10, campaign "realistic_px4_precision", 0 collisions). The estimate's white noise was what kept the
emulated precision case from docking: the chaser's disturbance estimate differentiates it (the plans' disturbance
changed 0.21 m/s^2 rms from one replan to the next before both, 0.10 with both and 0.14 on PX4; medians of the 10
precision trials, first 3 s of each mission; with the lateral weight of 13 the chaser's own livelier manoeuvres put
it at 0.23 here and 0.29 on PX4). At moderate the two steps moved the cone counts by a trial or two
either way (static 1, 0, 3 and 1 of 10 trials over 2 deg: before both, white noise, stiff Hold, both; circling
flying target 1, 1, 2, 2), and over 20 seeds they made the cone harder (below). The table above is on this page's
current planner and estimator (13-21) and on the lockstep that spends the chaser companion's replan time where real
time spends it (21; rows "at once" undo it, rows "every frame held 30 ms" put the lockstep before it back), with the
loop rates as the third step and the flight controller on its estimate as the fourth (the first three rows keep it):
before the three, white noise, stiff Hold, 1 kHz loops, on truth, at once, all: precision 8/10, 8/10, 10/10, 10/10,
9/10, 9/10 and 10/10 docked; static 3, 0, 0, 0, 0, 0 and 0 of 10 over 2 deg; circling flying target 2, 0, 1, 0, 0,
0 and 0; no collision in any row. The filter's 0.03 s (20) stays in the companion in every row, the rows "at once"
included, whose plant holds nothing back (the rows are plant changes the companion is not told of). Before 21 (the
run of 2026-12-25 on the lockstep that held every frame 30 ms, the filter at 0.07 s): precision 0/10, 5/10, 7/10,
10/10, 10/10, 9/10 and 9/10; static 8, 3, 6, 0, 2, 0 and 1 of 10 over; circling flying target 7, 4, 5, 0, 2, 0 and
1; a collision in the precision and the circling rows with the stiff Hold and in the circling row on truth. Before 20
(the run of 2026-12-22): precision 2/10, 3/10, 4/10, 9/10, 8/10, 10/10 and 9/10; static
7, 2, 8, 0, 1, 0 and 1 of 10 over; circling flying target 5, 2, 4, 1, 2, 0 and 2; collisions 3, 5 and 4 in the first
three precision rows, 2 in the static row before the three and 1 in the precision row on truth. With every frame
held 30 ms every step toward PX4 weighed more than it did. On the
lockstep whose commands acted at once (the run of `6887a06`) the same rows read: precision 7/10, 8/10, 10/10,
10/10, 9/10 and 10/10; static 1, 0, 0, 0, 0 and 0; circling flying target 1, 0, 0, 0, 0 and 0; one collision, in
the precision row with the white noise (seed 5; the target's own collision of the next sentences is gone with 17). On 13-18 the same rows read: precision
2/10, 2/10, 10/10, 10/10, 10/10 and 10/10; static 1, 0, 1, 0, 0 and 0; circling flying target 1, 0, 1, 0, 0 and 1;
no collision. PX4's looser
Hold lets the flying target be blown off its path: in the circling case, seed 3, gusts of up to 7.8 m/s carried it
1.1 m outside its circle and one of its rotors touched the obstacle (the one collision of the realistic campaign; the
target's own, with the chaser 0.6 m above it, following). Its mechanism: the Hold's slow velocity integrator
(MPC_XY_VEL_I_ACC 0.4) had wound up against 5-6 m/s of wind along +x; when the gust turned to -y within 3 s it drove
the target along -x at 1 m/s, 0.5-1.2 m past its setpoint, into the obstacle. The target's companion now keeps its path
setpoints out of a shell around each mapped obstacle (17 below). Every number in items 4-12 below was measured on the
emulated vehicle before these steps; the ablation table above is the current profile.

4. **Chaser disturbance process noise 5.0 instead of Table I's 0.5** (`estimator.chaser_process_cov`, realistic
   only). Moderate Dryden turbulence (sigma_u 3 m/s at 10 ft) plus gusts moves the disturbance acceleration far
   faster than the paper's random walk; with Table I's value the filter's w lags each gust and the chaser is
   pushed off the docking axis in the last decimetres (off: 10/10, 15.46 / 94.91 deg and 10/10, 8.39 / 38.63 deg).
   20 was noisier and docked 9/10 in both cases (a probe, not in the campaign).
5. **The final glide levels off inside the capture sphere** (`planner.capture_hold_fraction`, 0.45 when this
   item was measured: at 0.45 eps_p, 9.5 cm, above the docking point instead of at it; 0.55 since 18, 0.75 since 19; a chaser below that height gets a reference that
   climbs back the same way). The latch closes there once the relative velocity is under eps_v. Gliding onto the
   docking point puts the chaser where a few centimetres of position error it cannot see subtend tens of degrees:
   the two vehicles' own sensor biases (3 cm each, `[sitl.sensors]`; the companion's relative position is off by
   3-9 cm per axis in these seeds, without the docking camera of 10) and a target bobbing in the wash (off: 10/10,
   1.58 / 7.05 deg and 10/10, 1.59 / 7.49 deg: mixed, as it was before the camera, 2.77 / 13.47 and 11.96 /
   46.88; before the thrust-scale estimate (9) it helped both, and it is what keeps the chaser off a target that
   bobs up into it). 0.6 left an adverse vertical bias outside the sphere (timeouts, 9/10 in both cases); 0.3 with
   a creep through the sphere (`planner.approach_creep_mps`, kept as a switch, off) was no better (probes).
6. **The target prediction's acceleration fades** (`estimator.target_accel_decay_s` = 0.3 s): a flying target's
   acceleration is its own position hold fighting gusts and the wash, a transient; 0.5 a t^2 of the 0.5 s drift
   fit over the 2.5 s horizon put the predicted docking point a metre or more away (median distance of a plan's
   last knot from the docking point 1.5 m before, 0.5 m with it; off: 10/10, 3.78 / 18.04 deg and 10/10, 1.79 /
   14.28 deg).
7. **Delay-aware first knot** (`estimator.telemetry_latency_s` = 0.02 s, the realistic telemetry's latency, as
   `dock-characterise` would identify it): the chaser's estimate is carried over the latency through the planner's
   model under the commands in force, and the target's prediction starts that much later
   (`offboard/estimation/latency.py`; off: 10/10, 1.42 / 12.97 deg and 10/10, 0.49 / 4.88 deg). At 20 ms this is
   within the spread of 10 seeds: kept for larger latencies, not claimed as a gain.
8. **Wash-aware approach: a 1 s dwell at the standoff** (`mission.standoff_dwell_s` = 1.0; 0.6 m above the target,
   inside the wash's potential core) so the target's own hold has absorbed the thrust loss before the final
   descent (off: 10/10, 1.81 / 10.79 deg and 10/10, 0.00 / 0.00 deg; before the camera 9/10, 5.37 / 25.51 and
   10/10, 9.23 / 54.44).
9. **Online thrust-scale (hover-thrust) estimate** (`estimator.hover_thrust_tau_s` = 1.5 s, like PX4's
   MPC_USE_HTE; `offboard/estimation/hover_thrust.py`): the slow part of w along the thrust axis is taken as a
   thrust-scale error and the thrust commands are divided by the scale, so a heavier or weaker vehicle than
   configured gets the thrust limits and tilt gains the planner plans with (w alone is right at hover but leaves
   the planner's thrust limit at k x planner.thrust_max: at k = 0.72 barely above hover). Off: 10/10, 1.26 / 12.61
   deg and 10/10, 0.00 / 0.00 deg; before the camera, with it the realistic campaign had no collision (without it
   12: 1 in severe turbulence, 11 in the precision case), and on the combined mismatch in the realistic world
   (`configs/campaigns/mismatch_realistic.toml`) it is what keeps the heavy, weak chaser off the target.
10. **A docking camera and the relative track** (`[sitl.docking_camera]`, `[estimator.relative]`; a sensor the
   realistic chaser carries, not a planner setting). Each vehicle's estimate has its own slowly wandering bias
   (3 cm, `[sitl.sensors]`), independent of the other's, so the relative position from the two estimates is off
   by several centimetres: the cone's width at capture height. Docking and precision-landing systems close the
   last metre on a relative sensor. The SITL's camera (`sitl/wire/docking_camera.py`) looks down from the chaser
   and detects a fiducial on the target: 30 Hz, 40 ms latency, 50 deg half field of view, 0.05-4 m, noise 3 mm +
   1 % of range per axis, 5 % of frames lost; it reports MAVLink LANDING_TARGET in body FRD (position_valid, type
   vision fiducial). The companion (`offboard/estimation/relative_track.py`) tracks the target relative to the
   chaser with a constant-velocity Kalman filter per axis on the truth time axis, fed by the detections (rotated
   with its attitude estimate, gated at 5 sigma) and by the two estimates' relative velocity, and plans against
   the target where the camera sees it (no detection for 0.5 s: the estimates alone). The relative position the
   planner uses is then off truth by a median 8.6 mm (largest axis) against 120 mm from the two estimates
   (tests/test_docking_camera.py, light turbulence, seed 1). Off: 9/10, 6.77 / 43.53 deg and 10/10, 1.77 / 13.18
   deg. On a PX4 vehicle it is a MAVLink component of its own (MAV_COMP_ID_CAMERA) on the docking latch's link,
   stamping its detections on PX4's boot clock (`sitl/docking_camera_device.py`).
11. **A turning target prediction, and a target filter that follows a flying target** (`estimator.target_turn_window_s`
   = 1.5 s; `estimator.target_process_accel_std` = 0.1 instead of Table I's 0.02; `offboard/estimation/
   target_filter.py`). Replayed on the circling campaign's truth, the straight (fading) prediction ran off along the
   tangent: median 12 cm off at 1 s and 85 cm at the 2.5 s horizon, and the cone, built on the predicted docking
   points, held the chaser outside the real one. The prediction now turns at the rate of the reported velocities'
   heading over 1.5 s (a coordinated turn: constant speed and rate; 9 cm at 1 s, 29 cm at 2.5 s), gated to targets
   faster than 0.2 m/s and rates significant (3 standard errors) and under 1.5 rad/s, so a hovering target is never
   turned. Table I's white acceleration is matched to the paper's slowly drifting target; on one that circles and
   bobs in the wash the filter's velocity lagged the turn by 5.4 cm/s outward (9.6 cm/s rms vertically), and in one
   trial its gate lost the target in the wash (abort, standoff, 38 deg); at 0.1: 0.4 and 2.5 cm/s, no loss. Off
   (circling, constant velocity): without the turn 10/10, 4.77 / 17.98 deg and 10/10, 0.00 / 0.00 deg; with Table I's
   0.02 static 10/10, 0.25 / 2.50, constant velocity 10/10, 1.10 / 11.04, circling 10/10, 6.16 / 60.00 deg. Over
   seeds 1-20 (probes, before 12) the circling target crosses by more than 2 deg in 1 of 20 trials with both, 4 with
   the turn only, 7 with 0.1 only and 11 with neither (with 12 too: 1 of 20).
12. **A velocity-bias state in the relative track** (`estimator.relative.velocity_bias_std` = 0.015 m/s, a
   Gauss-Markov state over 30 s; `offboard/estimation/relative_track.py`). The estimates' relative velocity, which
   the track fuses with the camera's positions, carries the two vehicles' velocity biases (0.01 m/s each,
   `[sitl.sensors]`); as a state, observable through the camera, it comes out: on the precision case (light, seed 1)
   the relative velocity's mean error went from -0.013 / -0.023 m/s (x / y) to -0.003 / -0.004 and the relative
   position's rms error from 5-8 mm to 3-5 mm. On docking it is no gain: off 10/10, 0.11 / 1.08 deg and 10/10, 0.08 /
   0.83 deg on these seeds, and over seeds 1-20 6 of 60 moderate trials (static, constant velocity, circling) cross
   by more than 2 deg with it and without it.

13. **Lateral position weight 30 instead of Table I's 2** (`planner.weights.q` = [30, 30, 5] in
   `configs/realistic.toml`, [30, 30, 15] since 19; this item, unlike 4-12, measured on the current emulated vehicle). With Table I's q a 10
   cm lateral error costs the planner what a 0.1 rad tilt costs (r = 2), so in gusts it let the target's loose hold
   and the wash carry the chaser 7-14 cm off the docking axis into the capture sphere: over seeds 1-20 of the five
   moderate cases (static, kinematic constant velocity and circling, flying constant velocity and circling) 23 of
   100 trials crossed the cone by more than 2 deg. With 30: 4 of 100 (three of them, static seed 3 and flying
   circling seeds 14 and 16, are the planner's own sideways step of item 14, not a gust), with 100: 3 of 100; the
   precision case 20/20 at both (19/20 with 2). The price is control effort: the hover-deviation energy of seeds 11-20
   rises from 8-12 to 31-39 at 30 and 46-59 at 100 (the paper's E, dominated by g^2 x duration, by about 4 %); 30 is
   kept, and a weight between 2 and 30 was not measured over 20 seeds (10: 4 of 30 over 2 deg on seeds 11-20 of the
   static, constant-velocity and flying circling cases, against 3 at 30 and 13 at 2). Probes (seeds 1-20); the
   campaign rows above, PX4's included, are with it (and with 15: outside the cone Table I's weights again).
   Ablation rows "Table I lateral weight": the campaign before it.
14. **A chaser in the cone climbs straight up when the docking corridor blocks** (`offboard/planning/planner.py`
   `_detour`; both profiles, it changes nothing in the paper's scenarios). A flying target held by PX4's gains
   drifts up to a metre in the gusts; when its predicted docking corridor came within an obstacle's clearance during
   the final descent, the planner released the cone (as it should) and, the chaser being less than half the standoff
   height above the docking point, sent it around the target as if it were beside or below it: 0.7 m sideways at
   full tilt (35 deg commanded at once), from 0.2-0.3 m above the docking point. That step, not a gust as this page
   said before, was the 45.9 deg of static seed 3 and the 16.2 deg of flying circling seed 14. A chaser above the
   docking point and inside the cone now climbs straight up the axis to the standoff point (nothing of the target
   is above it); one beside or below the target still goes around. Seeds 1-20 of the five moderate cases, the
   emulated vehicle of the plant paragraph above (1 kHz loops): 4 -> 1 of 100 over 2 deg (left: kinematic constant
   velocity seed 17, a target bobbing up into the chaser at 0.37 m/s in the last 10 cm); with the loop rates 2 of
   100 (the same seed 17 and kinematic circling seed 17). The precision case 20/20 before and after. Probes; the
   campaign rows above are with it.
15. **Table I's position weights outside the cone** (`planner.weights.q_outside_cone` = [2, 2, 5] in
   `configs/realistic.toml`, `q` = [30, 30, 5] of 13 kept for the cone's knots; one solver, its P values switched in
   place when the cone switches). With the lateral weight everywhere the transfer to the standoff was a 3-4 m/s
   sprint that overshot the standoff point by 0.4-0.6 m; the paper's cone window opens on the first pass within
   `cone_lateral_threshold` (0.25 m) of the axis, so the chaser swinging back out at 0.6 m above the docking point
   counted as a cone crossing. Over seeds 1-20 of the five moderate cases (with 16 below): 8 of 100 over 2 deg, four
   of them such early swings (static seeds 10 and 19, flying constant velocity seeds 10 and 19, at 1.6-2.7 s);
   with Table I's weights outside the cone 4 of 100, none early (static 14, kinematic constant velocity 17, flying
   constant velocity 14, flying circling 18: all in the last 0.1 s before the latch, 5-16 cm above the docking
   point). The precision case 20/20 either way. Probes on the emulated flight controller (PX4 flew the campaign
   "realistic_px4" with it, below, not these 100 trials); the campaign rows above are with it.
16. **The companion's thrust model follows who flies the vehicle** (`offboard/app/companion.py`,
   `VehicleSession.commands_fly`; both profiles; found on PX4). PX4 accepts OFFBOARD only once setpoints stream, so
   the companion streams them for a moment while PX4 still holds in AUTO.LOITER, and PX4's heartbeat, at 1 Hz, tells
   the switch up to a second late. The chaser filter's thrust model took every streamed command as flown; while PX4
   held on its own the difference went into the disturbance estimate, which swung between +0.4 and -1.3 m/s^2 on the
   vertical from one replan to the next (PX4, moderate, static target with the camera, seed 7: the replans, replayed
   offline from the run log, reproduce it). With the obstacle between the chaser's start and the target, the plans
   flipped between over and under it with the estimate; once OFFBOARD took, the chaser flew an "under" plan down to
   0.28 m, left the companion's geofence, was handed to PX4's Hold and drifted into the target (91 contact
   episodes, not docked; the first run of the PX4 campaign on this page's code before this fix). Now the companion
   models its commands only when the heartbeat says OFFBOARD or PX4 has accepted its OFFBOARD request since the last
   heartbeat (the ack arrives within two 20 ms steps of the switch, test), and before that the thrust that holds the vehicle level
   at its measured tilt (tests/test_companion_thrust_model.py). On the emulated vehicle the window is one 20-40 ms
   step: the first disturbance estimate moves by 0.4 m/s^2 on the vertical (-0.27 -> +0.11, paper world, calm air,
   seed 1), and that alone moved the moderate
   counts over seeds 1-20 from 2 to 8 of 100 over 2 deg before 15 (which trials cross is that sensitive to a first
   replan: their gusts decide). "A held capture on real PX4" was rerun with it: static 10/10 at 0.00 deg as
   before; constant velocity 9/10 in the first run (10/10 before; the table above, a second run on this page's code,
   reads 10/10, 0.00 deg): in seed 9 the chaser followed the target 0.21-0.40 m above the
   docking point for 50 s, never inside the 0.21 m capture sphere, until the target's path reached the geofence. The
   two EKF2 heights drifted apart: from 22 s on the chaser's estimate read 0.02-0.15 m low and the target's 0.10-0.14 m
   high (the plan records against truth), so the companion planned on a relative height of 0.10-0.14 m where the true
   one was 0.21-0.39 m. This profile has no docking camera to see it (the realistic one has); it is PX4's estimate, not
   the thrust model. "Real PX4 in the loop" (issue 11) was rerun with it (and with 17-18, which its profile does not
   use) on this page's code.
17. **The flying target's companion keeps out of the map's obstacles** (`mission.target_keepout`,
   `offboard/app/target_keepout.py`; on in `configs/realistic.toml`, off in `paper.toml`; the target's behaviour,
   not the chaser's). Inside a shell of obstacle radius + rotor tips + `target_keepout_margin_m` (0.6 m) around
   each obstacle the target's path setpoint loses its velocity toward the obstacle, gains one away (5 m/s per m of
   depth) and its position setpoint stays outside the shell; PX4's collision prevention (CP_DIST, position mode,
   for an obstacle a range sensor sees) likewise touches only the velocity toward the obstacle (scaling it down as
   the vehicle nears the limit) and repels a vehicle pushed inside it. The nominal paths stay outside the shells; only a target
   blown off its path is touched. The circling flying target of seed 3 (above) came within 0.62 m of the obstacle's
   centre and touched it (a rotor: contact at 0.64 m); with a 0.35 m margin 0.67 m, with 0.6 m 0.89 m (severe:
   0.59 -> 0.81 m) and no contact. Over seeds 1-20 of the flying targets (moderate constant velocity and circling,
   severe circling; a probe with the 0.35 m margin) the keep-out changed only seed 3; with 0.6 m it also acts in
   circling seed 2 (dock time 8.92 s against 9.84 s without it at moderate, 10.32 against 10.05 s at severe; the
   campaign rows against the ablation rows, on the flight controller flying on truth). On real PX4 it never acted in the 30 flying-target trials of
   "Realistic world on real PX4" (no keep-out line in any target log). In a lockstep test a target flown straight at the
   obstacle hits it without the keep-out and stops 0.24 m inside the shell with it (tests/test_target_keepout.py).
   Ablation rows "no target keep-out": the campaign without it. On the flight controller flying on its estimate
   (the plant paragraph) the target's Hold wanders more, and without the keep-out its rotors touch the obstacle:
   33 collisions over the ten seeds at moderate and 10 at severe (5 and 2 on truth); with it, none.
18. **The capture hold 2 cm higher** (`planner.capture_hold_fraction` 0.55 instead of 0.45, 11.6 cm above the
   docking point). The remaining crossings of 15 were all in the last 0.1 s before the latch: inside the capture
   sphere the latch waits for the relative speed to fall under eps_v, and there a target bobbing up in the wash
   (0.38 m/s at flying circling seed 18) rose into a chaser 5 cm off its axis, where at 7.5 cm of height 5 cm is
   34 deg. Seeds 1-20 of the five moderate cases (100 trials): 0.45, 0.55, 0.65 and 0.75 left 4, 1, 1 and 0 trials
   over 2 deg, at a mean dock time 0.1, 0.8 and 1.1 s longer than 0.45's for the three higher ones; the precision
   case (eps_p 0.05, where the hold is 2.25-3.75 cm) docked 20, 20, 19 and 18 of 20. 0.55 is kept. The reason 0.6 was
   refused before (an adverse sensor bias left outside the sphere: timeouts) predates the docking camera (10).
   Probes on the emulated flight controller. The ablation rows of 0.45 are gone with 19.
19. **The capture hold higher again, and a vertical weight of 15** (`planner.capture_hold_fraction` 0.75 instead of
   0.55, 15.75 cm above the docking point; `planner.weights.q` = [30, 30, 15], Table I's 5 vertically). With the
   flight controller flying on its estimate the late crossings of 18 came back: over seeds 1-20 of the five
   moderate cases 2 of 100 trials crossed by more than 2 deg (flying circling seeds 4 and 16, 22.7 and 2.2 deg). In
   seed 4 (truth log) the target sank in the wash at 0.3 m/s and then rose at 0.4 m/s while it turned on its circle;
   over the last 1.1 s before the latch the chaser's lateral offset grew from 1.7 to 8.6 cm as the gap closed from
   27.6 to 6.5 cm at 0.25-0.28 m/s, past the 11.6 cm hold: 8.6 cm at 6.5 cm is 53 deg from the axis. At a hold
   height h the cone admits h tan 30 deg of lateral error, 6.7 cm at 0.55 eps_p and 9.1 cm at 0.75. Probes over the
   same 100 trials and the precision case's 20 (camera on, the flight controller on its estimate): 0.55 with q_z 5
   (the campaign before): 2 over, 100/100 docked, mean dock time 6.29 s, precision 20/20; q_z 15 alone: 2 over
   (static seed 14, 4.1 deg; flying circling 16, 6.0), 5.93 s, precision 20/20; 0.75 alone: 1 over (flying
   circling 4, 5.9 deg) and one timeout, 7.03 s, precision 18/20; 0.866 (cos 30 deg, where the cone's and the
   capture sphere's lateral room are equal, 10.5 cm each): none over, one timeout, 7.63 s, precision 18/20; 0.75 with
   q_z 15: none over, 100/100 docked, 6.69 s, precision 19/20, which is taken. The vertical weight is measured, not
   derived (why it shortens the docking with the higher hold was not looked into). Ablation rows
   "capture hold 0.55 and Table I vertical weight": the pair before it (the rows "Table I lateral weight" keep q_z 15).
20. **The chaser filter fed the thrust that acted** (`estimator.filter_thrust_delay_s` = 0.03 s in
   `configs/realistic.toml` since 21, 0.07 s before it, 0.02 s in the PX4 campaigns; 0, the paper's filter, takes the
   modelled thrust of the sample's arrival). On the lockstep before 21 a command reached the emulated vehicle's motors
   30 ms after it was sent (`lockstep_command_delay_s`) and a sample's state is 20 ms old, so the filter propagated each sample's interval
   with a thrust up to 70 ms ahead of the one that acted and read every fast thrust change as a disturbance of the
   opposite sign. In the held-out precision trial seed 38 that closed a loop: the disturbance estimate swung +-1.5
   m/s^2 at 1.4 Hz against the thrust (4.3-15 m/s^2), the planner compensated it, and the chaser bobbed at +-0.6 m/s
   5-20 cm above the docking point for 15 s without a capture. The residual of the reported vertical velocity's
   change against the modelled thrust shifted back by 0-80 ms was 1.16 m/s^2 at 0 and 0.30 at 70 ms.
   `python -m experiments.thrust_delay RUN...` identifies the delay from run folders (the motors' thrust in the
   truth log against the thrust each plan logged; the plans' velocity against the truth for the estimate's age; plus
   half a sample interval): emulated 0.040 + 0.020 + 0.010 = 0.070 s (median of the 100 moderate held-out trials),
   PX4 SITL 0.015-0.020 s (medians of 40 trials in each of four PX4 runs, with and without 20: 0-5 ms to the motors,
   5 ms of age). PX4's path to the motors is short and
   its estimate about 5 ms old, not the 20 ms that `telemetry_latency_s` assumes (left as it is: it is the emulated
   telemetry's). On the emulated lockstep, 0.07 against 0, each pair in one run: seeds 1-20, the five moderate cases
   100/100 docked and 6 of 100 over 2 deg either way, mean dock time 6.70 s against 7.08 s, precision 19/20 against
   17/20; held-out seeds 21-40, moderate 99/100 docked against 96/100, 2 of 100 over 2 deg against 9, 6.30 s
   against 7.29 s, precision 19/20 against 16/20 and no collision against 3 episodes in 2 trials. 0.03, 0.04 and
   0.05 on the held-out precision case: 20/20, 19/20 and 19/20; 0.04 over seeds 1-20: moderate 99/100 and 10 of 100
   over, precision 18/20 with a collision. On real PX4 with 0.02 (both vehicles, seeds 1-10, the camera cases and
   precision of the PX4 tables below, a probe): moderate 30/30 docked, 1 of 30 over 2 deg (circling seed 6, 19.3
   deg), no collision, mean dock time 6.62 s (the run without it: 4 of 30, 2 collision episodes, 7.12 s); precision
   10/10, 5 of 10 over, 10.95 s (without: 10/10, 5 of 10 over, 10.94 s); in the campaign run after it (the PX4 tables
   above, the same cases and seeds) 30/30 docked, none over 2 deg, no collision, 6.73 s, and precision 10/10, 4 of 10
   over, 11.54 s. PX4 runs are not bit-reproducible and earlier runs on earlier code read 1 to 9 of 30 over: 1 and 0
   of 30 in the two runs with it is the best PX4 has flown here, not yet a measured difference. (The emulated numbers
   of this item are on the lockstep before 21.)
21. **The lockstep spends the replan's time where real time spends it** (`[sitl.wire] lockstep_replan_compute_s` =
   0.03 s in `configs/realistic.toml`, in place of `lockstep_command_delay_s` = 0.03 s; 0 in `paper.toml`). The
   chaser companion answers each 50 Hz position sample at once from the plan in force and replans after answering,
   every fifth sample. In real time only what it sends while the replan runs waits, until the replan is done: the
   next sample's answer, 10 ms late for a 30 ms replan. The lockstep had held every frame 30 ms, four of five of them
   for a replan that was not running, and its motors followed the modelled thrust 40 ms late where PX4 SITL's follow
   it 0-5 ms late (`python -m experiments.thrust_delay` on the run folders). It now holds only what the chaser
   companion writes within 30 ms after each replan (`experiments/lockstep.py` `ComputeTimedPlanner`, a hold on
   `sitl/wire/transport.py` `BytePipe`): 0 ms to the motors (median of 100 moderate trials of seeds 1-20, and the same
   on held-out seeds 21-40), and 20's delay re-identified at 0.020 s of age + 0.010 s, 0.03 s. The replan times
   measured: 17-21 ms median, 23-27 ms p90 in two runs of the PX4 camera rows of `realistic_px4` (both PX4 instances on
   the same two cores), 29-30 ms median in earlier PX4 runs, 11 ms in a lockstep trial alone; 30 ms is kept, no kinder than the
   PX4 runs measured. Seeds 1-20, the five moderate cases and precision, in one run, with 20's delay at 0.03 / 0.04
   / 0.07 s: 0 / 1 / 2 of 100 over 2 deg, all 100 docked, no collision, precision 20/20 each (on the lockstep before,
   with 0.07: 6 of 100 and 19/20). Campaign "realistic" (seeds 1-10, the tables above): moderate 50/50 docked, none
   over 2 deg, no collision (3 of 50 before), precision 10/10 (9/10 before); held-out seeds 21-40: moderate 100/100,
   2 of 100 over 2 deg (circling seed 27, 3.7 deg; flying circling seed 23, 5.1), no collision, precision 20/20
   (99/100, 2 of 100 and 19/20 before). Rows "every frame held 30 ms (the lockstep before)" of
   the plant table (with 20's 0.07 s) repeat the campaign before (run on `649964b`) trial for trial: static seed 3, 24.6 deg; constant
   velocity seed 3, 6.4; flying circling seed 5, 46.1; precision 9/10, 9.61 s. The rows "commands act at once" (no
   replan time at all): moderate none over 2 deg, precision 9/10.
One switch was tried and left off: `planner.warm_start_against_disturbance` (the warm start's "do nothing"
candidate holds the attitude and thrust that cancel w instead of level hover) gave 10/10, 2.14 / 13.64 deg
(static) but 10/10, 8.42 / 50.44 deg (constant velocity) in a probe on the same seeds: no net gain. Also tried and
left off (probes; the moderate cases over seeds 1-20, "over 2 deg" counts trials of the 60): fusing the velocity
measurements newer than the last camera frame (`estimator.relative.fuse_newest_velocity`; fresher, noisier: 9 and
10 over 2 deg, without and with the bias state of 12, against 6); the target's reported velocity in the relative
track instead of its filter's (`estimator.relative.target_velocity = "reported"`: vertical relative-velocity error
0.074 -> 0.070 m/s rms on the precision case, seed 1; precision 1/10 either way); an input-rate cost
(`planner.weights.r_rate`: smoother attitude, body rates median 0.5 -> 0.2 rad/s at 100 / 100 / 1 in a probe before
11 and 12; precision 0/10 at 10 / 10 / 0.1 against 1/10); a glide floor at the height where the
lateral error is 27 or 20 deg from the axis (7 and 6 over 2 deg against 6; removed). The chaser's disturbance
process noise is a trade-off: the precision case docks 12/20 at Table I's 0.5, 5/20 at 1.5 and 4/20 at 5.0, but
at 1.5 17 of the 60 moderate trials cross by more than 2 deg against 6 at 5.0 (a disturbance estimate noisy on
the telemetry's white noise against one that lags the gusts). Probes of that trade-off (seeds 1-20 unless said; "over 2 deg" of the
same 60 moderate trials): in calm air (no wind, wash on) the precision case docks 3/10 at 5.0 and 10/10 at 0.5 (seeds
1-10), so it is the estimate's noise, not the air. The plans' disturbance changes by about 0.2 m/s^2 rms from one
replan to the next in calm, light, moderate and severe air alike (0.19 / 0.21 / 0.22 / 0.21, first 3 s of each
mission), and the planner holds each value over its 2.5 s. The planner's disturbance smoothed with a dead band
(`estimator.planner_disturbance`, 0.3 s and 0.15 m/s^2; kept as a switch, off): precision 14/20 (19/20 in calm
air) but 17 of 60 over 2 deg. Disturbance noise 0.5 only while the cone is on: precision 8/20, 28 of 60. An ideal
accelerometer as a direct measurement of the disturbance (truth acceleration with 0.35 m/s^2 white noise; a probe,
not in the product): 6 of 60 at 5.0 and at 1.0, precision 1/10 at both (seeds 1-10): fed forward, a fast and
accurate disturbance does not help either. The chaser turned 45 deg so that its rotors interleave with the
target's (the target's thrust loss at capture height 31 % -> under 2 %; a probe): precision 9/10 at 0.5 and 2/10 at
5.0 (seeds 1-10), but at moderate 10, 9 and 8 of 20 over 2 deg (static, flying constant velocity, flying circling):
0.3-0.6 m above it the target's rotors sit on the steep edge of the chaser's jets and it tilts more (9.7 against 6.6
deg median in the last 3 s). A target prediction whose vertical velocity fades over 0.5 s: precision 3/20, static
moderate 7 of 20 over 2 deg. Holding at 0.7 or 0.85 eps_p: 1/10 and 0/10; at 0 or 0.2: 3/10 and 2/10; 60 s
instead of 20 s: 5/10. Planning with a cone 5 or 10 deg narrower than the docking cone (constraint tightening; a
probe): 4 and 5 of the 60 over 2 deg, the worst 11.7 and 6.7 deg against 14.3, but on the two flying moving targets
8 of 40 at 5 deg as without (one timeout, 41 deg), and precision 1/20. Planning from where the plan's first command
acts (`estimator.command_latency_s` 0.05: the estimate carried on under the commands in force, the target predicted
there; the companion streams the plan in force on each 50 Hz sample and replans after it, so a new plan's first
command reaches the vehicle 20 ms + the replan after its sample) with a lateral weight of 10, on the lockstep that
spends the compute time (the plant paragraph): over seeds 1-20 of the five moderate cases (100 trials) and precision
(20), probes with the target's link delayed too, the planner of 19 left 13 of 100 over 2 deg and docked precision
15/20 with a collision; with the lead 6 and 18/20; with the lead and lateral weights 5 / 10 / 15 / 30 8 / 3 / 4 / 6
over, precision 17 / 19 / 16 / 18; with the lead, 30 and an input-rate cost (`r_rate` 5, 5, 0.05) 7, 17/20. The
campaign with the lead and 10 (seeds 1-10, a run replaced by this page's) read moderate 50/50, 3 of 50 over 2 deg,
precision 9/10 with a rotor contact. On real PX4 it halved the plan-to-plan swing of PX4's attitude setpoint (mean
step between 20 Hz log samples over the cone phase of the 30 camera trials: 2.81 -> 1.75 deg) but left 6 of 30 over
2 deg (4 in the run without it; seed 9 in all three cases both times), and the PX4 precision case docked 10/10 with
17 rotor contacts in 7 of its trials and a mean dock time of 24.7 s, against none and 10.9 s without; with the lead
and lateral 30 (a probe, stopped after 3 trials) 13 contacts in those 3. Left off: the PX4 reference is worse with
it. A target prediction whose height returns as a critically damped hold's would (2 rad/s: PX4's MPC_Z_P 1 and
MPC_Z_VEL_P_ACC 4), against PX4's rebounding Hold: seeds 1-20 on the lockstep without the delay 2 of 100 over against
0; on PX4 6 of 30 against 4 and 5 in the two runs before it (removed).
Probes of 2026-12-25 on the lockstep before 21, before 20 (the five moderate cases and precision, each pair of variants in
one run): sending a new plan's first command as soon as the replan is done instead of with the next 50 Hz sample
(`mission.command_after_replan`, 20 ms sooner), seeds 1-20: 7 of 100 over 2 deg with a rotor contact (kinematic circling
seed 10), precision 16/20, against 6 of 100, none and 17/20 without: left off. The standoff dwell in the wash at 0, 0.5,
2 and 3 s instead of 1 s, seeds 1-20: 13, 15, 19 and 21 of 100 over 2 deg (docked 98, 98, 98 and 96; 5 and 3 collision
episodes at 0 and 0.5 s, 2 at 3 s) against 6: 1 s is better than every neighbour, which says as much about these seeds
(the ones the switches were tuned on) as about the dwell. Held-out seeds 21-40 (`configs/campaigns/realistic_heldout.toml`) before 20: moderate
96/100 docked (4 timeouts), 9 of 100 over 2 deg, no collision; precision 16/20 (12 over, 3 collision episodes), and
seeds 1-20 read precision 17/20; with 20 (still before 21): moderate 99/100 (one timeout), 2 of 100 over
2 deg, no collision, precision 19/20 (7 over, no collision), and seeds 1-20 moderate 6 of 100 over, precision 19/20. Of the
six crossings over seeds 1-20, four began with the target rising (0.13-0.51 m/s up at the first sample over 2 deg),
two with it about level. The one traced in full, static seed 12: with the chaser 0.46 m above it the target had sunk 0.37 m below its hold; when the chaser's
7-9 cm lateral offset moved the wash off its rotors it rose at 0.5 m/s while the chaser still glided down at 0.2 m/s,
and the latch closed 42 deg off the axis 0.3 s later.
Real PX4 on held-out seeds 21-30 (both vehicles, `configs/campaigns/realistic_px4_heldout.toml`): static, flying
constant-velocity and flying circling targets with the camera 30/30 docked, none over 2 deg, no collision, mean dock
time 7.23 s (seeds 1-10: 4 of 30 over and one trial with 2 collision episodes); precision 10/10 docked, 6 of 10 over
2 deg (47-66 deg in five), no collision, mean dock time 14.45 s. One run of ten seeds a case: the spread between the
two seed sets is as large as any switch measured here. The same file with the filter's delay of 20 (0.02 s, a run
after it): 30/30 docked, none over 2 deg, no collision, 7.48 s; precision 10/10, 7 of 10 over, no collision, 12.53 s.
With 20 PX4 has docked the three moderate camera cases 60/60 over seeds 1-10 and 21-30 with none over 2 deg and no
collision (and 1 of 30 over in a probe of seeds 1-10).
On real PX4, `mission.command_after_replan` on and off in one run (seeds 1-10, both vehicles): flying circling target
10/10 and none over 2 deg either way (mean dock time 8.17 s on, 7.32 s off); precision 10/10 and 5 of 10 over either
way: no better there either.

Together (campaign "realistic", seeds 1-10, on the emulated vehicle measured against PX4 above, flying on its
estimate, on the lockstep that spends the chaser companion's replan time where real time spends it, with 13-21):
moderate turbulence with the wash on, static 10/10, 0.00 / 0.00 deg (before the switches 9/10, 25.75 / 79.16),
constant velocity 10/10, 0.00 / 0.00 deg (before 10/10, 43.04 / 105.19 with 9 collisions), circling 10/10, 0.00 /
0.00 deg (before 10/10, 29.79 / 99.24, 3 collisions); the same paths flown by a flying target (its companion
commands them to its own flight controller) 10/10, 0.00 / 0.00 deg (constant velocity and circling), no collision:
the target's own collision of seed 3 is gone with its keep-out (17; without it, ablation row "no target keep-out",
contacts again). The moderate goal (>= 95 % docked, no collision, <= 2 deg) is met on the emulated flight
controller: 50/50 docked, no collision, none over 2 deg, mean dock time 6.73 s over the 50. On the lockstep before
21, which held every frame of the chaser companion 30 ms, it was missed: 3 of 50 over 2 deg (seed 3, static 24.6
and constant velocity 6.4 deg; flying circling seed 5, 46.1), 7.06 s; with the filter fed the thrust of now as well
(before 20) 6 of 50. Light with the wash on: static, flying constant velocity and flying circling 10/10, 0.00 / 0.00
deg. Severe with the wash on: static 10/10, 1.84 / 9.41 deg, flying constant velocity 10/10, 0.83 / 4.75 and flying
circling 10/10, 2.20 / 21.99 deg: 30/30 docked, 6 of 30 over 2 deg, no collision (before 21: 30/30, 11 of 30 over;
before 20: static 9/10, and in seed 5 the chaser's body met a rotor of the target in the last approach, 27 contact
episodes in 0.55 s). With the wash off: light, moderate and severe 10/10 at 0.00 deg. Precision (eps 0.05) 10/10,
9.60 s mean dock time, 7 of 10 over 2 deg, no collision (before 21: 9/10, seed 6 timed out, 9.61 s, 2 of 10; before
20: 9/10, 11.36 s, 5 of 10; the goal there is docking: at eps_p 0.05 the hold is 3.75 cm above the docking point,
where 2 cm of lateral error is 28 deg). Held-out seeds 21-40 (`configs/campaigns/realistic_heldout.toml`): moderate
100/100, 2 of 100 over 2 deg, no collision; precision 20/20, no collision. The history of the moderate count over
seeds 1-20 (probes, each on the lockstep of its day): on the flight controller flying on truth 1 of the 100 (static seed 14,
3.3 deg, in the last 0.1 s); with the hold of 0.45 4 of 100, all in the last 0.1 s before the latch with the target
bobbing in the wash (18); before this page's 14-16 4 of 100 as well, three of them its planner's own sideways step
(14); with Table I's lateral weight 23 of 100, and 14 of 100 on the emulated vehicle before it was measured against
PX4 (seeds 11, 13, 14 and 17 recur across cases: their gusts); with 19 0 of 100; with the compute time spent, 13 of
100 for the planner of 19, and 3 of 100 with the command-latency lead and lateral weight 10 (left off: worse on PX4); on the
lockstep before 21 6 of 100 with 20 and without it (held-out seeds 21-40: 2 against 9 of 100); with 21, this page's configuration, 0 of
100 (held-out 2 of 100). A looser relative-velocity noise in the relative
track (0.06 m/s) or a chaser filter that trusts the smoother telemetry more (0.01 m, 0.01 m/s) was no better
(probes), and the glide floor at the height where the lateral offset is 20 deg off the axis (tried before, above;
PX4's precision landing likewise descends only inside PLD_HACC_RAD), probed again on this vehicle, was worse: 11 of
50 over 2 deg and the precision case 5/10.
The precision goal (>= 90 % docked) is met on both flight controllers: 10/10 here (20/20 over seeds 1-20 and 21-40) and
10/10 on real PX4 with the camera (0 collisions, 10.84 s mean dock time, 5 of 10 over 2 deg; the run before, on
the code of 20, 10/10, 11.54 s, 4 of 10; before 20 10/10, 10.94 s, 5 of 10; 10.59 s before 19) (table "Realistic
world on real PX4: the precision case", seeds 1-10, the run of 2026-12-25 on the code of 21 with PX4's filter delay
of 0.02 s).
Real PX4 in the moderate world (table "Realistic world on real PX4", seeds 1-10, both vehicles, with the docking
camera, on a PX4 vehicle its own MAVLink component, `sitl/docking_camera_device.py`, and the GNSS offset above; the
planner of 13-19 and the chaser filter of 20 with PX4's delay, 0.02 s; the PX4 rows do not use the emulated flight
controller or the lockstep, and spend the companion's compute time for real; the run of 2026-12-25 on the code of
21, which changes only the lockstep): static 10/10, 6.43 s, the flying constant-velocity target 10/10, 6.63 s, the
flying circling target 10/10, 7.00 s, all three 0.00 / 0.00 deg: 30/30 docked, none over 2 deg, no collision. The
PX4 moderate goal is met in this run, as in the run before it on the code of 20 (30/30, none over, 6.49, 6.66 and
7.03 s) and in the probe before that (30/30, 1 of 30 over, circling seed 6, 19.3 deg, no collision; held-out seeds
21-30 without 20: 30/30, none over). Before 20 (the run of commit `6887a06`): static 10/10, 0.23 / 2.26 deg, the
flying constant-velocity target 10/10, 0.80 / 8.02 deg, the flying circling target 10/10, 7.75 / 73.99 deg: 4 of 30
over 2 deg, and one trial with 2 collision episodes. Those collisions were circling seed 9 (a trial with four go-arounds): the chaser, 40 cm above the target and 11
cm off its axis, followed it down as it sank at 0.45 m/s, and kept descending (0.7-0.8 m/s, the plans' own
estimate) when the target reversed and rose at 0.4-0.5 m/s; they closed at 0.9 m/s and a rotor, then the bodies,
touched (t = 34.32 and 34.34 s); the capture came 4.3 s later. The other three: static seed 9 (2.3 deg) and
constant velocity seed 9 (8.0 deg) in the last half second before the latch, and circling seed 1 (3.5 deg). In
these trials PX4's attitude setpoint swings from one plan to the next: over the cone phase its rms is 1.7-3.7 deg
in 24 of the 30 camera trials and 4.6-8.5 deg in the other six (seeds 6 and 9 of each case, which hold three of the
four crossings); in static seed 9 of the q_z 5 probe below, 42 deg, it swung +-25 deg plan to plan for a second (rms
16 deg), PX4's attitude following 0.11 s behind. On the lockstep before 21, which held every command 30 ms, the same
planner crossed too (the plant paragraph); with the replan's time spent only where real time spends it (21) it does
not on these seeds, and PX4, whose motors follow the modelled thrust 0-5 ms late, is the reference for how much of
PX4's crossing is the time between a sample and its plan's first command (65-75 ms on PX4 in the two trials whose
ULogs I read this way). With Table I's vertical weight instead (q_z 5; a probe on the same three cases and
seeds) PX4 docked 30/30 with no collision and 5 of 30 over 2 deg (static seed 9, 42.0 deg; constant velocity seeds 6
and 9, 32.7 and 8.8; circling seeds 1 and 8, 3.3 and 45.6); with the command-latency lead and lateral weight 10 (left
off, above) 6 of 30 and no collision. Without the camera: PX4 9/10, 4.13 / 23.06 deg (3 of 10 over 2 deg), no
collision, 11.13 s (the run before, on the code of 20: 9/10, 2.13 / 21.31 deg, 1 of 10; before 20: 9/10, 6.66 /
24.16 deg, 3 of 10, and the latched pair of seed 10 sank after its capture until the target's body touched the
ground, 1 collision). The campaign's emulated row (no camera) is from the same run, with 21: 10/10, 2.22 / 14.52 deg
(2 of 10), as ablation row "no docking camera" (the same trials); on the lockstep before 21 (every frame held 30 ms,
20 at 0.07 s) 9/10, 7.76 / 37.31 deg (3 of 10); on the lockstep before it spent the compute time 9/10, 1.47 / 7.81
deg (2 of 10). PX4 trials are not bit-reproducible (several processes): earlier runs on earlier code read 1, 2 and
3, 1, 2 and 2, 2, 2 and 5, and 0, 1 and 0 of 10 over 2 deg (static, flying constant velocity, flying circling), the
run of `6887a06` 1, 1 and 2; the two runs with 20 0, 0 and 0 each.
Severe turbulence on real PX4 (`configs/campaigns/realistic_px4_severe.toml`, seeds 1-10, both vehicles, the camera,
the code of 21; not in the tables above, its first run): static 9/10, 0.00 / 0.00 deg, 6.11 s; flying constant
velocity 8/10, 2.07 / 17.49 deg, 6.40 s; flying circling 8/10, 9.02 / 49.56 deg, 8.74 s: 25/30 docked, 5 of 30 over
2 deg, no collision. The five that did not dock are seeds 1 and 2 of each case but static seed 1: in seed 2 no vehicle
pair handed over (PX4's Hold in those gusts never stayed 1 s within the preflight's 0.3 m window), in seed 1 the
preflight took 76 s and the trial's time ran out 6 s into the mission (both seed-1 trials are among the five over 2
deg). The emulated flight controller on the same seeds (campaign "realistic"): 30/30, 6 of 30 over, no collision.
PX4's position hold sits 0.2-0.5 m off its setpoint for
seconds at a time in these gusts: with the preflight's former rule (1 s within 0.15 m and under 0.10 m/s sample by
sample) 1/3 docked in a probe (seeds 1-3), with its window rule (the means of the last 1 s of samples within 0.15 m
and under 0.10 m/s, none beyond twice that) 2/3, and with the window at 0.3 m
(`mission.preflight_position_tolerance_m` in configs/realistic.toml; the mission starts from wherever the vehicle
is) every vehicle hands over. The combined
mismatch in the realistic world (heavier, weaker, attitude loop twice as slow, 60 ms latency of which the
companion knows 20, attitude noise; measured before the camera): static 0/10 (timeouts, 0 collisions; the chaser
does not settle within eps_v with a loop twice as slow as its model), constant velocity 9/10, 5.21 / 21.38 deg, 0
collisions, against 3/10 with 269 and 4/10 with 34 collision episodes for the planner before the switches. On the
current profile (`configs/campaigns/mismatch_realistic.toml`, run 2026-12-25; not in the tables above) that
combination defeats the realistic planner: static 0/10 and constant velocity 0/10 with 11 collision episodes (on the
lockstep before 21, the same day: 0/10, and 1/10 with 5), the planner before the switches 0/10 with 72 and 8/10
with 61 episodes. The companion is told none of it; the 40 ms of latency it does not know and the attitude loop
twice as slow as its model are the likely causes, not traced. On the
paper's world the switches are slower and no safer (mismatch campaign, "new planner" rows: 80/80, 0.00 deg, 0
collisions, dock time 6.06-7.64 s against 4.51-5.11 s), so they stay off there and the paper's tables are
unchanged.
"""


@dataclass(frozen=True)
class Carried:
    """A previous results document's sections and goal rows, for campaigns not rerun (``--carry-from``): PX4
    campaigns take an hour, and a change that cannot touch one (paper.toml's PX4 rows under a realistic.toml
    change) need not rerun it. Carried text is marked as such where it appears."""

    commit: str
    sections: dict[str, list[str]]   # "## " title -> body lines
    goal_rows: list[list[str]]       # cells of the previous goals table (goal, measured, met, note)

    @classmethod
    def parse(cls, path: Path) -> "Carried":
        text = path.read_text()
        m = re.search(r"Code: commit `([^`]+)`", text)
        sections: dict[str, list[str]] = {}
        title: str | None = None
        for line in text.splitlines():
            if line.startswith("## "):
                title = line[3:]
                sections[title] = []
            elif title is not None:
                sections[title].append(line)
        rows = [[c.strip() for c in line.strip().strip("|").split("|")]
                for line in sections.get("Goals", []) if line.startswith("| ")]
        return cls(m.group(1) if m else "unknown", sections, [r for r in rows[1:] if len(r) == 4])

    def source(self, carried_text: str) -> str:
        """The commit a carried row or section was measured at: the one it names if it was carried already (a
        second carry keeps where the numbers came from), else this document's."""
        m = re.search(r"carried from (?:the document of )?commit `([^`]+)`", carried_text, re.IGNORECASE)
        return m.group(1) if m else self.commit

    def section_source(self, title: str) -> str:
        return self.source(" ".join(line for line in self.sections.get(title, [])
                                    if line.startswith("Carried from the document")))

    def goals(self, present: list[GoalCheck]) -> list[GoalCheck]:
        """The previous rows no present campaign produced, marked carried."""
        have = {g.goal for g in present}
        return [GoalCheck(goal, measured, met == "yes", f"carried from commit `{self.source(note)}`: campaign not rerun")
                for goal, measured, met, note in self.goal_rows if goal not in have]


def render(results: dict[str, CampaignResults], bench: dict | None, figures: list[tuple[str, str]],
           commit: str, carried: Carried | None = None) -> str:
    parts = [
        "# Results: the paper's experiments, reproduced and beaten",
        "",
        "Generated by `dock-results` (`experiments/results_doc.py`) from the campaign output folders; do not edit by "
        "hand. Every number below is read from `runs/<campaign>/trials.csv` (one row per seeded lockstep trial: the "
        "real SITL, companion and planner objects in one process, MAVLink bytes through in-memory pipes, physics "
        "advanced exactly between companion cycles).",
        "",
        f"Code: commit `{commit}`. 10 seeded trials per case (seeds 1-10), configs from `configs/paper.toml` (Table I) "
        "with each campaign's overrides.",
        "",
        "## Rerun",
        "",
        "```sh",
        *COMMANDS,
        "```",
        "",
        "or all of it at once: `.venv/bin/dock-results --run`. Measured on 2026-12-22 on 2 cores, a slow day: the "
        "emulated campaigns 41 minutes (the realistic ones 31, with a unit-test run beside the first 11; the paper's "
        "10), the PX4 ones, whose trials run one at a time on real PX4 SITL processes, 25 (realistic_px4), 5 "
        "(precision) and 9 (px4_held) minutes; px4 took about 25 minutes on a faster day. Skipped without a PX4 build. "
        "`--carry-from docs/results.md` keeps the sections and goal rows of campaigns whose run folder is absent, "
        "marked as carried.",
        "Output folders (`runs/`) are git-ignored; only this file and the figures under `docs/img/` are committed.",
        "",
        "## Goals",
        "",
        goals_table(_with_carried(check_goals(results, bench), results, carried)),
    ]
    for entry in CAMPAIGNS:
        res = results.get(entry.key)
        parts += [f"## {entry.title}", ""]
        if res is None:
            body = None if carried is None else carried.sections.get(entry.title)
            if body:
                parts += [f"Carried from the document of commit `{carried.section_source(entry.title)}`: not rerun "
                          f"for this commit (its run "
                          f"folder is absent; `.venv/bin/dock-campaign {entry.toml} --out runs/{entry.key}` reruns "
                          "it).", ""]
                parts += _strip_blank([line for line in body if not line.startswith("Carried from the document")])
                continue
            parts += [f"Not run: `.venv/bin/dock-campaign {entry.toml} --out runs/{entry.key}`.", ""]
            continue
        parts += [f"`{entry.toml}`, outputs of {res.modified}.", ""] + ([entry.note, ""] if entry.note else [])
        parts += [case_table(res)]
    parts += ["## Deviations from the paper's settings", "", DEVIATIONS, "## Metric definitions", "", DEFINITIONS,
              "## Campaign speed", "", benchmark_section(bench)]
    if figures:
        parts += ["## Figures", ""]
        for name, caption in figures:
            parts += [f"![{caption}](img/{name})", "", f"*{caption}.*", ""]
    return "\n".join(parts).rstrip() + "\n"


def copy_figures(runs: Path, img_dir: Path) -> list[tuple[str, str]]:
    done = []
    img_dir.mkdir(parents=True, exist_ok=True)
    for src, name, caption in FIGURES:
        path = runs / src
        if not path.exists():
            log.warning("figure %s missing: skipped", path)
            continue
        if path.stat().st_size > MAX_FIGURE_BYTES:
            log.warning("figure %s is %d bytes (> %d): not committed", path, path.stat().st_size, MAX_FIGURE_BYTES)
            continue
        shutil.copyfile(path, img_dir / name)
        done.append((name, caption))
    return done


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                             timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def rerun_all(runs: Path, workers: int | None) -> None:
    """Every campaign into runs/<key>, then the benchmark (a subprocess: it times a fresh pool)."""
    from experiments.campaign import load_campaign, run_campaign

    for entry in CAMPAIGNS:
        if entry.needs_px4 and not _px4_available():
            log.warning("skipping %s: no PX4 SITL build (bash scripts/setup.sh unpacks one)", entry.toml)
            continue
        log.warning("running %s", entry.toml)
        run_campaign(load_campaign(REPO / entry.toml), runs / entry.key, workers=workers, progress=True)
    subprocess.run([sys.executable, str(REPO / "benchmarks" / "campaign.py"), "--json", str(runs / "benchmark.json")],
                   check=False, env={**os.environ, "PYTHONPATH": str(REPO)})


def _px4_available() -> bool:
    from sitl.flight.px4.process import Px4NotFoundError, resolve_build_dir

    try:
        resolve_build_dir(None)
        return True
    except Px4NotFoundError:
        return False


def write_results(runs: Path, out: Path, carry_from: Path | None = None) -> str:
    results = {e.key: r for e in CAMPAIGNS if (r := load_results(runs, e)) is not None}
    bench_path = runs / "benchmark.json"
    bench = json.loads(bench_path.read_text()) if bench_path.exists() else None
    carried = Carried.parse(carry_from) if carry_from is not None else None
    figures = copy_figures(runs, out.parent / "img")
    text = render(results, bench, figures, _commit(), carried)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dock-results", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path("runs"), help="campaign output folders (default runs/)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "results.md")
    parser.add_argument("--run", action="store_true", help="rerun every campaign and the benchmark first")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--carry-from", type=Path, default=None, metavar="RESULTS_MD",
                        help="for campaigns with no run folder, carry their section and goal rows from this earlier "
                             "document (marked as carried) instead of 'Not run'")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.run:
        rerun_all(args.runs, args.workers)
    write_results(args.runs, args.out, args.carry_from)
    sys.stdout.write(f"wrote {args.out}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
