"""Planner timing against a CVXPY reference of the same SCP subproblems; one table from one run.

    python benchmarks/planner.py [--config configs/paper.toml] [--substep 0.01]

Runs the receding-horizon loop on the nonlinear reduced model (static target, constant-velocity target, 10 deg
cone, a known disturbance) and records every SCP subproblem the planner solves. Each recorded subproblem is then
formulated independently in CVXPY (from its linearisation data, not from our matrices) and solved with CVXPY's
Clarabel interface; the optimal costs are compared. CVXPY builds and canonicalises a new problem per
subproblem, which is what a modelling layer in the loop costs. Timings on a shared 2-core machine are noisy.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

from offboard.config import OffboardConfig, load_offboard_config
from offboard.planning.planner import Planner
from offboard.planning.plan_types import ChaserEstimate, Phase, TargetPrediction
from offboard.planning.scp import ScpProblem, Subproblem

ROOT = Path(__file__).resolve().parents[1]


def run_scenario(cfg: OffboardConfig, target_velocity: np.ndarray, disturbance: np.ndarray, substep: float,
                 duration_s: float = 10.0) -> tuple[Planner, list[float], list[list[tuple[Subproblem, float, str]]],
                                                    list]:
    planner = Planner(cfg)
    pc = cfg.planner
    N = pc.horizon
    x = np.zeros(12)
    x[0:3] = cfg.scenario.chaser_start
    x[8] = cfg.world.gravity
    x[9:12] = disturbance
    pt0 = np.asarray(cfg.scenario.target_start, float)
    offset = np.asarray(cfg.docking.chaser_interface) - np.asarray(cfg.docking.target_interface)
    replan_s: list[float] = []
    records: list[list[tuple[Subproblem, float, str]]] = []
    results = []
    for step in range(int(round(duration_s / pc.dt))):
        t = step * pc.dt
        knots = t + pc.dt * np.arange(N + 1)
        pred = TargetPrediction(t, pc.dt, pt0 + knots[:, None] * target_velocity, np.tile(target_velocity, (N + 1, 1)))
        est = ChaserEstimate(x[0:3].copy(), x[3:6].copy(), x[6], x[7], x[8], x[9:12].copy())
        planner.scp.record = rec = []
        t0 = time.perf_counter()
        plan = planner.plan(est, pred, Phase.APPROACH)
        replan_s.append(time.perf_counter() - t0)
        records.append(rec)
        results.append(planner.last_result)
        for j in range(int(round(pc.dt / substep))):
            x = planner.model.rk4_step(x, np.array(plan.command_at(t + j * substep)), substep)
        pt = pt0 + (t + pc.dt) * target_velocity
        e = x[0:3] + offset - pt
        if np.linalg.norm(e) <= cfg.docking.eps_p and np.linalg.norm(x[3:6] - target_velocity) <= cfg.docking.eps_v:
            break
    planner.scp.record = None
    return planner, replan_s, records, results


def cvxpy_subproblem(scp: ScpProblem, sub: Subproblem):
    """The same convex subproblem written the way a modelling layer would be used (from its semantics)."""
    import cvxpy as cp

    N, dt, mdl = scp.N, scp.dt, scp.model
    x0 = sub.x0
    Pv, Vv, Sv, Uv, NUv = (cp.Variable((N, 3)) for _ in range(5))
    sig = cp.Variable(scp.Kc)
    s_obs, s_col = cp.Variable(), cp.Variable()
    P_all = cp.vstack([x0[0:3][None, :], Pv])
    V_all = cp.vstack([x0[3:6][None, :], Vv])
    S_all = cp.vstack([x0[6:9][None, :], Sv])
    ones = np.ones((1, 3))
    s_bar, u_bar = sub.x_bar[:-1, 6:9], sub.u_bar
    acc = sub.acc_bar
    for j in range(3):
        acc = acc + cp.multiply(sub.jac_s[:, :, j], (S_all[:-1, j:j + 1] - s_bar[:, j:j + 1]) @ ones)
        acc = acc + cp.multiply(sub.jac_u[:, :, j], (Uv[:, j:j + 1] - u_bar[:, j:j + 1]) @ ones)
    cons = [
        P_all[1:] == P_all[:-1] + 0.5 * dt * (V_all[:-1] + V_all[1:]),
        V_all[1:] == V_all[:-1] + dt * acc + NUv,
        S_all[1:] == (cp.multiply(np.tile(mdl.alpha, (N, 1)), S_all[:-1])
                      + cp.multiply(np.tile(1 - mdl.alpha, (N, 1)), Uv)),
        Uv >= sub.u_lo, Uv <= sub.u_hi,
        cp.norm(Vv, 2, axis=1) <= scp.cfg.planner.max_speed,
        sig >= 0, s_obs >= 0, s_col >= 0,
        cp.sum(cp.multiply(sub.col_grad, Pv), axis=1) >= sub.col_offset - s_col,
    ]
    for o in range(sub.obs_normal.shape[0]):
        cons.append(cp.sum(cp.multiply(sub.obs_normal[o], Pv), axis=1) >= sub.obs_offset[o] - s_obs)
    ref = sub.ref
    if ref.cone_active:
        E = Pv[scp.cone_k - 1] - ref.cone_apex[scp.cone_k]
        cons.append(cp.norm(E, 2, axis=1) * scp.cos_cone <= -(E @ scp.axis) + sig)
    cost = (cp.sum(cp.multiply(scp.position_weights(ref.cone_active), cp.square(Pv - ref.position[1:])))
            + cp.sum(cp.multiply(scp.wv, cp.square(Vv - ref.velocity[1:])))
            + cp.sum(cp.multiply(scp.ws, cp.square(Sv)))
            + cp.sum(cp.multiply(scp.wu, cp.square(Uv - scp.u_hover)))
            + scp.rho_u * cp.sum_squares(Uv - u_bar) + scp.rho_nu * cp.sum_squares(NUv)
            + scp.rho_c * cp.sum(sig) + scp.rho_s * (s_obs + s_col))
    return cp.Problem(cp.Minimize(cost), cons)


def stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values) * 1e3
    return float(np.median(a)), float(np.percentile(a, 95))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "paper.toml"))
    ap.add_argument("--substep", type=float, default=0.01)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    import warnings

    import cvxpy as cp

    # CVXPY notes once that cp.multiply by constant arrays falls back to its SciPy canonicalisation backend;
    # that is part of what is being measured, not something to act on.
    warnings.filterwarnings("ignore", message=".*CPP backend.*")

    base = load_offboard_config(args.config)
    narrow = load_offboard_config(args.config, {"docking": {"cone_half_angle_deg": 10.0}})
    scenarios = [
        ("static", base, np.zeros(3), np.zeros(3)),
        ("constant velocity", base, np.asarray(base.scenario.target_velocity, float), np.zeros(3)),
        ("10 deg cone", narrow, np.zeros(3), np.zeros(3)),
        ("disturbance w", base, np.zeros(3), np.array([0.4, -0.3, 0.2])),
    ]
    ours_asm, ours_solve, ours_iter, ours_replan, cv_asm, cv_solve, cv_iter, cv_replan = ([] for _ in range(8))
    rel_diff: list[float] = []
    iters: list[int] = []
    collision: list[float] = []
    fallbacks = 0
    sizes = None
    for _name, cfg, vt, w in scenarios:
        planner, replan_s, records, results = run_scenario(cfg, vt, w, args.substep)
        scp = planner.scp
        sizes = (scp.n, scp.m, scp.A.nnz)
        fallbacks += planner.fallback_count
        ours_replan += replan_s
        for res, rec in zip(results, records):
            iters.append(res.iterations)
            collision.append(res.collision_s)
            ours_asm += [t.assemble_s for t in res.timings]
            ours_solve += [t.solve_s for t in res.timings]
            ours_iter += [t.total_s for t in res.timings]
            total = 0.0
            for sub, cost, status in rec:
                prob = cvxpy_subproblem(scp, sub)
                t0 = time.perf_counter()
                prob.solve(solver=cp.CLARABEL)
                wall = time.perf_counter() - t0
                t_build0 = time.perf_counter()
                cvxpy_subproblem(scp, sub)
                build = time.perf_counter() - t_build0
                solve_s = prob.solver_stats.solve_time or wall
                cv_asm.append(build + wall - solve_s)
                cv_solve.append(solve_s)
                cv_iter.append(build + wall)
                total += build + wall
                if status in ("Solved", "AlmostSolved") and prob.value is not None:
                    rel_diff.append(abs(cost - prob.value) / max(abs(prob.value), 1.0))
            cv_replan.append(total)

    o_a, o_s, o_i, o_r = stats(ours_asm), stats(ours_solve), stats(ours_iter), stats(ours_replan)
    c_a, c_s, c_i, c_r = stats(cv_asm), stats(cv_solve), stats(cv_iter), stats(cv_replan)
    print(f"SCP-NMPC planner benchmark: {len(ours_replan)} replans, {len(ours_iter)} SCP iterations, "
          f"problem {sizes[0]} variables x {sizes[1]} rows, {sizes[2]} nonzeros in A (times in ms, median / p95; "
          "shared 2-core machine, noisy)")
    print(f"{'':34s}{'assembly+update':>18s}{'solve':>18s}{'iteration':>18s}{'replan':>18s}")
    fmt = lambda s: f"{s[0]:8.2f} /{s[1]:7.2f}"  # noqa: E731
    print(f"{'this planner (Clarabel direct)':34s}{fmt(o_a):>18s}{fmt(o_s):>18s}{fmt(o_i):>18s}{fmt(o_r):>18s}")
    print(f"{'CVXPY reference (same subproblems)':34s}{fmt(c_a):>18s}{fmt(c_s):>18s}{fmt(c_i):>18s}{fmt(c_r):>18s}")
    speed = c_i[0] / o_i[0]
    print(f"speed-up per iteration (median): {speed:.1f}x   SCP iterations per replan: median {np.median(iters):.0f}, "
          f"max {max(iters)}   chaser-target distance linearisation per replan: median {stats(collision)[0]:.2f} ms, "
          f"p95 {stats(collision)[1]:.2f} ms   fallbacks: {fallbacks}")
    print(f"relative optimal-cost difference vs CVXPY: max {max(rel_diff):.2e}, median {np.median(rel_diff):.2e} "
          f"over {len(rel_diff)} subproblems")
    checks = [("iteration median <= 3 ms", o_i[0] <= 3.0), ("replan median <= 12 ms", o_r[0] <= 12.0),
              ("replan p95 <= 20 ms", o_r[1] <= 20.0), (">= 5x faster than CVXPY per iteration", speed >= 5.0),
              ("cost difference <= 1e-5", max(rel_diff) <= 1e-5)]
    print("targets: " + ", ".join(f"{name}: {'met' if ok else 'MISSED'}" for name, ok in checks))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
