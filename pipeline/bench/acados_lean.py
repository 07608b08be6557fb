"""``acados-lean``: the scenario's task posed as an acados user would pose it (bench only).

The same task as :class:`pipeline.bench.acados_nmpc.AcadosNMPC` (the start, the goal, the
obstacles inflated by the same tube radius r_{t+k} at each stage, the same input box, the
path rows tightened the same way), written the way acados's own examples write an NMPC:

- **one prediction** from the current state (noise-free in the bench, so the measured and
  the nominal state are one), no twin and no terminal set: a terminal cost instead;
- **a quadratic cost** ``LINEAR_LS`` on ``(x - goal, u)``: the scenario's own q, r and
  q_terminal where its cost is quadratic; for an L1 cost ``a‖x - g‖₁ + b‖u‖₁`` the diagonal
  weights ``a`` and ``b`` and a terminal weight ``10 a`` (the usual heavier terminal
  penalty);
- **soft obstacle rows** ``‖p - c‖² >= (R + r)²`` with an L1 and an L2 slack penalty (acados's
  ``idxsh``, ``zl``/``Zl``), and soft path rows, so that the QP is always feasible;
- ``SQP_RTI`` with ``PARTIAL_CONDENSING_HPIPM`` and the Gauss-Newton Hessian, as in acados's
  ``examples/acados_python/getting_started`` NMPC; ``qp_tol`` (``mpc.acados_qp_tol``) so that
  HPIPM converges, which with acados's defaults it does not on these problems (the bench's
  QP table); acados's own previous iterate as the next initial guess (its default warm
  start), the first one the rollout of u = 0.

Each plan is applied whatever it is, as for ``acados``; our verification checks it on the
true nonlinear rollout (its last state as the hover point where the terminal set needs one)
and the count of plans that pass is recorded, without acting on it; the check's time is not
part of the step's.
"""

from __future__ import annotations

import os
import time

import numpy as np

from pipeline.erosion import Erosion, as_erosion
from pipeline.geometry import Circle
from pipeline.mpc import MPCSettings, StepResult, StepStatus
from pipeline.mpc.acados import compile_solver, prepare, symbolic_successor
from pipeline.mpc.base import SolverStatus
from pipeline.mpc.scp import tightened_path_constraints
from pipeline.scenarios import Scenario
from pipeline.systems import System
from pipeline.terminal import HoverTerminal

__all__ = ["LeanAcadosNMPC"]

#: acados's "no bound" on the soft rows' other side
_VOID = 1e9
#: slack penalties of the soft rows: L1 (exact penalty above the multipliers) and L2
L1_PENALTY, L2_PENALTY = 1e3, 1e2


