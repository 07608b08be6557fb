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

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from pipeline.terminal import TerminalSet

__all__ = ["ConvexRestriction", "CostSpec"]


@dataclass(frozen=True)
class CostSpec:
    """Stage cost ``L(z, u)`` and terminal cost ``Φ(z)`` of the prediction from X_t.

    ``l1`` (the paper's unicycle cost): ``L = a‖z - g‖₁ + b‖u‖₁``, ``Φ = a‖z - g‖₂``.
    ``quadratic``: ``L = (z-g)ᵀQ(z-g) + uᵀRu``, ``Φ = (z-g)ᵀQ_f(z-g)``, diagonal weights.
    """

    kind: str
    a: float = 1.0
    b: float = 0.1
    q: tuple[float, ...] = ()
    r: tuple[float, ...] = ()
    q_terminal: tuple[float, ...] = ()

    def stage(self, z: np.ndarray, u: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Stage cost evaluated on arrays (for the record), batched over leading axes."""
        dz = np.asarray(z) - goal
        if self.kind == "l1":
            return self.a * np.abs(dz).sum(-1) + self.b * np.abs(u).sum(-1)
        return (dz**2 * np.asarray(self.q)).sum(-1) + (np.asarray(u) ** 2 * np.asarray(
            self.r)).sum(-1)

    def terminal(self, z: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Terminal cost on arrays."""
        dz = np.asarray(z) - goal
        if self.kind == "l1":
            return self.a * np.linalg.norm(dz, axis=-1)
        return (dz**2 * np.asarray(self.q_terminal)).sum(-1)

    def expression(self, z: cp.Expression, u: cp.Expression, goal: np.ndarray) -> cp.Expression:
        """The same cost as a CVXPY expression over the whole horizon."""
        m = u.shape[0]
        dz = z - np.broadcast_to(goal, (m + 1, goal.size))
        if self.kind == "l1":
            return (self.a * cp.sum(cp.abs(dz[:m])) + self.b * cp.sum(cp.abs(u))
                    + self.a * cp.norm(dz[m], 2))
        return (cp.sum(cp.multiply(np.broadcast_to(self.q, (m, goal.size)), cp.square(dz[:m])))
                + cp.sum(cp.multiply(np.broadcast_to(self.r, u.shape), cp.square(u)))
                + cp.sum(cp.multiply(np.asarray(self.q_terminal), cp.square(dz[m]))))


class ConvexRestriction:
    """The convex subproblem for horizon ``m`` with ``J`` obstacles.

    Parameters
    ----------
    n, p : int
        State and input dimensions.
    m : int
        Horizon (number of inputs).
    n_obstacles : int
    position : tuple of two ints
        Indices of the planar position in the state.
    u_low, u_high : (p,) arrays
        Input box.
    goal : (n,) array
    terminal : TerminalSet
        The terminal set ``x̃_m ∈ X_f`` (it adds its own variables and Parameters).
    cost : CostSpec
    soft : float, optional
        If given, the obstacle and terminal constraints get non-negative slacks penalised with
        this weight: a phase-1 problem that is always feasible, used only to find a first
        feasible plan (the applied plans always come from the hard problem).
    """

    def __init__(self, n: int, p: int, m: int, n_obstacles: int, position: tuple[int, int],
                 u_low: np.ndarray, u_high: np.ndarray, goal: np.ndarray,
                 terminal: TerminalSet, cost: CostSpec, soft: float | None = None) -> None:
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
            self.normal_x = cp.Parameter((m, n_obstacles), name="normal_x")
            self.normal_y = cp.Parameter((m, n_obstacles), name="normal_y")
            self.offset = cp.Parameter((m, n_obstacles), name="offset")
            ones = np.ones((1, n_obstacles))
            i, j = position
            px = self.x[1:, i:i + 1] @ ones
            py = self.x[1:, j:j + 1] @ ones
            slack = 0.0
            if soft is not None:
                slack = cp.Variable((m, n_obstacles), nonneg=True, name="obstacle_slack")
                penalty += soft * cp.sum(slack)
            constraints.append(cp.multiply(self.normal_x, px) + cp.multiply(self.normal_y, py)
                               >= self.offset - slack)
        terminal_slack = 0.0
        if soft is not None:
            terminal_slack = cp.Variable(nonneg=True, name="terminal_slack")
            penalty += soft * terminal_slack
        self.terminal = terminal.formulate(self.x[m], terminal_slack)
        constraints += self.terminal.constraints
        self.problem = cp.Problem(cp.Minimize(cost.expression(self.z, self.u, goal) + penalty),
                                  constraints)

    def is_dpp(self) -> bool:
        """Whether re-solving with new Parameter values avoids recompilation."""
        return self.problem.is_dpp()

    def set(self, *, z0: np.ndarray, x0: np.ndarray, lin_z: tuple[np.ndarray, ...],
            lin_x: tuple[np.ndarray, ...], normals: np.ndarray | None,
            offsets: np.ndarray | None, u_ref: np.ndarray, trust: float,
            witness: np.ndarray | None = None, inflation: float = 0.0) -> None:
        """Load one SCP iteration's data.

        ``lin_*`` are ``(A, B, c)`` with shapes ``(m, n, n)``, ``(m, n, p)``, ``(m, n)``;
        ``normals`` is ``(m, J, 2)`` and ``offsets`` ``(m, J)``; ``witness`` is the terminal
        set's reference (hover point) and ``inflation`` the erosion X_f must respect.
        """
        self.terminal.load(witness, inflation)
        m, n, p = self.m, self.n, self.p
        self.z0.value, self.x0.value = z0, x0
        for (A, B, c), (pa, pb, pc) in ((lin_z, (self.A_z, self.B_z, self.c_z)),
                                        (lin_x, (self.A_x, self.B_x, self.c_x))):
            pa.value = A.reshape(m, n * n)
            pb.value = B.reshape(m, n * p)
            pc.value = c
        if self.n_obstacles:
            self.normal_x.value = normals[..., 0]
            self.normal_y.value = normals[..., 1]
            self.offset.value = offsets
        self.u_ref.value = u_ref
        self.trust.value = trust

    def reset(self) -> None:
        """Nothing to forget: CVXPY's compiled problem holds no solver state between solves."""

    def solve(self, solver: str, **options) -> str:
        """Solve and return CVXPY's status string (never raises on solver failure)."""
        try:
            self.problem.solve(solver=solver, **options)
        except cp.error.SolverError:
            return "solver_error"
        return self.problem.status

    @property
    def solve_time(self) -> float:
        """Seconds inside the solver in the last solve, as CVXPY reports them."""
        stats = self.problem.solver_stats
        return (stats.solve_time or 0.0) if stats is not None else 0.0

    def solution(self) -> tuple[np.ndarray, float, np.ndarray | None]:
        """The last solution: inputs (m, p), objective value and the terminal witness."""
        return np.array(self.u.value), float(self.problem.value), self.terminal.witness()


def _spread(n: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Constant matrices E (q, n q) and S (n q, n) with E[j, i q + j] = 1 and S[i q + j, i] = 1."""
    spread = np.zeros((q, n * q))
    total = np.zeros((n * q, n))
    for i in range(n):
        for j in range(q):
            spread[j, i * q + j] = 1.0
            total[i * q + j, i] = 1.0
    return spread, total
