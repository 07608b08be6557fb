"""The convex restriction of :mod:`pipeline.mpc.cvxpy_restriction`, laid out by hand for Clarabel.

The same program as the CVXPY reference
(:class:`~pipeline.mpc.cvxpy_restriction.ConvexRestriction`),
row for row where it matters: the input box and the trust region ``|u - u_ref| <= trust``
stay separate rows, and ``|·|`` becomes the epigraph pair ``±(·) <= s`` as CVXPY's
canonicalisation does, so the interior-point method sees the same constraints and, where an
L1 optimum is not unique, lands near the same point of the optimal face.

What makes it fast is what it leaves out: no expression trees, no parameter validation, no
re-stuffing of the problem data and no re-factorisation setup per solve. The program is
compiled once per horizon (:mod:`pipeline.mpc.conic`); each SCP iteration writes its
Jacobians and half-spaces into fixed positions of ``A.data`` and ``b`` and calls Clarabel's
data update. The tests check that both paths give the same inputs, statuses and objectives.
"""

from __future__ import annotations

import numpy as np

from pipeline.mpc.base import RestrictionSpec, Solution, SolverStatus, SubproblemData
from pipeline.mpc.conic import ClarabelSession, ConicTemplate
from pipeline.mpc.settings import CostSpec
from pipeline.mpc.terminal_forms import conic_form

__all__ = ["DirectRestriction"]


