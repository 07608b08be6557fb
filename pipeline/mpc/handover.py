"""The handover terminal set of a finite task: where the stabiliser can finish it safely.

``X_f,s(h)`` (:class:`~pipeline.terminal.HandoverTerminal`) holds the states from which the
stabiliser about the hover point ĥ (input ``u_f = K (ĥ - goal)``) keeps the nominal in the
eroded safe set at every time until T: clear of every obstacle inflated by its ``r_t``,
inside the path constraints tightened by the tube, with ``u_f`` in U. It is invariant under
``u_f`` by construction (the continuation of ``f(x, u_f)`` is the continuation of x, one step
on), so Thm 1a's fallback (the shifted plan plus ``u_f``) stays feasible, and it lies in the
eroded safe set (its first time is checked). Unlike an ellipsoid about ĥ it does not hold
the plan near hover 20 steps ahead: the plan need only end where the stabiliser can take
over, the hover point chosen by the MPC (the goal, once that is safe).

:class:`Handover` checks membership exactly (the whole continuation, every time) and gives
the convex subproblem linear rows ``A_x x_m + A_h h >= b``: the continuation of the
reference at ``samples`` times, moved by the stabiliser's linearisation at the goal. For a
system whose dynamics do not depend on the position (the quadrotor) the stabiliser about ĥ is
the one about the goal shifted by ĥ, so ``x_s ≈ Φ_s(x̄, h̄) + D_s (x - x̄) + (I - D_s) E (h - h̄)``
with ``D_s = A_cl^{s - t}``. Only a plan whose exact continuation passes is applied.

With ``task_cost`` the same linearisation gives the objective the rest of the finite task
(:meth:`Handover.cost_rows`): the continuation's quadratic stage cost until T and its
terminal cost there, so a 20-step plan on a 2000-step task chooses where the stabiliser
takes over by what the whole task costs, and the hover point may lie beyond the goal.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.erosion import Erosion
from pipeline.geometry import Obstacle, min_clearance
from pipeline.mpc.body import Body, PlanarBody
from pipeline.systems import PathConstraints, System
from pipeline.terminal import HandoverTerminal

__all__ = ["Handover"]

#: Continuation points whose lower-bound clearance is below this are measured exactly.
_NEAR = 0.05


class Handover:
    """Membership and linearised rows of ``X_f,s(h)`` for one system, tube and scenario.

    Parameters
    ----------
    terminal : HandoverTerminal
    system : System
    erosion : Erosion
        The tube (obstacles are inflated by its erosion at each time).
    obstacles : sequence of Obstacle
    path : PathConstraints or None
        With ``path_bounds`` (T + 1, R), the tightened rows every continuation state keeps.
    stage_weights, terminal_weights : (n,) arrays, optional
        The quadratic cost's diagonals Q and Q_f: the task's cost-to-go
        (``terminal.task_cost``, :meth:`cost_rows`) weighs the continuation with them;
        without them there is no cost (``n_cost_rows = 0``: a membership check).
    """

    def __init__(self, terminal: HandoverTerminal, system: System, erosion: Erosion,
                 obstacles: Sequence[Obstacle], body: Body | None = None,
                 path: PathConstraints | None = None,
                 path_bounds: np.ndarray | None = None,
                 stage_weights: np.ndarray | None = None,
                 terminal_weights: np.ndarray | None = None) -> None:
        self.terminal, self.system, self.erosion = terminal, system, erosion
        #: (Q, Q_f) of the task's cost-to-go; None: no cost (membership checks only)
        self.weights = None
        if terminal.task_cost and stage_weights is not None and terminal_weights is not None:
            self.weights = (np.asarray(stage_weights, dtype=float),
                            np.asarray(terminal_weights, dtype=float))
        self.obstacles = tuple(obstacles)
        #: the point kept clear along the continuation (two states, or a declared body)
        self.body = body if body is not None else PlanarBody(erosion)
        self.path, self.path_bounds = path, path_bounds
        self.T = erosion.radii.shape[0] - 1
        self.position = list(terminal.position)
        n = system.n
        A = system.jac_x(terminal.goal, np.zeros(system.p))
        powers = np.empty((self.T + 1, n, n))
        powers[0] = np.eye(n)
        for k in range(self.T):
            powers[k + 1] = A @ powers[k]
        self._powers = powers
        #: ∂x_s/∂h = (I - A_cl^k) E
        self._shift = (np.eye(n)[None] - powers) @ terminal.embed
        self._input_gain = terminal.gain @ terminal.embed  # u_f = K E h - K goal
        n_path = 0 if path is None else path.G.shape[0]
        #: Rows of the subproblem: per sampled time one per obstacle and path row, then
        #: the input box of u_f.
        self.n_rows = terminal.samples * (len(self.obstacles) + n_path) + 2 * system.p
        #: Residuals of the task's cost-to-go (one per sampled time and state; 0: no cost).
        self.n_cost_rows = terminal.samples * n if self.weights is not None else 0

    def continuation(self, state: np.ndarray, witness: np.ndarray, time: int) -> np.ndarray:
        """The nominal under ``u_f(h)`` from ``state`` at ``time`` to T, (T - time + 1, n)."""
        u_f = self.terminal.terminal_input(witness)
        steps = np.tile(u_f, (self.T - time, 1))
        return self.system.rollout(np.asarray(state, dtype=float)[None], steps)[:, 0]

    def violation(self, state: np.ndarray, witness: np.ndarray | None, time: int) -> float:
        """The worst violation along the exact continuation (<= 0: ``state ∈ X_f,time(h)``)."""
        if witness is None:
            return np.inf
        u_f = self.terminal.terminal_input(witness)
        worst = float(np.max(np.concatenate([u_f - self.terminal.u_high,
                                             self.terminal.u_low - u_f])))
        states = self.continuation(state, witness, time)
        if self.obstacles:
            worst = max(worst, -self._clearance(states, time))
        if self.path is not None and self.path_bounds is not None and time < self.T:
            # path rows hold at the times an input is applied, t < T
            rows = states[:-1] @ self.path.G.T + u_f @ self.path.H.T
            worst = max(worst, float(np.max(rows - self.path_bounds[time:self.T])))
        return worst

    def _clearance(self, states: np.ndarray, time: int) -> float:
        """Smallest clearance of the continuation to the eroded obstacles.

        The disc around each time's shadow (radius ``reach_t``) contains the shadow, so the
        clearance to the obstacles inflated by it is a lower bound; only the points within
        ``_NEAR`` of those are measured exactly. Whether the result is below a tolerance
        < ``_NEAR`` is decided exactly, as if every point were measured.
        """
        times = np.arange(time, self.T + 1)
        positions = self.body.points(states)
        lower = min_clearance(self.obstacles, positions, self.body.reach[times])
        near = lower < _NEAR
        if not np.any(near):
            return float(lower.min())
        exact = self.body.erosion.clearance(self.obstacles, positions[near], times[near])
        far = lower[~near]
        return float(min(exact.min(), far.min() if far.size else np.inf))

    def contains(self, state: np.ndarray, witness: np.ndarray | None, time: int,
                 tol: float = 1e-7) -> bool:
        """Whether ``state ∈ X_f,time(h)``, checked at every time of the exact continuation."""
        return self.violation(state, witness, time) <= tol

    def _sampled(self, reference: np.ndarray, witness: np.ndarray, time: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The sampled times, the reference's continuation there, ∂x_s/∂x and ∂x_s/∂h."""
        states = self.continuation(reference, witness, time)
        times = np.round(np.linspace(time, self.T, self.terminal.samples)).astype(int)
        return (times, states[times - time], self._powers[times - time],
                self._shift[times - time])

    def cost_rows(self, reference: np.ndarray, witness: np.ndarray, time: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The task's cost-to-go from ``time`` as ``‖C_x x + C_h h + c‖²`` (``n_cost_rows``).

        ``c · (Σ_s (x_s - g)ᵀ Q (x_s - g) + (x_T - g)ᵀ Q_f (x_T - g))`` over the continuation
        x_s of the plan's end x under the hover point h, the sum over the sampled times with
        trapezoid weights (they add up to the steps left), each x_s linearised about the
        reference as in :meth:`rows`: a cost, so the linearisation costs optimality only.
        """
        times, anchor, moved, shift = self._sampled(reference, witness, time)
        if self.weights is None:
            raise ValueError("the handover set's cost rows need its cost weights")
        q, q_f = self.weights
        spans = np.diff(times).astype(float)
        steps = np.concatenate([[0.0], spans]) / 2 + np.concatenate([spans, [0.0]]) / 2
        weights = self.terminal.task_cost * (steps[:, None] * q[None])
        weights[-1] += self.terminal.task_cost * q_f
        root = np.sqrt(weights)                                        # (K, n)
        C_x = (root[:, :, None] * moved).reshape(-1, self.system.n)
        C_h = (root[:, :, None] * shift).reshape(-1, 2)
        # x_s ≈ anchor + D (x - x̄) + S (h - h̄)
        offset = anchor - self.terminal.goal[None] - np.einsum("kij,j->ki", moved, reference) \
            - np.einsum("kic,c->ki", shift, np.asarray(witness, dtype=float))
        return C_x, C_h, (root * offset).ravel()

    def rows(self, reference: np.ndarray, witness: np.ndarray, time: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A_x x + A_h h >= b`` (``n_rows`` rows): X_f,time linearised about the reference
        state and hover point."""
        # anchor: Φ_s(x̄, h̄), (K, n)
        times, anchor, moved, shift = self._sampled(reference, witness, time)
        witness = np.asarray(witness, dtype=float)
        blocks = []  # (A_x, A_h, b) of each kind of row

        def linear(rows_x: np.ndarray, rows_h: np.ndarray, value: np.ndarray,
                   bound: np.ndarray) -> None:
            """Rows ``value(x, h) >= bound`` with ``value`` linearised: A_x x + A_h h >= b."""
            blocks.append((rows_x, rows_h, bound - value + rows_x @ reference + rows_h @ witness))

        if self.obstacles:
            normals, offsets = self.body.erosion.halfspaces(self.obstacles,
                                                            self.body.points(anchor), times)
            # n·p(x_s) >= o, p(x_s) linearised through ∂p/∂x at the anchor
            body = self.body.jacobian(anchor)                          # (K, 2, n)
            A_x = np.einsum("kji,kin,knm->kjm", normals, body, moved)
            A_h = np.einsum("kji,kin,knc->kjc", normals, body, shift)
            value = np.einsum("kji,ki->kj", normals, self.body.points(anchor))
            linear(A_x.reshape(-1, self.system.n), A_h.reshape(-1, 2), value.ravel(),
                   offsets.ravel())
        if self.path is not None and self.path_bounds is not None:
            bounds = self.path_bounds[np.minimum(times, self.T - 1)]   # (K, R)
            G, H = self.path.G, self.path.H
            # -(G x_s + H u_f) >= -bound
            A_x = -np.einsum("rn,knm->krm", G, moved)
            A_h = -(np.einsum("rn,knc->krc", G, shift) + (H @ self._input_gain)[None])
            value = -(anchor @ G.T + H @ self.terminal.terminal_input(witness))
            linear(A_x.reshape(-1, self.system.n), A_h.reshape(-1, 2), value.ravel(),
                   -bounds.ravel())
        # u_low <= K E h - K goal <= u_high (exact: linear in h)
        K_E, u_goal = self._input_gain, self.terminal.gain @ self.terminal.goal
        zeros = np.zeros((2 * self.system.p, self.system.n))
        blocks.append((zeros, np.vstack([K_E, -K_E]),
                       np.concatenate([self.terminal.u_low + u_goal,
                                       -(self.terminal.u_high + u_goal)])))
        return (np.vstack([b[0] for b in blocks]), np.vstack([b[1] for b in blocks]),
                np.concatenate([b[2] for b in blocks]))
