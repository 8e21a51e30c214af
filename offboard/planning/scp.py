"""SCP-NMPC core: one SOCP per iteration over a sparsity pattern built once, an SCvx-style trust region.

Decision vector (``N`` knots, ``Kc`` cone knots, blocks in this order)::

    p_1..p_N (3N) | v_1..v_N (3N) | s_1..s_N (3N lag states roll, pitch, a_T) | u_0..u_{N-1} (3N)
    | nu_0..nu_{N-1} (3N, velocity virtual control) | sigma_cone (Kc) | s_obs (1) | s_col (1)

The state and input blocks are deviations from the nominal (the linearisation trajectory), so the solver's
objective is the change of the convex cost and its gap tolerances are meaningful near convergence, where the
absolute costs are small next to their constant parts.

Why it is lean (``15N + Kc + 2`` variables, ``(20 + n_obs) N + 5 Kc + 2`` rows; Table I: 402 x 652):
  * ``x_0`` is data, and ``w`` is constant over the horizon: neither has variables or rows.
  * The lag rows ``s_{k+1} = alpha s_k + (1-alpha) u_k`` are the exact discretisation: linear, no virtual control.
  * ``p_{k+1} = p_k + dt (v_k + v_{k+1})/2`` is exact for the model's discretisation (see ``offboard.planning.model``):
    linear, no virtual control. The only nonlinear rows are the velocity rows, which carry ``nu``.
  * The trust region is a box on the (scaled) inputs intersected with the actuator box, so it costs no rows.
    It bounds every nonlinearity: the lag states are convex combinations of past inputs, so
    ``|s_k - s_bar_k| <= max_j |u_j - u_bar_j|`` follows, and p, v enter the model linearly.
  * Linearised obstacle and chaser-target distance rows share one slack per family (an exact L-infinity
    penalty), the cone has one slack per cone knot as in the paper.
  * ``P`` is constant, diagonal unless ``weights.r_rate`` charges input changes (then tridiagonal in the input
    block); per iteration only ``q``, ``b`` and the Jacobian-dependent values of ``A``
    change, written into preallocated arrays by a single fancy-index.

The SCvx loop (``ScpProblem.solve``): the nominal is the nonlinear rollout of the warm start. Each iteration
linearises about the nominal, solves, rolls the new inputs out through the nonlinear model and compares the actual
reduction of the merit (tracking cost + exact penalties of the obstacle, cone and distance constraints) with the
reduction the convex model predicted (its cost without the proximal rho_u term). The step is accepted when the
ratio is >= ``ratio_reject`` (a non-positive predicted reduction accepts only a step that does not make the merit
worse, and ends the loop as converged); a replan that adopted no step returns the warm start with the status
``NoStepAdopted`` and the planner counts it as a fallback. The radius (in units of each input's range) halves
below ``ratio_shrink`` and doubles above ``ratio_grow`` within [``trust_radius_min``, ``trust_radius_max``]. The
loop ends when the predicted reduction is below ``convergence_tol`` x |cost| or at ``max_iterations``. A
subproblem that is not Solved/AlmostSolved ends the loop; its solution is never used. The chaser-target distance
is linearised once per replan about the warm start (MuJoCo queries cost ~3 us a pair from Python; the pairs
barely move within a replan).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from offboard.planning.collision import ChaserTargetDistance, CollisionLinearisation
from offboard.config import OffboardConfig
from offboard.planning.model import P as PS, S as SS, V as VS, W as WS, ReducedModel
from offboard.planning.socp_solver import ConeSpec, SocpSolver


@dataclass(frozen=True)
class ScpReference:
    """What the subproblem tracks, per knot 0..N."""

    position: np.ndarray  # (N+1, 3) chaser body position reference
    velocity: np.ndarray  # (N+1, 3) velocity reference (the target's predicted velocity)
    target: np.ndarray  # (N+1, 3) target body position (chaser-target distance)
    cone_apex: np.ndarray  # (N+1, 3) docking point of the chaser body (cone apex shifted to body origin)
    cone_active: bool
    # the command in flight when the plan starts: the input-rate cost's u_{-1} (None: the nominal's own u_0,
    # so only the changes within the horizon are charged)
    u_prev: np.ndarray | None = None


@dataclass(frozen=True)
class Subproblem:
    """The data of one convex subproblem (also what the CVXPY reference in benchmarks/ is built from)."""

    x0: np.ndarray
    x_bar: np.ndarray  # (N+1, 12)
    u_bar: np.ndarray  # (N, 3)
    jac_s: np.ndarray  # (N, 3, 3) d acc / d s_k
    jac_u: np.ndarray  # (N, 3, 3) d acc / d u_k
    acc_bar: np.ndarray  # (N, 3)
    u_lo: np.ndarray  # (N, 3) input box including the trust region
    u_hi: np.ndarray
    obs_normal: np.ndarray  # (n_obs, N, 3) at knots 1..N
    obs_offset: np.ndarray  # (n_obs, N): rows  n'p_k >= obs_offset - s_obs
    col_grad: np.ndarray  # (N, 3)
    col_offset: np.ndarray  # (N,): rows  g'p_k >= col_offset - s_col (inactive rows: g = 0, offset = -1)
    ref: ScpReference


@dataclass(frozen=True)
class IterationTiming:
    assemble_s: float  # linearisation + value assembly + solver.update()
    solve_s: float
    total_s: float


NO_STEP_ADOPTED = "NoStepAdopted"  # status of a replan whose subproblems all solved but whose every step was rejected


class ScpTermination(enum.Enum):
    """Why the SCvx loop stopped (logged with every plan, so a campaign can count each)."""

    CONVERGED = "converged"              # an accepted step whose predicted reduction was below the tolerance
    MAX_ITERATIONS = "max_iterations"    # the iteration budget ran out with at least one step accepted
    SOLVER_FAILED = "solver_failed"      # a subproblem was not Solved/AlmostSolved (after any accepted steps)
    NO_STEP_ADOPTED = "no_step_adopted"  # every subproblem solved, every step rejected: the warm start stands


@dataclass(frozen=True)
class ScpResult:
    status: str  # status of the solve whose inputs are adopted; NO_STEP_ADOPTED; or the failed solve's status
    ok: bool  # at least one subproblem solved (its inputs, or the nominal when no step was adopted, are returned)
    inputs: np.ndarray  # (N, 3)
    states: np.ndarray  # (N+1, 12) nonlinear rollout of inputs
    iterations: int
    accepted: int
    virtual_control_norm: float
    cone_slack: float
    cost: float
    timings: tuple[IterationTiming, ...]
    collision_s: float  # time of the once-per-replan chaser-target distance linearisation
    termination: ScpTermination = ScpTermination.MAX_ITERATIONS

    @property
    def step_adopted(self) -> bool:
        return self.accepted > 0


def _grid_view(arr: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """A writable view of ``arr`` at the index grid ``idx`` (an affine grid, as every row and column block of the
    SOCP is): assigning into it writes the elements ``arr[idx] = value`` would, without a fancy-index scatter (a
    dozen of those per iteration cost more than the arithmetic around them)."""
    idx = np.asarray(idx)
    if idx.size == 0:
        return arr[0:0].reshape(idx.shape)
    start = int(idx.flat[0])
    steps = []
    for axis, size in enumerate(idx.shape):
        unit = [0] * idx.ndim
        unit[axis] = 1 if size > 1 else 0
        steps.append(int(idx[tuple(unit)]) - start)
    last = start + sum(st * (n - 1) for st, n in zip(steps, idx.shape))
    if min(steps, default=0) < 0 or last >= arr.size:
        raise AssertionError("index grid is not a forward affine grid")
    view = np.lib.stride_tricks.as_strided(arr[start:], shape=idx.shape, strides=[st * arr.itemsize for st in steps])
    probe = np.arange(arr.size)
    if not np.array_equal(np.lib.stride_tricks.as_strided(probe[start:], shape=idx.shape,
                                                          strides=[st * probe.itemsize for st in steps]), idx):
        raise AssertionError("index grid is not affine")
    return view


def _row_norms(x: np.ndarray, axis: int) -> np.ndarray:
    """np.linalg.norm(x, axis=axis) of a real array: numpy's own expression for that case (sqrt of the add-reduce
    of x * x), without its dispatch and argument checks (the merit runs it a few thousand times a trial)."""
    return np.sqrt(np.add.reduce(x * x, axis=axis))


class _Pattern:
    """Collects (row, col) entries block by block; after ``freeze`` maps entry order to CSC data order."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.count = 0

    def add(self, rows: np.ndarray, cols: np.ndarray) -> slice:
        rows, cols = np.broadcast_arrays(np.asarray(rows).ravel(), np.asarray(cols).ravel())
        self.rows.append(rows.astype(np.int64))
        self.cols.append(cols.astype(np.int64))
        start = self.count
        self.count += rows.size
        return slice(start, self.count)

    def freeze(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        ids = np.arange(1, rows.size + 1, dtype=float)
        mat = sp.coo_matrix((ids, (rows, cols)), shape=shape).tocsc()
        if mat.nnz != rows.size or not np.array_equal(np.sort(mat.data), ids):
            raise AssertionError("duplicate entries in the SOCP pattern")
        mat.sort_indices()
        perm = mat.data.astype(np.int64) - 1  # CSC position i holds entry perm[i]
        return mat, perm


class ScpProblem:
    """Owns the SOCP's fixed sparsity pattern, its preallocated per-iteration values (A, q, b) and the one Clarabel
    solver built on it, plus the SCvx trust-region loop around it.

    Never rebuilds the pattern or the solver after construction; knows no mission phase or fallback policy (the
    planner's), no clock and no I/O."""

    def __init__(self, cfg: OffboardConfig) -> None:
        self.cfg = cfg
        self._init_geometry(cfg)
        self._init_variables()
        pattern, cones = self._build_pattern()
        self._build_cost(cfg.planner)
        self.alpha_min = cfg.planner.alpha_min
        self.last_subproblem: Subproblem | None = None
        self._no_col = CollisionLinearisation(np.zeros(self.N, bool), np.full(self.N, np.inf), np.zeros((self.N, 3)))
        # Benchmarks set a list here to receive (subproblem, optimal cost, status) of every iteration.
        self.record: list[tuple[Subproblem, float, str]] | None = None
        self._col_p = np.zeros((self.N, 3))
        # (x0, clipped inputs, reference, rollout, trajectory cost) of this replan's initial guesses
        self._col_cache: tuple | None = None   # _collision_terms': (col, _col_p, terms)
        self._guess_rollouts: list[tuple[np.ndarray, np.ndarray, ScpReference, np.ndarray, float]] = []
        self._init_views()
        self._build_solver(cfg, pattern, cones)

    # ------------------------------------------------------------------ construction, one job per method
    def _init_geometry(self, cfg: OffboardConfig) -> None:
        """Horizon, model, obstacles, input bounds and docking geometry from the config."""
        pc = cfg.planner
        self.N = N = pc.horizon
        self.Kc = Kc = min(pc.cone_knots, N)
        self.model = ReducedModel(cfg.world.gravity, pc.tau_rp, pc.tau_t, pc.dt)
        self.dt = pc.dt
        self.obstacles = np.array([o.center for o in cfg.world.obstacles], float).reshape(-1, 3)
        # planner.clearance is R_o + r_safe of the paper; never less than an obstacle's own radius. The margin
        # keeps the chord between two knots and the chaser's tracking/estimation error outside it (paper.toml).
        self.obstacle_clearance = np.array([max(pc.clearance, o.radius) + pc.obstacle_margin
                                            for o in cfg.world.obstacles], float)
        self.distance = ChaserTargetDistance(cfg.vehicles.chaser.arm_length_m, cfg.vehicles.target.arm_length_m,
                                             pc.collision_activation_margin, hull=cfg.airframe)
        tilt = math.radians(pc.max_tilt_deg)
        self.u_min = np.array([-tilt, -tilt, pc.thrust_min])
        self.u_max = np.array([tilt, tilt, pc.thrust_max])
        self.u_scale = self.u_max - self.u_min  # trust-region units: full range of each input
        self.u_hover = np.array([0.0, 0.0, cfg.world.gravity])
        # the input cost's zero: hover (this project) or u = 0 (the paper's R u'u); see planner.input_cost_about_hover
        self.u_cost_ref = self.u_hover if cfg.planner.input_cost_about_hover else np.zeros(3)
        axis = np.asarray(cfg.docking.axis, float)
        self.axis = axis / np.linalg.norm(axis)
        self.cos_cone = math.cos(math.radians(cfg.docking.cone_half_angle_deg))
        self.cone_k = np.arange(N - Kc + 1, N + 1)  # knots (1..N) carrying the cone
        self._cone_axis_vals = np.tile(self.axis / self.cos_cone, Kc)  # the cone rows' constant A values

    def _init_variables(self) -> None:
        """Column indices of the decision vector's blocks (module docstring)."""
        N, Kc = self.N, self.Kc
        k3 = np.arange(3 * N).reshape(N, 3)
        self.iP, self.iV, self.iS, self.iU, self.iNU = (k3 + j * 3 * N for j in range(5))
        self.iSIG = 15 * N + np.arange(Kc)
        self.iSOBS = 15 * N + Kc
        self.iSCOL = self.iSOBS + 1
        self.n = self.iSCOL + 1

    def _build_pattern(self) -> tuple[sp.csc_matrix, ConeSpec]:
        """Every row block in the solver's cone order (zero, nonnegative, SOC); the constant values go into
        ``self._vals``, the Jacobian-dependent ones keep their slices for ``assemble``."""
        pat = _Pattern()
        const_vals: list[tuple[slice, np.ndarray]] = []
        r = self._dynamics_rows(pat, const_vals, 0)
        self.r_zero = r
        r = self._input_box_rows(pat, const_vals, r)
        r = self._distance_rows(pat, const_vals, r)
        r = self._slack_rows(pat, const_vals, r)
        self.r_nonneg = r - self.r_zero
        r = self._speed_rows(pat, const_vals, r)
        r = self._cone_rows(pat, const_vals, r)
        self.m = r
        cones = ConeSpec(zero=self.r_zero, nonneg=self.r_nonneg, soc=(4,) * (self.N + self.Kc))
        A, self._perm = pat.freeze((self.m, self.n))
        self._vals = np.zeros(pat.count)
        for sl, v in const_vals:
            self._vals[sl] = v
        return A, cones

    def _dynamics_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Equality rows: position (trapezoid), velocity (linearised, with virtual control) and lag dynamics."""
        N, dt = self.N, self.dt
        # p rows: p_{k+1} - p_k - dt/2 (v_k + v_{k+1}) = 0
        rp = r + np.arange(3 * N).reshape(N, 3)
        r += 3 * N
        const_vals.append((pat.add(rp, self.iP), np.ones(3 * N)))
        const_vals.append((pat.add(rp[1:], self.iP[:-1]), -np.ones(3 * (N - 1))))
        const_vals.append((pat.add(rp, self.iV), -0.5 * dt * np.ones(3 * N)))
        const_vals.append((pat.add(rp[1:], self.iV[:-1]), -0.5 * dt * np.ones(3 * (N - 1))))
        # v rows: v_{k+1} - v_k - dt Js_k s_k - dt Ju_k u_k - nu_k = c_k
        rv = r + np.arange(3 * N).reshape(N, 3)
        r += 3 * N
        const_vals.append((pat.add(rv, self.iV), np.ones(3 * N)))
        const_vals.append((pat.add(rv[1:], self.iV[:-1]), -np.ones(3 * (N - 1))))
        const_vals.append((pat.add(rv, self.iNU), -np.ones(3 * N)))
        # (k, i, j) entries: row rv[k, i], column s_{k}[j] / u_k[j]
        self.sl_js = pat.add(np.broadcast_to(rv[1:, :, None], (N - 1, 3, 3)),
                             np.broadcast_to(self.iS[:-1, None, :], (N - 1, 3, 3)))
        self.sl_ju = pat.add(np.broadcast_to(rv[:, :, None], (N, 3, 3)),
                             np.broadcast_to(self.iU[:, None, :], (N, 3, 3)))
        # lag rows: s_{k+1} - alpha s_k - (1 - alpha) u_k = 0
        rs = r + np.arange(3 * N).reshape(N, 3)
        r += 3 * N
        alpha = self.model.alpha
        const_vals.append((pat.add(rs, self.iS), np.ones(3 * N)))
        const_vals.append((pat.add(rs[1:], self.iS[:-1]), np.tile(-alpha, N - 1)))
        const_vals.append((pat.add(rs, self.iU), np.tile(-(1.0 - alpha), N)))
        self.rv, self.rp, self.rs = rv, rp, rs
        return r

    def _input_box_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Input box (trust region intersected with the actuator limits): u <= hi, -u <= -lo."""
        N = self.N
        self.r_uhi = r + np.arange(3 * N)
        r += 3 * N
        self.r_ulo = r + np.arange(3 * N)
        r += 3 * N
        const_vals.append((pat.add(self.r_uhi, self.iU.ravel()), np.ones(3 * N)))
        const_vals.append((pat.add(self.r_ulo, self.iU.ravel()), -np.ones(3 * N)))
        return r

    def _distance_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Linearised obstacle and chaser-target distance half-spaces, one shared slack per family."""
        N, n_obs = self.N, self.obstacles.shape[0]
        # obstacle rows: -n'p_k - s_obs <= -(offset)
        self.r_obs = r + np.arange(n_obs * N).reshape(n_obs, N)
        r += n_obs * N
        self.sl_obs = pat.add(np.broadcast_to(self.r_obs[:, :, None], (n_obs, N, 3)),
                              np.broadcast_to(self.iP[None], (n_obs, N, 3)))
        const_vals.append((pat.add(self.r_obs, self.iSOBS), -np.ones(n_obs * N)))
        # chaser-target distance rows: -g'p_k - s_col <= -(offset)
        self.r_col = r + np.arange(N)
        r += N
        self.sl_col = pat.add(np.broadcast_to(self.r_col[:, None], (N, 3)), self.iP)
        const_vals.append((pat.add(self.r_col, self.iSCOL), -np.ones(N)))
        return r

    def _slack_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Slacks >= 0 (cone knots, obstacle family, chaser-target family)."""
        Kc = self.Kc
        self.r_slack = r + np.arange(Kc + 2)
        r += Kc + 2
        slack_cols = np.concatenate([self.iSIG, [self.iSOBS, self.iSCOL]])
        const_vals.append((pat.add(self.r_slack, slack_cols), -np.ones(Kc + 2)))
        return r

    def _speed_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Speed SOC per knot: (Vmax, v_k)."""
        N = self.N
        self.r_speed = r + np.arange(4 * N).reshape(N, 4)
        r += 4 * N
        const_vals.append((pat.add(self.r_speed[:, 1:], self.iV), -np.ones(3 * N)))
        return r

    def _cone_rows(self, pat: _Pattern, const_vals: list, r: int) -> int:
        """Docking-cone SOC per cone knot: ((-a'(p - r) + sigma)/cos, p - r)."""
        Kc = self.Kc
        self.r_cone = r + np.arange(4 * Kc).reshape(Kc, 4)
        r += 4 * Kc
        pk = self.iP[self.cone_k - 1]
        self.sl_cone0 = pat.add(np.broadcast_to(self.r_cone[:, :1], (Kc, 3)), pk)
        const_vals.append((pat.add(self.r_cone[:, 0], self.iSIG), -np.ones(Kc) / self.cos_cone))
        self.sl_cone1 = pat.add(self.r_cone[:, 1:], pk)
        return r

    def _build_cost(self, pc) -> None:  # noqa: ANN001 - the planner config table
        """Diagonal P (constant), the constant parts of q (slack penalties) and of b (the speed limit)."""
        N, n, wt = self.N, self.n, pc.weights
        wp = np.tile(np.asarray(wt.q, float), (N, 1))
        wp[-1] = wt.q_f
        wp_free = wp.copy()
        if wt.q_outside_cone is not None:
            wp_free[:-1] = np.asarray(wt.q_outside_cone, float)
        self._wp_by_cone = {True: wp, False: wp_free}   # position weights with the cone on / off
        wv = np.full((N, 3), wt.q_v)
        wv[-1] = wt.q_v_f
        ws = np.tile([wt.q_att, wt.q_att, 0.0], (N, 1))
        ws[-1] = [wt.q_att_f, wt.q_att_f, 0.0]
        wu = np.tile(np.asarray(wt.r, float), (N, 1))
        self.wv, self.ws, self.wu, self.rho_u = wv, ws, wu, wt.rho_u
        self.rho_nu, self.rho_c, self.rho_s = wt.rho_nu, wt.rho_c, wt.rho_s
        diag = np.zeros(n)
        diag[self.iP] = 2 * wp
        diag[self.iV] = 2 * wv
        diag[self.iS] = 2 * ws
        diag[self.iU] = 2 * (wu + wt.rho_u)
        diag[self.iNU] = 2 * wt.rho_nu
        self.wr = np.asarray(wt.r_rate, float)   # input-rate weights (0: the paper's cost)
        self.rate_cost = bool(np.any(self.wr > 0.0))
        if self.rate_cost:
            # sum_k wr (du_k - du_{k-1})^2 over k = 0..N-1 (du_{-1} = 0: the command in flight is data): 4 wr on
            # the diagonal (2 wr for the last input), -2 wr between consecutive knots (upper triangle only)
            diag[self.iU] += 2.0 * self.wr * np.where(np.arange(N)[:, None] < N - 1, 2.0, 1.0)
            rows, cols = self.iU[:-1].ravel(), self.iU[1:].ravel()
            off = sp.csc_matrix((np.tile(-2.0 * self.wr, N - 1), (rows, cols)), shape=(n, n))
            self.P = (sp.diags(diag, format="csc") + off).tocsc()
            self.P.sort_indices()
        else:
            self.P = sp.diags(diag, format="csc")
        # the P values with the cone off: the same pattern, only the position diagonal differs
        self._two_costs = wt.q_outside_cone is not None
        free = self.P.data.copy()
        P = self.P
        for c, w in zip(self.iP.ravel(), (2 * wp_free).ravel()):
            lo, hi = P.indptr[c], P.indptr[c + 1]
            free[lo + int(np.flatnonzero(P.indices[lo:hi] == c)[0])] = w
        self._P_data_by_cone = {True: P.data.copy(), False: free}
        self._P_cone = True       # which P the solver holds (it is built with the cone on)
        self._q = np.zeros(n)
        self._q[self.iSIG] = wt.rho_c
        self._q[self.iSOBS] = self._q[self.iSCOL] = wt.rho_s
        self._b = np.zeros(self.m)
        self._b[self.r_speed[:, 0]] = pc.max_speed

    def _init_views(self) -> None:
        """Views of b and q at each row / column block ``assemble`` writes (b and q are never reallocated), and the
        CSC positions of A's entries that ``assemble`` changes (Jacobians, distance normals, cone): after one full
        update only those are handed to the solver."""
        b, q = self._b, self._q
        self._b_rp, self._b_rv, self._b_rs = (_grid_view(b, r) for r in (self.rp, self.rv, self.rs))
        self._b_uhi, self._b_ulo = _grid_view(b, self.r_uhi), _grid_view(b, self.r_ulo)
        self._b_obs = _grid_view(b, self.r_obs) if self.r_obs.size else None
        self._b_col, self._b_speed = _grid_view(b, self.r_col), _grid_view(b, self.r_speed[:, 1:])
        self._b_cone0, self._b_cone1 = _grid_view(b, self.r_cone[:, 0]), _grid_view(b, self.r_cone[:, 1:])
        self._q_p, self._q_v, self._q_s, self._q_u = (_grid_view(q, i) for i in (self.iP, self.iV, self.iS, self.iU))
        changing = np.zeros(self._vals.size, bool)
        for sl in (self.sl_js, self.sl_ju, self.sl_obs, self.sl_col, self.sl_cone0, self.sl_cone1):
            changing[sl] = True
        positions = np.flatnonzero(changing[self._perm])  # CSC positions, ascending
        self._a_changing = (positions.tolist(), self._perm[positions])  # (positions, entries at them)

    def _build_solver(self, cfg: OffboardConfig, pattern: sp.csc_matrix, cones: ConeSpec) -> None:
        """The one Clarabel solver, created on representative values.

        Clarabel equilibrates once, at construction, and scales later updates with that equilibration: build it
        on representative values (hover at the origin, cone on, docking point below), not on placeholders."""
        N, pc = self.N, cfg.planner
        self.solver: SocpSolver | None = None
        x_rep = np.zeros(12)
        x_rep[8] = cfg.world.gravity
        u_rep = np.tile(self.u_hover, (N, 1))
        apex = np.tile([0.0, 0.0, -0.5], (N + 1, 1))
        rep = ScpReference(np.zeros((N + 1, 3)), np.zeros((N + 1, 3)), apex, apex, True)
        X_rep = self.model.rollout(x_rep, u_rep)
        col = CollisionLinearisation(np.ones(N, bool), np.full(N, 0.5), np.tile([0.0, 0.0, 1.0], (N, 1)))
        self.assemble(x_rep, X_rep, u_rep, rep, pc.trust_radius_init, col)
        self.A = sp.csc_matrix((self._vals[self._perm], pattern.indices, pattern.indptr), shape=pattern.shape)
        self.solver = SocpSolver(self.P, self._q, self.A, self._b, cones, max_iter=pc.solver_max_iter,
                                 tol=pc.solver_tol)

    # ------------------------------------------------------------------ costs on trajectories
    def position_weights(self, cone_active: bool) -> np.ndarray:
        """(N, 3) position weights of knots 1..N: ``q`` with the cone on, ``q_outside_cone`` (if set) with it off."""
        return self._wp_by_cone[bool(cone_active)]

    def trajectory_cost(self, X: np.ndarray, U: np.ndarray, ref: ScpReference) -> float:
        """Stage + terminal cost (no proximal term, no penalties) of knots 1..N and inputs 0..N-1."""
        dp = X[1:, PS] - ref.position[1:]
        dv = X[1:, VS] - ref.velocity[1:]
        du = U - self.u_cost_ref
        wp = self.position_weights(ref.cone_active)
        # ndarray.sum is np.sum's own reduction (np.add.reduce), without its dispatch
        cost = float((wp * dp * dp).sum() + (self.wv * dv * dv).sum() + (self.ws * X[1:, SS] ** 2).sum()
                     + (self.wu * du * du).sum())
        if self.rate_cost:
            c = self._input_changes(U, ref)
            cost += float((self.wr * c * c).sum())
        return cost

    @staticmethod
    def _input_changes(U: np.ndarray, ref: ScpReference) -> np.ndarray:
        """(N, 3) u_k - u_{k-1}, with u_{-1} the command in flight (``ref.u_prev``; u_0 itself when unknown)."""
        c = np.empty_like(U)
        c[1:] = U[1:] - U[:-1]
        c[0] = 0.0 if ref.u_prev is None else U[0] - ref.u_prev
        return c

    def constraint_penalty(self, X: np.ndarray, ref: ScpReference, col: CollisionLinearisation) -> float:
        """Exact penalties of the (nonlinear) obstacle and cone constraints, linearised distance rows."""
        p = X[1:, PS]
        pen = 0.0
        if self.obstacles.size:
            diff = p[None] - self.obstacles[:, None]
            d = _row_norms(diff, 2)
            pen += self.rho_s * max(0.0, float(np.max(self.obstacle_clearance[:, None] - d)))
        if ref.cone_active:
            e = p[self.cone_k - 1] - ref.cone_apex[self.cone_k]
            viol = _row_norms(e, 1) * self.cos_cone + e @ self.axis
            pen += self.rho_c * float(np.sum(np.maximum(viol, 0.0)))
        if col.active.any():
            lin = col.distance + np.einsum("ki,ki->k", col.gradient, p - self._col_p)  # linearised about _col_p
            pen += self.rho_s * max(0.0, float(np.max(np.where(col.active, self.alpha_min - lin, -np.inf))))
        return pen

    def merit(self, X: np.ndarray, U: np.ndarray, ref: ScpReference, col: CollisionLinearisation) -> float:
        return self._merit_parts(X, U, ref, col)[0]

    def _merit_parts(self, X: np.ndarray, U: np.ndarray, ref: ScpReference, col: CollisionLinearisation
                     ) -> tuple[float, float]:
        """(merit, trajectory cost): the SCvx loop needs the cost of the nominal again as the convex cost at zero
        deviation, so it keeps it instead of recomputing it."""
        cost = self.trajectory_cost(X, U, ref)
        return cost + self.constraint_penalty(X, ref, col), cost

    def initial_guess_merit(self, x0: np.ndarray, U: np.ndarray, ref: ScpReference) -> float:
        """Merit of an input sequence rolled out from x0, without the distance rows (they are linearised about
        whichever guess wins, so they cannot judge between guesses)."""
        U = np.clip(U, self.u_min, self.u_max)
        X = self.model.rollout(x0, U)
        merit, cost = self._merit_parts(X, U, ref, self._no_col)
        # the winner is rolled out again from the same state as the SCvx loop's first nominal: kept for it
        self._guess_rollouts = self._guess_rollouts[-1:] + [(np.array(x0, dtype=float), U, ref, X, cost)]
        return merit

    def _first_nominal(self, x0: np.ndarray, U: np.ndarray, ref: ScpReference) -> tuple[np.ndarray, float | None]:
        """(rollout of the clipped inputs U from x0, its trajectory cost or None): the one ``initial_guess_merit``
        made of the same inputs from the same state (compared byte for byte) when there is one, else a new
        rollout; the kept rollouts are dropped either way (one replan's guesses)."""
        kept, self._guess_rollouts = self._guess_rollouts, []
        x0_bytes, u_bytes = np.asarray(x0, dtype=float).tobytes(), U.tobytes()
        for x0_k, U_k, ref_k, X_k, cost_k in kept:
            if ref_k is ref and U_k.tobytes() == u_bytes and x0_k.tobytes() == x0_bytes:
                return X_k, cost_k
        return self.model.rollout(x0, U), None

    # ------------------------------------------------------------------ one subproblem
    def linearise_collision(self, X: np.ndarray, ref: ScpReference, yaw: float) -> CollisionLinearisation:
        """Distance rows for knots 1..N about the nominal ``X``, keeping the side the chaser is on.

        The hulls are thin (a few cm) next to the distance covered in one knot, so a nominal may pass through
        the target between two knots, or the target may rise through a hovering nominal. Linearised where the
        nominal is already on the far side, the row would push the chaser further through. So the
        linearisation is chained from the current relative position (knot 0): where the gradient turns by more
        than 90 degrees from the previous knot's, the previous knot's plane is kept (evaluated at this knot, it
        moves with the target), which holds the chaser on the side it is on.
        """
        rel = X[:, PS] - ref.target  # knots 0..N
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> common yaw frame
        lin = self.distance.linearise(rel @ rot.T)
        active, dist = lin.active.copy(), lin.distance.copy()
        grad = lin.gradient @ rot  # back to world
        if active.any():
            for k in range(1, rel.shape[0]):  # fallback-free scalar chain over at most N knots
                if active[k] and active[k - 1] and float(grad[k] @ grad[k - 1]) < 0.0:
                    grad[k] = grad[k - 1]
                    dist[k] = dist[k - 1] + float(grad[k - 1] @ (rel[k] - rel[k - 1]))
        return CollisionLinearisation(active[1:], dist[1:], grad[1:])

    def _collision_terms(self, col: CollisionLinearisation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gradient rows, their offsets, A's values) of the distance rows: one linearisation (about ``_col_p``)
        serves a whole replan, so they are computed once for it, not in every iteration's assemble. The cache
        holds the objects it was computed from, so an identity match cannot be a recycled id."""
        cached = self._col_cache
        if cached is not None and cached[0] is col and cached[1] is self._col_p:
            return cached[2]
        g = np.where(col.active[:, None], col.gradient, 0.0)
        col_off = np.where(col.active, self.alpha_min - col.distance + np.einsum("ki,ki->k", g, self._col_p), -1.0)
        terms = (g, col_off, (-g).ravel())
        self._col_cache = (col, self._col_p, terms)
        return terms

    def assemble(self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, ref: ScpReference, radius: float,
                 col: CollisionLinearisation) -> Subproblem:
        """Write q, b and A's values for the linearisation about the nominal (X, U) into the solver.

        The variables are deviations from the nominal, so the solver's objective is the change of the convex cost
        (no large constant offset: Clarabel's gap tolerances then mean what they say). ``X`` is normally the
        nonlinear rollout of ``U`` from ``x0``; the nominal's own defect in the exact rows is carried in ``b``.
        """
        N, dt, mdl = self.N, self.dt, self.model
        mean = mdl.step_mean(X[:-1, SS], U)
        acc, J = mdl.acceleration_and_jacobian(mean, x0[WS])  # (N, 3), (N, 3, 3); w broadcasts over the knots
        js = J * mdl.beta
        ju = J * (1.0 - mdl.beta)
        vals = self._vals
        vals[self.sl_js] = (-dt * js[1:]).ravel()
        vals[self.sl_ju] = (-dt * ju).ravel()
        b = self._b  # written through the block views of _init_views
        p_bar, v_bar, s_bar = X[:, PS], X[:, VS], X[:, SS]
        # dynamics rows: minus the nominal's defect (zero for a rollout)
        self._b_rp[...] = -(p_bar[1:] - p_bar[:-1] - 0.5 * dt * (v_bar[:-1] + v_bar[1:]))
        self._b_rv[...] = -(v_bar[1:] - v_bar[:-1] - dt * acc)
        self._b_rs[...] = -(s_bar[1:] - mdl.alpha * s_bar[:-1] - (1.0 - mdl.alpha) * U)
        # input box with the trust region
        lo = np.maximum(self.u_min, U - radius * self.u_scale)
        hi = np.minimum(self.u_max, U + radius * self.u_scale)
        self._b_uhi[...] = (hi - U).ravel()
        self._b_ulo[...] = (U - lo).ravel()
        # obstacles: |p_bar - p_o| + n'dp >= clearance - s, n from the nominal
        pk = p_bar[1:]
        n_obs = self.obstacles.shape[0]
        if n_obs:
            diff = pk[None] - self.obstacles[:, None]
            dist = _row_norms(diff, 2)[..., None]   # np.linalg.norm(..., keepdims=True)
            normal = np.where(dist > 1e-6, diff / np.maximum(dist, 1e-6), np.array([0.0, 0.0, 1.0]))
            offset = self.obstacle_clearance[:, None] + np.einsum("oki,oi->ok", normal, self.obstacles)
            vals[self.sl_obs] = (-normal).ravel()
            self._b_obs[...] = np.einsum("oki,ki->ok", normal, pk) - offset
        else:
            normal = np.zeros((0, N, 3))
            offset = np.zeros((0, N))
        # chaser-target distance: d_bar + g'(p - p_lin) >= alpha_min - s
        g, col_off, neg_g = self._collision_terms(col)
        vals[self.sl_col] = neg_g
        self._b_col[...] = np.einsum("ki,ki->k", g, pk) - col_off
        # speed SOC around the nominal velocity
        self._b_speed[...] = v_bar[1:]
        # cone
        e_bar = p_bar[self.cone_k] - ref.cone_apex[self.cone_k]
        if ref.cone_active:
            vals[self.sl_cone0] = self._cone_axis_vals
            vals[self.sl_cone1] = -1.0
            self._b_cone0[...] = -(e_bar @ self.axis) / self.cos_cone
            self._b_cone1[...] = e_bar
        else:
            vals[self.sl_cone0] = 0.0
            vals[self.sl_cone1] = 0.0
            self._b_cone0[...] = 1.0
            self._b_cone1[...] = 0.0
        # linear cost terms: gradients of the quadratic costs at the nominal
        q = self._q
        cone_on = bool(ref.cone_active)
        self._q_p[...] = 2.0 * self.position_weights(cone_on) * (pk - ref.position[1:])
        self._q_v[...] = 2.0 * self.wv * (v_bar[1:] - ref.velocity[1:])
        self._q_s[...] = 2.0 * self.ws * s_bar[1:]
        self._q_u[...] = 2.0 * self.wu * (U - self.u_cost_ref)
        if self.rate_cost:   # gradient of sum_k wr c_k^2 at the nominal: 2 wr (c_k - c_{k+1}), c_N = 0
            c = self._input_changes(U, ref)
            g = c.copy()
            g[:-1] -= c[1:]
            self._q_u[...] += 2.0 * self.wr * g
        if self.solver is not None:
            if self.solver.needs_full_A:
                a_data = vals[self._perm]
            else:  # the other entries are the constants the last full update already wrote
                positions, entries = self._a_changing
                a_data = (positions, vals[entries])
            p_data = None
            if self._two_costs and cone_on is not self._P_cone:
                p_data = self._P_data_by_cone[cone_on]
                self._P_cone = cone_on
            self.solver.update(q=q, A_data=a_data, b=b, P_data=p_data)
        sub = Subproblem(x0=x0, x_bar=X, u_bar=U, jac_s=js, jac_u=ju, acc_bar=acc, u_lo=lo, u_hi=hi,
                         obs_normal=normal, obs_offset=offset, col_grad=g, col_offset=col_off, ref=ref)
        self.last_subproblem = sub
        return sub

    def unpack(self, z: np.ndarray, sub: Subproblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Absolute (states knots 1..N as (N, 9) [p, v, s], inputs (N, 3), nu (N, 3)) from a solution."""
        X = np.concatenate([z[self.iP], z[self.iV], z[self.iS]], axis=1) + sub.x_bar[1:, 0:9]
        return X, z[self.iU] + sub.u_bar, z[self.iNU]

    # ------------------------------------------------------------------ the SCvx loop
    def solve(self, x0: np.ndarray, u_init: np.ndarray, ref: ScpReference, yaw: float = 0.0,
              max_iterations: int | None = None) -> ScpResult:
        pc = self.cfg.planner
        iters = pc.max_iterations if max_iterations is None else max_iterations
        U = np.clip(u_init, self.u_min, self.u_max)
        X, cost_ref = self._first_nominal(x0, U, ref)
        t_col = time.perf_counter()
        col = self.linearise_collision(X, ref, yaw)  # once per replan: the pairs barely move within one
        collision_s = time.perf_counter() - t_col
        self._col_p = X[1:, PS].copy()
        # cost_ref: trajectory_cost of the nominal (X, U); the merit is that plus the penalties (merit's own sum)
        if cost_ref is None:
            J_ref, cost_ref = self._merit_parts(X, U, ref, col)
        else:
            J_ref = cost_ref + self.constraint_penalty(X, ref, col)
        radius = pc.trust_radius_init
        timings: list[IterationTiming] = []
        status, accepted, solved_any = "NotSolved", 0, False
        adopted_status = ""  # status of the solve whose inputs are adopted (a later failure does not replace it)
        nu_norm = cone_slack = 0.0
        termination = ScpTermination.MAX_ITERATIONS
        for _ in range(iters):
            t0 = time.perf_counter()
            self.assemble(x0, X, U, ref, radius, col)
            J_lin0 = cost_ref  # the convex cost at the nominal (deviations zero)
            t1 = time.perf_counter()
            res = self.solver.solve()
            t2 = time.perf_counter()
            status = res.status
            if self.record is not None:
                self.record.append((self.last_subproblem, res.objective + J_lin0, status))
            if not res.ok:
                timings.append(IterationTiming(t1 - t0, t2 - t1, time.perf_counter() - t0))
                termination = ScpTermination.SOLVER_FAILED
                break
            solved_any = True
            z = res.x
            du = z[self.iU]
            U_new = np.clip(U + du, self.u_min, self.u_max)
            nu = z[self.iNU]
            L = res.objective + J_lin0 - self.rho_u * float(np.sum(du * du))
            X_new = self.model.rollout(x0, U_new)
            J_new, cost_new = self._merit_parts(X_new, U_new, ref, col)
            predicted = J_ref - L
            actual = J_ref - J_new
            if predicted > 1e-12:
                ratio = actual / predicted
            else:
                # The convex model predicts no improvement: converged if the step does not make the merit worse,
                # rejected (never accepted on a made-up ratio of 1) if it does.
                ratio = 1.0 if actual >= 0.0 else -math.inf
            cand_nu, cand_sig = float(np.linalg.norm(nu)), float(np.sum(z[self.iSIG]))
            if ratio >= pc.ratio_reject:
                X, U, J_ref, cost_ref = X_new, U_new, J_new, cost_new
                accepted += 1
                adopted_status = status
                nu_norm, cone_slack = cand_nu, cand_sig
            if ratio < pc.ratio_shrink:
                radius = max(pc.trust_radius_min, 0.5 * radius)
            elif ratio > pc.ratio_grow:
                radius = min(pc.trust_radius_max, 2.0 * radius)
            timings.append(IterationTiming(t1 - t0, t2 - t1, time.perf_counter() - t0))
            if ratio >= pc.ratio_reject and predicted <= pc.convergence_tol * max(abs(J_ref), 1.0):
                termination = ScpTermination.CONVERGED
                break
        # Every step rejected: the nominal (the warm start) is the best iterate known and it is what is returned,
        # said as such (the planner counts it as a fallback), never labelled with a solver status.
        if solved_any and accepted == 0:
            adopted_status = NO_STEP_ADOPTED
            termination = ScpTermination.NO_STEP_ADOPTED
        return ScpResult(status=adopted_status if solved_any else status, ok=solved_any, inputs=U, states=X,
                         iterations=len(timings), accepted=accepted, virtual_control_norm=nu_norm,
                         cone_slack=cone_slack, cost=J_ref, timings=tuple(timings), collision_s=collision_s,
                         termination=termination)