class DirectRestriction:
    """The convex subproblem of a :class:`~pipeline.mpc.base.RestrictionSpec`, solved by
    Clarabel directly (a :class:`~pipeline.mpc.base.Restriction` backend).

    Parameters
    ----------
    spec : RestrictionSpec
    solver_options : dict, optional
        Clarabel settings by name.
    """

    def __init__(self, spec: RestrictionSpec, solver_options: dict | None = None) -> None:
        n, p, m, n_obstacles = spec.n, spec.p, spec.m, spec.n_obstacles
        position, u_low, u_high, goal = spec.position, spec.u_low, spec.u_high, spec.goal
        terminal, cost, soft = spec.terminal, spec.cost, spec.soft
        self.n, self.p, self.m, self.n_obstacles = n, p, m, n_obstacles
        self.soft = soft  # phase-1 penalty, or None for the hard problem
        t = ConicTemplate()
        self._u = u = t.variable(m, p)
        z, x = t.variable(m + 1, n), t.variable(m + 1, n)
        goal = np.asarray(goal, dtype=float)
        # --- equalities: initial states and both linearised predictions
        self._rows_z0, self._rows_x0 = t.rows("zero", n), t.rows("zero", n)
        t.coefficients(self._rows_z0, z[0], 1.0)
        t.coefficients(self._rows_x0, x[0], 1.0)
        self._dynamics = []
        for state in (z, x):
            rows = t.rows("zero", m * n).reshape(m, n)
            t.coefficients(rows, state[1:], 1.0)
            jac_x = t.coefficients(rows[:, :, None], state[:-1, None, :])  # (m, n, n)
            jac_u = t.coefficients(rows[:, :, None], u[:, None, :])        # (m, n, p)
            self._dynamics.append((rows, jac_x, jac_u))
        # --- inequalities A x <= b: the input box intersected with the trust region around
        # u_ref, one pair of rows per input (the same set as both boxes, 2 m p rows fewer)
        self._u_low, self._u_high = np.tile(u_low, m), np.tile(u_high, m)
        self._trust_high, self._trust_low = t.rows("nonneg", m * p), t.rows("nonneg", m * p)
        t.coefficients(self._trust_high, u.ravel(), 1.0)
        t.coefficients(self._trust_low, u.ravel(), -1.0)
        # --- cost
        self._constant = self._cost(t, cost, z, u, goal)
        # --- obstacles: normal · x_{k+1}[position] >= offset - slack
        if n_obstacles:
            rows = t.rows("nonneg", m * n_obstacles).reshape(m, n_obstacles)
            self._obstacle_rows = rows
            self._normals = [t.coefficients(rows, x[1:, i:i + 1]) for i in position]
        # --- path constraints: G x_k + H u_k <= b_k, k = 0..m-1
        self.n_path = spec.n_path
        if self.n_path:
            rows = t.rows("nonneg", m * self.n_path).reshape(m, self.n_path)
            self._path_rows = rows
            assert spec.path_G is not None and spec.path_H is not None  # n_path > 0
            t.coefficients(rows[:, :, None], x[:-1, None, :], spec.path_G[None])
            t.coefficients(rows[:, :, None], u[:, None, :], spec.path_H[None])
        terminal_slack = None
        if soft is not None:
            blocks = [(n_obstacles, getattr(self, "_obstacle_rows", None)),
                      (self.n_path, getattr(self, "_path_rows", None))]
            for count, block in blocks:
                if not count or block is None:
                    continue
                slack = t.variable(m, count)
                t.coefficients(block, slack, -1.0)
                t.coefficients(t.rows("nonneg", slack.size), slack.ravel(), -1.0)
                t.linear_cost(slack, soft)
            terminal_slack = int(t.variable(1)[0])
            t.coefficients(t.rows("nonneg", 1), terminal_slack, -1.0)
            t.linear_cost(terminal_slack, soft)
        self.terminal = conic_form(terminal, t, x[m], terminal_slack)
        # --- terminal rows A_x x_m + A_h h >= b, as -(...) <= -b (the handover set, h its
        # witness)
        self.n_terminal_rows = spec.n_terminal_rows
        witness_columns = self.terminal.witness_columns
        if self.n_terminal_rows:
            assert witness_columns is not None  # terminal rows come with a witness
            rows = self._terminal_rows = t.rows("nonneg", self.n_terminal_rows)
            self._terminal_A_x = t.coefficients(rows[:, None], x[m][None, :])
            self._terminal_A_h = t.coefficients(rows[:, None], witness_columns[None, :])
            # the hover point's trust region ‖h - h̄‖∞ <= τ, as h <= h̄ + τ, -h <= τ - h̄
            h = witness_columns
            self._witness_high, self._witness_low = t.rows("nonneg", h.size), t.rows("nonneg",
                                                                                 h.size)
            t.coefficients(self._witness_high, h, 1.0)
            t.coefficients(self._witness_low, h, -1.0)
            if soft is not None:
                slack = t.variable(self.n_terminal_rows)
                t.coefficients(rows, slack, -1.0)
                t.coefficients(t.rows("nonneg", slack.size), slack, -1.0)
                t.linear_cost(slack, soft)
        # --- the terminal set's cost rows: residuals ρ = C_x z_m + C_h h + c, cost ‖ρ‖²
        self.n_terminal_cost_rows = k = spec.n_terminal_cost_rows
        if k:
            assert witness_columns is not None  # terminal cost rows come with a witness
            residual = t.variable(k)
            rows = self._terminal_cost_rows = t.rows("zero", k)
            t.coefficients(rows, residual, 1.0)
            self._terminal_C_x = t.coefficients(rows[:, None], z[m][None, :])
            self._terminal_C_h = t.coefficients(rows[:, None], witness_columns[None, :])
            t.quadratic_cost(residual, 1.0)
        self.program = t.compile()
        self.session = ClarabelSession(self.program, solver_options)

    @staticmethod
    def _cost(t: ConicTemplate, cost: CostSpec, z: np.ndarray, u: np.ndarray,
              goal: np.ndarray) -> float:
        """Add the stage and terminal costs; returns the constant part of the objective."""
        m, n = u.shape[0], z.shape[1]
        if cost.kind == "l1":
            w = cost.weights(n)
            for variable, centre, weight in ((z[:m], goal, cost.a * w), (u, 0.0, cost.b)):
                bound = t.variable(*variable.shape)  # s >= |variable - centre|
                centre = np.broadcast_to(centre, variable.shape)
                above, below = t.rows("nonneg", variable.size), t.rows("nonneg", variable.size)
                t.coefficients(above, variable.ravel(), 1.0)
                t.coefficients(above, bound.ravel(), -1.0)
                t.rhs(above, centre.ravel())
                t.coefficients(below, variable.ravel(), -1.0)
                t.coefficients(below, bound.ravel(), -1.0)
                t.rhs(below, -centre.ravel())
                t.linear_cost(bound, np.broadcast_to(weight, variable.shape))
            epigraph = int(t.variable(1)[0])  # (s, w ∘ (z_m - goal)) in the second-order cone
            rows = t.rows("soc", n + 1)
            t.coefficients(rows[0], epigraph, -1.0)
            t.coefficients(rows[1:], z[m], -w)
            t.rhs(rows[1:], -w * goal)
            t.linear_cost(epigraph, cost.a)
            return 0.0
        q, r, q_f = (np.asarray(w, dtype=float) for w in (cost.q, cost.r, cost.q_terminal))
        # (z - g)ᵀQ(z - g) = zᵀQz - 2 gᵀQ z + gᵀQg
        t.quadratic_cost(z[:m], q)
        t.quadratic_cost(u, r)
        t.quadratic_cost(z[m], q_f)
        t.linear_cost(z[:m], -2.0 * q * goal)
        t.linear_cost(z[m], -2.0 * q_f * goal)
        return float(m * (q * goal**2).sum() + (q_f * goal**2).sum())

    def set(self, data: SubproblemData) -> None:
        """Load one SCP iteration's data into fixed positions of ``A.data`` and ``b``."""
        prog, b = self.program, self.program.b
        b[self._rows_z0], b[self._rows_x0] = data.z0, data.x0
        for (rows, jac_x, jac_u), lin in zip(self._dynamics, (data.lin_z, data.lin_x),
                                             strict=True):
            prog.set(jac_x, -lin.A)
            prog.set(jac_u, -lin.B)
            b[rows.ravel()] = np.ravel(lin.c)
        u_ref = np.ravel(data.u_ref)
        b[self._trust_high] = np.minimum(self._u_high, u_ref + data.trust)
        b[self._trust_low] = -np.maximum(self._u_low, u_ref - data.trust)
        if self.n_obstacles:
            assert data.normals is not None and data.offsets is not None
            for column, normal in enumerate(self._normals):
                prog.set(normal, -data.normals[..., column])
            b[self._obstacle_rows.ravel()] = -np.ravel(data.offsets)
        if self.n_path:
            assert data.path_b is not None
            b[self._path_rows.ravel()] = np.ravel(data.path_b)
        if self.n_terminal_rows:
            assert data.terminal_rows is not None
            A_x, A_h, lower = data.terminal_rows
            prog.set(self._terminal_A_x, -A_x)
            prog.set(self._terminal_A_h, -A_h)
            b[self._terminal_rows] = -lower
            # a finite bound (Clarabel takes no inf in b): 1e6 m is no restriction at all
            trust = min(data.witness_trust, 1e6)
            b[self._witness_high] = np.asarray(data.witness) + trust
            b[self._witness_low] = trust - np.asarray(data.witness)
        if self.n_terminal_cost_rows:
            assert data.terminal_cost is not None
            C_x, C_h, c = data.terminal_cost
            prog.set(self._terminal_C_x, -C_x)
            prog.set(self._terminal_C_h, -C_h)
            b[self._terminal_cost_rows] = c
        self.terminal.load(prog, data.witness, data.inflation, data.terminal_margin)

    def reset(self) -> None:
        """Forget solver state (start of a trajectory; see :class:`ClarabelSession`)."""
        self.session.reset()

    def solve(self) -> SolverStatus:
        """Solve with the settings given at construction (never raises on solver failure)."""
        return self.session.solve()

    @property
    def solve_time(self) -> float:
        """Wall-clock seconds of the last solve (data update and Clarabel, retry included)."""
        return self.session.solve_time

    def solution(self) -> Solution:
        """The last solution: inputs (m, p), objective value and the terminal witness."""
        x = self.session.x
        return Solution(u=x[self._u], objective=self.session.objective + self._constant,
                        witness=self.terminal.witness(x))
