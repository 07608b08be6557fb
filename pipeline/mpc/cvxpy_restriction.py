"""The convex restriction of the set-erosion MPC (paper eq. 3) as one DPP CVXPY problem.

Built once per horizon length m; each SCP iteration only updates Parameters:

- ``z0``, ``x0``: the measured state X_t and the nominal state x_t;
- ``A_z``, ``B_z``, ``c_z`` and ``A_x``, ``B_x``, ``c_x``: the dynamics of the two predictions
  linearised about the previous iterate (row k holds the flattened Jacobian at step k, so
  each Parameter is one vectorised quantity: hundreds of small Parameters would cost
  milliseconds per solve);
- ``normal_x``, ``normal_y``, ``offset``: the tangent half-spaces of the inflated obstacles at
  the previous nominal iterate, ``(m, J)``; the tube radius is folded into ``offset``;
- ``u_ref``, ``trust``: the trust region ``‖u - u_ref‖∞ <= trust``.

Only products Parameter × Variable appear, so the problem is DPP and re-solving skips the
CVXPY compilation (asserted in the tests).
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np

from pipeline.mpc.base import RestrictionSpec, Solution, SolverStatus, SubproblemData
from pipeline.mpc.settings import CostSpec
from pipeline.mpc.terminal_forms import cvxpy_form

__all__ = ["ConvexRestriction", "cost_expression"]


def cost_expression(cost: CostSpec, z: cp.Expression, u: cp.Expression,
                    goal: np.ndarray) -> cp.Expression:
    """The cost of :class:`~pipeline.mpc.settings.CostSpec` as a CVXPY expression."""
    m = u.shape[0]
    dz = z - np.broadcast_to(goal, (m + 1, goal.size))
    if cost.kind == "l1":
        w = cost.weights(goal.size)
        weighted = cp.multiply(np.broadcast_to(w, (m + 1, goal.size)), dz)
        return (cost.a * cp.sum(cp.abs(weighted[:m])) + cost.b * cp.sum(cp.abs(u))
                + cost.a * cp.norm(weighted[m], 2))
    return (cp.sum(cp.multiply(np.broadcast_to(cost.q, (m, goal.size)), cp.square(dz[:m])))
            + cp.sum(cp.multiply(np.broadcast_to(cost.r, u.shape), cp.square(u)))
            + cp.sum(cp.multiply(np.asarray(cost.q_terminal), cp.square(dz[m]))))


class ConvexRestriction:
    """The convex subproblem of a :class:`~pipeline.mpc.base.RestrictionSpec`, in CVXPY.

    A :class:`~pipeline.mpc.base.Restriction` backend.

    Parameters
    ----------
    spec : RestrictionSpec
    solver : str
        An installed CVXPY solver.
    solver_options : dict, optional
        Passed to ``Problem.solve``.
    """

    def __init__(self, spec: RestrictionSpec, solver: str = "CLARABEL",
                 solver_options: dict | None = None) -> None:
        n, p, m, n_obstacles = spec.n, spec.p, spec.m, spec.n_obstacles
        position, u_low, u_high, goal = spec.position, spec.u_low, spec.u_high, spec.goal
        terminal, cost, soft = spec.terminal, spec.cost, spec.soft
        self.solver, self.solver_options = solver, dict(solver_options or {})
        self.n, self.p, self.m, self.n_obstacles = n, p, m, n_obstacles
        self.soft = soft  # phase-1 penalty, or None for the hard problem
        self.u = cp.Variable((m, p), name="u")
        self.z = cp.Variable((m + 1, n), name="z")
        self.x = cp.Variable((m + 1, n), name="x_nominal")
        self.z0 = cp.Parameter(n, name="z0")
        self.x0 = cp.Parameter(n, name="x0")
        self.A_z = cp.Parameter((m, n * n), name="A_z")
        self.B_z = cp.Parameter((m, n * p), name="B_z")
        self.c_z = cp.Parameter((m, n), name="c_z")
        self.A_x = cp.Parameter((m, n * n), name="A_x")
        self.B_x = cp.Parameter((m, n * p), name="B_x")
        self.c_x = cp.Parameter((m, n), name="c_x")
        self.u_ref = cp.Parameter((m, p), name="u_ref")
        self.trust = cp.Parameter(nonneg=True, name="trust")
        # Time-varying linear dynamics, vectorised over k: with E replicating z[k, j] into
        # column i·n + j and S summing over j, (multiply(A, z E)) S)[k, i] = Σ_j A[k,i,j] z[k,j].
        # One Parameter×expression product per quantity keeps DPP and the fast C++ backend.
        spread_n, sum_n = _spread(n, n)
        spread_p, sum_p = _spread(n, p)
        constraints = [self.z[0] == self.z0, self.x[0] == self.x0]
        penalty = 0.0
        for state, A, B, c in ((self.z, self.A_z, self.B_z, self.c_z),
                               (self.x, self.A_x, self.B_x, self.c_x)):
            constraints.append(
                state[1:] == cp.multiply(A, state[:-1] @ spread_n) @ sum_n
                + cp.multiply(B, self.u @ spread_p) @ sum_p + c)
        # explicit (m, p) bounds: a broadcast (p,) constant drops CVXPY to its slow backend
        constraints += [self.u >= np.tile(u_low, (m, 1)), self.u <= np.tile(u_high, (m, 1)),
                        cp.abs(self.u - self.u_ref) <= self.trust]
        if n_obstacles:
            # one (m, J) parameter per state the rows read (two for a planar position)
            self.normals = [cp.Parameter((m, n_obstacles), name=f"normal_{c}")
                            for c in range(len(position))]
            self.offset = cp.Parameter((m, n_obstacles), name="offset")
            ones = np.ones((1, n_obstacles))
            slack: Any = 0.0  # a CVXPY variable when soft
            if soft is not None:
                slack = cp.Variable((m, n_obstacles), nonneg=True, name="obstacle_slack")
                penalty += soft * cp.sum(slack)
            constraints.append(sum(cp.multiply(normal, self.x[1:, i:i + 1] @ ones)
                                   for normal, i in zip(self.normals, position, strict=True))
                               >= self.offset - slack)
        self.n_path = spec.n_path
        if self.n_path:
            # Σ_j G[r, j] x[k, j] + Σ_j H[r, j] u[k, j] <= b[k, r], k = 0..m-1 (G, H constant)
            self.path_b = cp.Parameter((m, self.n_path), name="path_b")
            path_slack: Any = 0.0
            if soft is not None:
                path_slack = cp.Variable((m, self.n_path), nonneg=True, name="path_slack")
                penalty += soft * cp.sum(path_slack)
            assert spec.path_G is not None and spec.path_H is not None  # n_path > 0
            constraints.append(self.x[:-1] @ spec.path_G.T + self.u @ spec.path_H.T
                               <= self.path_b + path_slack)
        terminal_slack: Any = 0.0
        if soft is not None:
            terminal_slack = cp.Variable(nonneg=True, name="terminal_slack")
            penalty += soft * terminal_slack
        self.terminal = cvxpy_form(terminal, self.x[m], terminal_slack)
        constraints += self.terminal.constraints
        self.n_terminal_rows = spec.n_terminal_rows
        if self.n_terminal_rows:  # A_x x_m + A_h h >= b (the handover set), per solve
            k = self.n_terminal_rows
            self.terminal_A_x = cp.Parameter((k, n), name="terminal_A_x")
            self.terminal_A_h = cp.Parameter((k, 2), name="terminal_A_h")
            self.terminal_b = cp.Parameter(k, name="terminal_b")
            row_slack: Any = 0.0
            if soft is not None:
                row_slack = cp.Variable(k, nonneg=True, name="terminal_row_slack")
                penalty += soft * cp.sum(row_slack)
            constraints.append(self.terminal_A_x @ self.x[m]
                               + self.terminal_A_h @ self.terminal.witness_variable
                               >= self.terminal_b - row_slack)
            # the hover point's trust region, ‖h - h̄‖∞ <= τ
            self.witness_low = cp.Parameter(2, name="witness_low")
            self.witness_high = cp.Parameter(2, name="witness_high")
            constraints += [self.terminal.witness_variable >= self.witness_low,
                            self.terminal.witness_variable <= self.witness_high]
        terminal_cost = 0.0
        self.n_terminal_cost_rows = spec.n_terminal_cost_rows
        if self.n_terminal_cost_rows:  # ‖C_x z_m + C_h h + c‖² (the task's cost-to-go)
            k = self.n_terminal_cost_rows
            self.terminal_C_x = cp.Parameter((k, n), name="terminal_C_x")
            self.terminal_C_h = cp.Parameter((k, 2), name="terminal_C_h")
            self.terminal_c = cp.Parameter(k, name="terminal_c")
            terminal_cost = cp.sum_squares(self.terminal_C_x @ self.z[m]
                                           + self.terminal_C_h @ self.terminal.witness_variable
                                           + self.terminal_c)
        self.problem = cp.Problem(cp.Minimize(cost_expression(cost, self.z, self.u, goal)
                                              + self.terminal.cost + terminal_cost + penalty),
                                  constraints)

    def is_dpp(self) -> bool:
        """Whether re-solving with new Parameter values avoids recompilation."""
        return self.problem.is_dpp()

    def set(self, data: SubproblemData) -> None:
        """Load one SCP iteration's data into the Parameters."""
        self.terminal.load(data.witness, data.inflation, data.terminal_margin)
        m, n, p = self.m, self.n, self.p
        self.z0.value, self.x0.value = data.z0, data.x0
        for lin, (pa, pb, pc) in ((data.lin_z, (self.A_z, self.B_z, self.c_z)),
                                  (data.lin_x, (self.A_x, self.B_x, self.c_x))):
            pa.value = lin.A.reshape(m, n * n)
            pb.value = lin.B.reshape(m, n * p)
            pc.value = lin.c
        if self.n_obstacles:
            assert data.normals is not None
            for c, normal in enumerate(self.normals):
                normal.value = data.normals[..., c]
            self.offset.value = data.offsets
        if self.n_path:
            self.path_b.value = data.path_b
        if self.n_terminal_rows:
            assert data.terminal_rows is not None
            (self.terminal_A_x.value, self.terminal_A_h.value,
             self.terminal_b.value) = data.terminal_rows
            trust = min(data.witness_trust, 1e6)
            self.witness_low.value = np.asarray(data.witness, dtype=float) - trust
            self.witness_high.value = np.asarray(data.witness, dtype=float) + trust
        if self.n_terminal_cost_rows:
            assert data.terminal_cost is not None
            (self.terminal_C_x.value, self.terminal_C_h.value,
             self.terminal_c.value) = data.terminal_cost
        self.u_ref.value = data.u_ref
        self.trust.value = data.trust

    def reset(self) -> None:
        """Nothing to forget: CVXPY's compiled problem holds no solver state between solves."""

    def solve(self) -> SolverStatus:
        """Solve and return CVXPY's status (never raises on solver failure)."""
        try:
            self.problem.solve(solver=self.solver, **self.solver_options)
        except cp.error.SolverError:
            return SolverStatus.SOLVER_ERROR
        return SolverStatus.parse(self.problem.status)

    @property
    def solve_time(self) -> float:
        """Seconds inside the solver in the last solve, as CVXPY reports them."""
        stats = self.problem.solver_stats
        return (stats.solve_time or 0.0) if stats is not None else 0.0

    def solution(self) -> Solution:
        """The last solution: inputs (m, p), objective value and the terminal witness."""
        return Solution(u=np.array(self.u.value), objective=float(self.problem.value),
                        witness=self.terminal.witness())


def _spread(n: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Constant matrices E (q, n q) and S (n q, n) with E[j, i q + j] = 1 and S[i q + j, i] = 1."""
    spread = np.zeros((q, n * q))
    total = np.zeros((n * q, n))
    for i in range(n):
        for j in range(q):
            spread[j, i * q + j] = 1.0
            total[i * q + j, i] = 1.0
    return spread, total