class LeanAcadosNMPC:
    """SQP-RTI NMPC with the controller interface (``reset``, ``step``); module doc."""

    def __init__(self, system: System, scenario: Scenario, erosion: Erosion | np.ndarray,
                 settings: MPCSettings, verifier) -> None:
        erosion = as_erosion(erosion)
        if erosion.weight is not None:
            raise ValueError("acados-lean inflates the obstacles by discs (a Euclidean bound)")
        if not all(isinstance(o, Circle) for o in scenario.obstacles):
            raise ValueError("acados-lean supports circular obstacles only")
        self.system, self.scenario, self.settings = system, scenario, settings
        self.verifier = verifier
        self.radii = erosion.radii
        self.T = self.radii.size - 1
        self.N = min(settings.horizon, self.T)
        self.circles = [o for o in scenario.obstacles if isinstance(o, Circle)]
        self.path, self.path_bounds = tightened_path_constraints(system, erosion)
        #: (QP status, QP iterations) of every solve (the bench reads it)
        self.qp_log: list[tuple[int, int]] = []
        self.verified_steps = 0
        self._solver = self._build()
        self._started = False

    def _weights(self) -> tuple[np.ndarray, np.ndarray]:
        n, p, cost = self.system.n, self.system.p, self.settings.cost
        if cost.kind == "quadratic":
            stage = np.concatenate([np.asarray(cost.q, float), np.asarray(cost.r, float)])
            return np.diag(stage), np.diag(np.asarray(cost.q_terminal, float))
        stage = np.concatenate([np.full(n, cost.a), np.full(p, cost.b)])
        return np.diag(stage), np.diag(np.full(n, 10.0 * cost.a))

    def _build(self):
        prepare()
        import casadi as ca
        from acados_template import AcadosModel, AcadosOcp

        n, p = self.system.n, self.system.p
        f = symbolic_successor(self.system)
        x, u = ca.SX.sym("x", n), ca.SX.sym("u", p)
        model = AcadosModel()
        model.name = f"lean_{self.system.name}_{os.getpid()}_{id(self)}"
        model.x, model.u = x, u
        model.disc_dyn_expr = f(x, u)
        model.con_h_expr = ca.vertcat(*[ca.sumsqr(x[:2] - ca.DM(o.center))
                                        for o in self.circles])
        ocp = AcadosOcp()
        ocp.model = model
        ocp.dims.N = self.N
        ocp.solver_options.tf = float(self.N)
        ocp.cost.cost_type = ocp.cost.cost_type_e = "LINEAR_LS"
        ocp.cost.Vx = np.vstack([np.eye(n), np.zeros((p, n))])
        ocp.cost.Vu = np.vstack([np.zeros((n, p)), np.eye(p)])
        ocp.cost.Vx_e = np.eye(n)
        ocp.cost.W, ocp.cost.W_e = self._weights()
        goal = np.asarray(self.scenario.goal, dtype=float)
        ocp.cost.yref, ocp.cost.yref_e = np.concatenate([goal, np.zeros(p)]), goal
        ocp.constraints.x0 = np.asarray(self.scenario.start, dtype=float)
        ocp.constraints.lbu, ocp.constraints.ubu = self.system.u_low, self.system.u_high
        ocp.constraints.idxbu = np.arange(p)
        soft = []
        if self.circles:
            nh = len(self.circles)
            ocp.constraints.lh = np.zeros(nh)  # set per stage and time in step()
            ocp.constraints.uh = _VOID * np.ones(nh)
            ocp.constraints.idxsh = np.arange(nh)
            soft.append(nh)
        if self.path is not None:
            rows = self.path.G.shape[0]
            ocp.constraints.C, ocp.constraints.D = self.path.G, self.path.H
            ocp.constraints.lg = -_VOID * np.ones(rows)
            ocp.constraints.ug = _VOID * np.ones(rows)
            ocp.constraints.idxsg = np.arange(rows)
            soft.append(rows)
        slacks = sum(soft)
        if slacks:
            ocp.cost.zl = ocp.cost.zu = L1_PENALTY * np.ones(slacks)
            ocp.cost.Zl = ocp.cost.Zu = L2_PENALTY * np.ones(slacks)
        options = ocp.solver_options
        options.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        options.nlp_solver_type = "SQP_RTI"
        options.integrator_type = "DISCRETE"
        options.hessian_approx = "GAUSS_NEWTON"
        return compile_solver(ocp, self.settings, "acados_lean_")

    def reset(self) -> None:
        """Start the next closed loop from the rollout of u = 0."""
        self._started = False

    def _set_stages(self, t: int) -> None:
        solver = self._solver
        for k in range(1, self.N):
            r = self.radii[min(t + k, self.T)]
            if self.circles:
                solver.constraints_set(k, "lh", np.array([(o.radius + r) ** 2
                                                          for o in self.circles]))
            if self.path is not None and self.path_bounds is not None:
                bound = np.broadcast_to(self.path_bounds[min(t + k, self.T)],
                                        (self.path.G.shape[0],)).astype(float)
                solver.constraints_set(k, "ug", bound)
        if self.circles:  # stage 0 is the current state: its rows do not bind
            solver.constraints_set(0, "lh", -_VOID * np.ones(len(self.circles)))

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """One SQP-RTI iteration from acados's own previous iterate (at first: the rollout of
        u = 0). Timed as a lean controller runs: the current state, the stages' inflation,
        the solve and the first input; reading the whole plan and our check of it are not."""
        start = time.perf_counter()
        solver, p, N = self._solver, self.system.p, self.N
        if not self._started:
            u_guess = np.zeros((N, p))
            x_guess = self.system.rollout(x_t, u_guess)[:, 0]
            for k in range(N + 1):
                solver.set(k, "x", x_guess[k])
                if k < N:
                    solver.set(k, "u", u_guess[k])
            self._started = True
        solver.set(0, "lbx", x_t)
        solver.set(0, "ubx", x_t)
        self._set_stages(t)
        began = time.perf_counter()
        code = solver.solve()
        seconds = time.perf_counter() - began
        first = np.clip(solver.get(0, "u"), self.system.u_low, self.system.u_high)
        own = time.perf_counter() - start
        statistics = np.asarray(solver.get_stats("statistics"))
        qp_status, qp_iterations = int(statistics[1, -1]), int(statistics[2, -1])
        self.qp_log.append((qp_status, qp_iterations))
        m = min(N, self.T - t)
        plan = np.array([solver.get(k, "u") for k in range(m)]).reshape(m, p)
        u = np.clip(plan, self.system.u_low, self.system.u_high)
        nominal = self.system.rollout(x_t, u)[:, 0]
        terminal = self.scenario.terminal
        witness = (terminal.initial_witness(nominal[-1]) if isinstance(terminal, HoverTerminal)
                   else None)
        check = self.verifier.verified(nominal, t, witness, u)
        self.verified_steps += bool(check.ok)
        # a QP stopped at its cap is not a solve (SQP-RTI returns 0 for it)
        solved = code == 0 and qp_status == 0
        status = SolverStatus.OPTIMAL if solved else (
            SolverStatus.USER_LIMIT if code == 0 else SolverStatus.SOLVER_ERROR)
        return StepResult(
            u=first, status=StepStatus.SOLVED if solved else StepStatus.FALLBACK,
            solver_status=status, iterations=qp_iterations, solve_time=seconds,
            wall_time=own, horizon=m, plan_u=u, plan_x=nominal,
            plan_z=nominal, plan_clearance=float(check.clearance),
            objective=float(solver.get_cost()), witness=witness)
