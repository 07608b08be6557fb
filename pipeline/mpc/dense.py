"""The convex restriction as a dense QP over the inputs, solved by DAQP (``mpc.backend=daqp``).

For a quadratic cost the subproblem is a QP once the dynamics are condensed
(:mod:`pipeline.mpc.condense`: every predicted state is affine in the stacked inputs) and the
terminal set's second-order cone is handled exactly. The decision vector is
``y = (u_0, ..., u_{m-1}, witness)``; the input box and the trust region become simple
bounds, the tangent half-spaces of the eroded obstacles linear rows, and DAQP (a dual
active-set solver for small dense QPs) solves it in a fraction of the sparse interior-point
time.

**The terminal cone, exactly.** ``‖M y + v‖ <= ρ`` (the LQR ellipsoid around the hover point,
or the terminal ball) is the only non-linear constraint. It is moved into the objective with
a multiplier μ >= 0: ``y(μ)`` minimises ``½ yᵀHy + fᵀy + μ (‖M y + v‖² - ρ²)`` over the
linear constraints, one DAQP solve per μ. The dual function is concave with derivative
``‖M y(μ) + v‖² - ρ²``, so that norm falls as μ grows, and the optimum is ``y(0)`` if it
satisfies the cone, otherwise ``y(μ*)`` with ``‖M y(μ*) + v‖ = ρ`` (the KKT conditions of
the QCQP, Slater holding). μ* is found by bracketing and the Illinois variant of regula
falsi on ``1/ρ - 1/‖M y(μ) + v‖`` (nearly linear in μ, as in trust-region methods); the
returned point is always on the feasible side, ``ρ (1 - tol) <= ‖M y + v‖ <= ρ``, i.e. the
exact optimum for a radius at most ``tol`` smaller. No bracket within ``max_multiplier``
is recorded as ``infeasible_inaccurate`` unless ``min ‖M y + v‖`` over the linear constraints
(one more QP) exceeds ρ, which proves the subproblem ``infeasible``; too many rounds are
``user_limit``. As everywhere,
the plan is applied only after the MPC verifies its nonlinear rollout on the true sets.

Only the hard problem is laid out here; phase 1 (the penalised problem that finds a first
plan) stays on Clarabel (:mod:`pipeline.mpc.direct`). The tests hold both to the same
objective on recorded subproblems.
"""

from __future__ import annotations

import time

import daqp
import numpy as np

from pipeline.mpc.base import RestrictionSpec, Solution, SolverStatus, SubproblemData
from pipeline.mpc.condense import predictions
from pipeline.mpc.terminal_forms import dense_form

__all__ = ["STATUS", "DenseQPRestriction"]

#: DAQP's exit flags in CVXPY's words (DAQP's documentation, "exitflag").
STATUS = {
    1: SolverStatus.OPTIMAL,
    2: SolverStatus.OPTIMAL_INACCURATE,  # soft constraints violated: we use none
    -1: SolverStatus.INFEASIBLE,
    -3: SolverStatus.UNBOUNDED,
    -4: SolverStatus.USER_LIMIT,
}

#: Weight of the proximal term on a witness without a cone (the handover set's hover point).
_PROXIMAL = 1e-6
#: DAQP's infinity for one-sided rows.
_INF = 1e30


def _normalised(rows: np.ndarray, low: np.ndarray, high: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows scaled to unit norm, with their finite bounds (the same set).

    DAQP declared a feasible QP infeasible, after 0 iterations, when a row of norm 1e-5 (the
    cart-pole tip's height late in the handover continuation, which barely depends on the
    plan) was active at the reference; scaled to unit norm it solves."""
    norms = np.linalg.norm(rows, axis=1)
    scale = np.where(norms > 0.0, 1.0 / np.where(norms > 0.0, norms, 1.0), 1.0)
    return (np.ascontiguousarray(rows * scale[:, None]),
            np.where(low > -_INF, low * scale, low), np.where(high < _INF, high * scale, high))


def _reachable(rows: np.ndarray, low: np.ndarray, high: np.ndarray, lower: np.ndarray,
               upper: np.ndarray, slack: float = 1e-9) -> np.ndarray:
    """Which rows ``low <= a·y <= high`` some ``y`` in the box ``[lower, upper]`` can violate.

    The others hold on the whole box with ``slack`` to spare (over the box, ``a·y`` ranges
    over ``a·c ± |a|·h``, c the box's centre and h its half-widths), so dropping them leaves
    the feasible set, and the optimum, unchanged. DAQP's cost per iteration grows with the
    rows, and the handover set's continuation rows are almost all of that kind (the 3D
    quadrotor: 2178 of 2192 at the median subproblem). A row that leans on a coordinate
    with an infinite bound (magnitude ``_INF``) is kept."""
    bounded = (lower > -_INF) & (upper < _INF)
    centre = np.where(bounded, 0.5 * (lower + upper), 0.0)
    half = np.where(bounded, 0.5 * (upper - lower), 0.0)
    middle, reach = rows @ centre, np.abs(rows) @ half
    holds = ((low <= -_INF) | (middle - reach >= low + slack)) \
        & ((high >= _INF) | (middle + reach <= high - slack))
    if not bounded.all():
        holds &= ~(rows[:, ~bounded] != 0.0).any(axis=1)
    return ~holds


class DenseQPRestriction:
    """The hard convex subproblem of a quadratic-cost :class:`~pipeline.mpc.base.RestrictionSpec`,
    condensed and solved by DAQP (a :class:`~pipeline.mpc.base.Restriction` backend).

    Parameters
    ----------
    spec : RestrictionSpec
        Must have a quadratic cost and no phase-1 penalty (``soft is None``).
    tol : float
        An active terminal cone is met as ``ρ (1 - tol) <= ‖M y + v‖ <= ρ``.
    max_rounds : int
        QP solves of the multiplier search after bracketing (then ``user_limit``).
    first_multiplier, max_multiplier : float
        The first μ tried (unless the previous solve's is larger) and the largest.
    """

    def __init__(self, spec: RestrictionSpec, tol: float = 1e-9, max_rounds: int = 60,
                 first_multiplier: float = 1.0, max_multiplier: float = 1e12) -> None:
        if spec.cost.kind != "quadratic":
            raise ValueError(f"mpc.backend 'daqp' needs mpc.cost.kind 'quadratic', not "
                             f"{spec.cost.kind!r} (an L1 cost is not a QP; use 'direct')")
        if spec.soft is not None:
            raise ValueError("the dense QP backend lays out only the hard problem; phase 1 "
                             "runs on 'direct'")
        self.n, self.p, self.m = spec.n, spec.p, spec.m
        self.n_obstacles = spec.n_obstacles
        self.n_path = spec.n_path
        self.n_terminal_rows = spec.n_terminal_rows
        self._path = (spec.path_G, spec.path_H)
        self.position = list(spec.position)
        self.goal = np.asarray(spec.goal, dtype=float)
        cost = spec.cost
        q, q_f, r = (np.asarray(w, dtype=float) for w in (cost.q, cost.q_terminal, cost.r))
        #: state weights of x_0..x_m (x_0 is fixed: it only adds to the constant)
        self._weights = np.vstack([np.tile(q, (self.m, 1)), q_f[None]])
        self._input_hessian = 2.0 * np.tile(r, self.m)
        self.u_low, self.u_high = np.tile(spec.u_low, self.m), np.tile(spec.u_high, self.m)
        self.terminal = dense_form(spec.terminal, self.n, spec.position)
        self._witness_cost = (float(getattr(spec.terminal, "weight", 0.0)),
                              np.asarray(spec.terminal.center, dtype=float))
        self.size = self.m * self.p + self.terminal.n_witness
        self.tol, self.max_rounds = tol, max_rounds
        self.first_multiplier, self.max_multiplier = first_multiplier, max_multiplier
        #: the last solve's μ: the next subproblem's is usually close (reset per trajectory)
        self._multiplier = 0.0
        self._y: np.ndarray | None = None
        self._objective = float("nan")
        self.solve_time = 0.0

    # --- the QP of one subproblem ------------------------------------------------------------

    def set(self, data: SubproblemData) -> None:
        """Condense one subproblem's data into ``½ yᵀHy + fᵀy`` and linear rows."""
        lin_z, lin_x = data.lin_z, data.lin_x
        G_z, d_z = predictions(lin_z.A, lin_z.B, lin_z.c, data.z0)
        G_x, d_x = predictions(lin_x.A, lin_x.B, lin_x.c, data.x0)
        mp, size = self.m * self.p, self.size
        # cost: Σ_k (z_k - g)ᵀ W_k (z_k - g) + uᵀ R u with z_k = G_k u + d_k (k >= 1)
        root = np.sqrt(self._weights[1:])[:, :, None]
        weighted = (root * G_z[1:]).reshape(-1, mp)
        offset = (d_z - self.goal) * np.sqrt(self._weights)
        H = np.zeros((size, size))
        H[:mp, :mp] = 2.0 * weighted.T @ weighted
        H[np.arange(mp), np.arange(mp)] += self._input_hessian
        f = np.zeros(size)
        f[:mp] = 2.0 * weighted.T @ offset[1:].ravel()
        self._constant = float(np.sum(offset**2))
        # simple bounds: the input box intersected with the trust region
        u_ref = np.ravel(data.u_ref)
        lower = np.full(size, -_INF)
        upper = np.full(size, _INF)
        lower[:mp] = np.maximum(self.u_low, u_ref - data.trust)
        upper[:mp] = np.minimum(self.u_high, u_ref + data.trust)
        if np.isfinite(data.witness_trust):
            lower[mp:] = np.asarray(data.witness, dtype=float) - data.witness_trust
            upper[mp:] = np.asarray(data.witness, dtype=float) + data.witness_trust
        rows, row_low, row_high = [], [], []
        if self.n_obstacles:  # normal · x_{k+1}[position] >= offset
            normals, offsets = data.normals, data.offsets
            assert normals is not None and offsets is not None
            columns = self.position
            # (m, J, c) normals on the states x_{k+1}[columns] = G_x[k+1, columns] u + d_x
            block = np.einsum("kjc,kcv->kjv", normals, G_x[1:, columns]).reshape(-1, mp)
            shift = np.einsum("kjc,kc->kj", normals, d_x[1:, columns])
            rows.append(np.hstack([block, np.zeros((block.shape[0], size - mp))]))
            row_low.append(np.ravel(offsets - shift))
            row_high.append(np.full(block.shape[0], _INF))
        if self.n_path:  # G x_k + H u_k <= b_k, k = 0..m-1, with x_k = G_x[k] u + d_x[k]
            path_G, path_H = self._path
            assert path_G is not None and path_H is not None and data.path_b is not None
            block = np.einsum("rn,knj->krj", path_G, G_x[:-1])
            for k in range(self.m):
                block[k, :, k * self.p:(k + 1) * self.p] += path_H
            block = block.reshape(-1, mp)
            rows.append(np.hstack([block, np.zeros((block.shape[0], size - mp))]))
            row_low.append(np.full(block.shape[0], -_INF))
            row_high.append(np.ravel(data.path_b - d_x[:-1] @ path_G.T))
        if self.n_terminal_rows:  # A_x x_m + A_h h >= b, x_m = G_x[m] u + d_x[m], h = y[mp:]
            assert data.terminal_rows is not None
            A_x, A_h, terminal_low = data.terminal_rows
            rows.append(np.hstack([A_x @ G_x[self.m], A_h]))
            row_low.append(terminal_low - A_x @ d_x[self.m])
            row_high.append(np.full(A_x.shape[0], _INF))
        witness_rows, witness_low, witness_high = self.terminal.rows(
            data.witness, data.inflation)
        self._witness_rows = (np.ascontiguousarray(witness_rows), witness_low, witness_high)
        if witness_rows.shape[0]:
            rows.append(np.hstack([np.zeros((witness_rows.shape[0], mp)), witness_rows]))
            row_low.append(witness_low)
            row_high.append(witness_high)
        if self.terminal.n_witness and not np.isfinite(self.terminal.radius(0.0)):
            # a witness without a cone (the handover point): its cost w‖h - c‖² (without the
            # constant, as the other backends write it), or, without one, a small proximal
            # term about the reference that keeps the QP strictly convex (DAQP needs it)
            weight, centre = self._witness_cost
            if weight:
                H[mp:, mp:] += 2.0 * weight * np.eye(size - mp)
                f[mp:] -= 2.0 * weight * centre
            else:
                H[mp:, mp:] += 2.0 * _PROXIMAL * np.eye(size - mp)
                f[mp:] -= 2.0 * _PROXIMAL * np.asarray(data.witness, dtype=float)
        if data.terminal_cost is not None:  # ‖C_x z_m + C_h h + c‖², z_m = G_z[m] u + d_z[m]
            C_x, C_h, c = data.terminal_cost
            A = np.hstack([C_x @ G_z[self.m], C_h])
            b = c + C_x @ d_z[self.m]
            H += 2.0 * A.T @ A
            f += 2.0 * A.T @ b
            self._constant += float(b @ b)
        self._H, self._f = H, f
        self._bounds = (lower, upper)
        all_rows = _normalised(np.vstack(rows) if rows else np.zeros((0, size)),
                               np.concatenate(row_low) if rows else np.zeros(0),
                               np.concatenate(row_high) if rows else np.zeros(0))
        kept = _reachable(*all_rows, lower, upper)
        self._rows = (np.ascontiguousarray(all_rows[0][kept]), all_rows[1][kept],
                      all_rows[2][kept])
        self._cone = M, v = self.terminal.cone(G_x[self.m], d_x[self.m])
        self._MtM, self._Mtv = M.T @ M, M.T @ v
        self._radius = self.terminal.radius(data.terminal_margin)

    def _solve_qp(self, multiplier: float) -> tuple[np.ndarray, float, float, SolverStatus]:
        """``y(μ)``, its objective (without the multiplier term), ``‖M y + v‖`` and status."""
        (lower, upper), (rows, row_low, row_high) = self._bounds, self._rows
        M, v = self._cone
        H, f = self._H, self._f
        if multiplier:
            H = H + (2.0 * multiplier) * self._MtM
            f = f + (2.0 * multiplier) * self._Mtv
        y, _, flag, _ = daqp.solve(H, f, rows, np.concatenate([upper, row_high]),
                                   np.concatenate([lower, row_low]))
        y = np.asarray(y)
        status = STATUS.get(int(flag), SolverStatus.SOLVER_ERROR)
        objective = 0.5 * y @ self._H @ y + self._f @ y + self._constant
        return y, float(objective), float(np.linalg.norm(M @ y + v)), status

    def solve(self) -> SolverStatus:
        """Solve the subproblem, the terminal cone through its multiplier (module doc)."""
        start = time.perf_counter()
        status = self._search()
        self.solve_time = time.perf_counter() - start
        return status

    def _search(self) -> SolverStatus:
        radius, tol = self._radius, self.tol
        y, objective, norm, status = self._solve_qp(0.0)
        if status != SolverStatus.OPTIMAL:
            return status
        y, norm = self._closest_witness(y, norm)
        if norm <= radius:  # the cone is inactive at the optimum
            return self._keep(status, y, objective, 0.0)
        if radius <= 0.0:  # a point: no finite multiplier reaches it (ψ = 1/ρ - 1/‖·‖)
            return SolverStatus.INFEASIBLE_INACCURATE
        low, psi_low = 0.0, 1.0 / radius - 1.0 / norm  # > 0: the infeasible side
        high = self._multiplier if self._multiplier > 0 else self.first_multiplier
        while True:  # the feasible side: grow μ until the cone holds
            y, objective, norm, status = self._solve_qp(high)
            if status != SolverStatus.OPTIMAL:
                return status
            if norm <= radius:
                break
            low, psi_low = high, 1.0 / radius - 1.0 / norm
            high *= 10.0
            if high > 1e3 * self.first_multiplier and self._min_norm() > radius:
                return SolverStatus.INFEASIBLE  # certified: no y meets the cone
            if high > self.max_multiplier:
                return SolverStatus.INFEASIBLE_INACCURATE
        best, psi_high = (y, objective, high), 1.0 / radius - 1.0 / norm
        stale = 0  # which end regula falsi kept twice in a row (Illinois)
        for _ in range(self.max_rounds):
            if norm <= radius and norm >= radius * (1.0 - tol):
                return self._keep(SolverStatus.OPTIMAL, *best)
            if high - low <= 1e-12 * high:  # μ* pinned, the norm jumps across ρ there
                return self._keep(SolverStatus.OPTIMAL, *best)
            if low == 0.0 or high > 10.0 * low:  # far apart: shrink the bracket tenfold
                mu = high / 10.0 if low == 0.0 else float(np.sqrt(low * high))
            else:
                mu = high - psi_high * (high - low) / (psi_high - psi_low)
                mu = min(max(mu, low + 1e-6 * (high - low)), high - 1e-6 * (high - low))
            y, objective, norm, status = self._solve_qp(mu)
            if status != SolverStatus.OPTIMAL:
                return status
            psi = 1.0 / radius - 1.0 / norm
            if norm <= radius:
                high, psi_high, best = mu, psi, (y, objective, mu)
                psi_low, stale = (psi_low * 0.5 if stale == 1 else psi_low), 1
            else:
                low, psi_low = mu, psi
                psi_high, stale = (psi_high * 0.5 if stale == -1 else psi_high), -1
        return SolverStatus.USER_LIMIT

    def _min_norm(self) -> float:
        """``min ‖M y + v‖`` over the linear constraints (> ρ proves the subproblem infeasible)."""
        (lower, upper), (rows, row_low, row_high) = self._bounds, self._rows
        M, v = self._cone
        y, _, flag, _ = daqp.solve(2.0 * self._MtM, 2.0 * self._Mtv, rows,
                                   np.concatenate([upper, row_high]),
                                   np.concatenate([lower, row_low]))
        if STATUS.get(int(flag)) != SolverStatus.OPTIMAL:
            return 0.0  # no proof
        # DAQP meets the rows to its primal tolerance: count that against the proof
        return float(np.linalg.norm(M @ np.asarray(y) + v)) - 1e-6

    def _closest_witness(self, y: np.ndarray, norm: float) -> tuple[np.ndarray, float]:
        """At μ = 0 the witness has no cost and DAQP may return any feasible one: take the
        one closest to the cone's centre (same objective; the optimum if it meets the cone)."""
        n_witness = self.terminal.n_witness
        if not n_witness or not self._cone[0].shape[0]:  # no cone: any witness will do
            return y, norm
        mp = self.m * self.p
        M, v = self._cone
        M_w = M[:, mp:]
        rows, low, high = self._witness_rows
        w, _, flag, _ = daqp.solve(2.0 * M_w.T @ M_w, 2.0 * M_w.T @ (M[:, :mp] @ y[:mp] + v),
                                   rows, np.concatenate([np.full(n_witness, _INF), high]),
                                   np.concatenate([np.full(n_witness, -_INF), low]))
        if STATUS.get(int(flag)) != SolverStatus.OPTIMAL:
            return y, norm
        y = np.concatenate([y[:mp], w])
        return y, float(np.linalg.norm(M @ y + v))

    def _keep(self, status: SolverStatus, y: np.ndarray, objective: float,
              multiplier: float) -> SolverStatus:
        if status == SolverStatus.OPTIMAL:
            self._y, self._objective, self._multiplier = y, objective, multiplier
        return status

    def reset(self) -> None:
        """Forget the warm-start multiplier (start of a trajectory)."""
        self._multiplier = 0.0

    def solution(self) -> Solution:
        """The last optimal solution: inputs (m, p), objective and the terminal witness."""
        mp = self.m * self.p
        if self._y is None:
            raise RuntimeError("no solution: solve() has not succeeded yet")
        return Solution(u=self._y[:mp].reshape(self.m, self.p), objective=self._objective,
                        witness=self.terminal.witness(self._y[mp:]))

