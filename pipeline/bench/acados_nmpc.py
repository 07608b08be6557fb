"""acados's SQP-RTI as an NMPC user runs it: plans applied unverified (bench only).

The problem is :class:`pipeline.mpc.acados.AcadosProblem` (the eroded problem, posed
directly with its nonconvex obstacle rows), solved once per step from acados's own previous
plan shifted by one step, and applied whatever it is, as a control engineer would. Each plan
is also checked with our verification on the true nonlinear nominal rollout, and the count of
those that pass is recorded (``verified_steps``), without acting on it (nor timing it).
``mpc.backend=acados`` (:class:`pipeline.mpc.acados.AcadosRTI`) is the same solver made
safe: it applies only the plans that pass.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.mpc import MPCSettings, StepResult, StepStatus
from pipeline.mpc.acados import AcadosProblem
from pipeline.mpc.base import SolverStatus
from pipeline.scenarios import Scenario
from pipeline.systems import System

__all__ = ["AcadosNMPC"]


class AcadosNMPC:
    """SQP-RTI NMPC of a scenario with the controller interface (``reset``, ``step``).

    Parameters
    ----------
    system, scenario, radii, settings
        As for :class:`~pipeline.mpc.SetErosionMPC` (radii: the tube's, discs).
    verifier : SetErosionMPC
        Our controller of the same problem, whose ``verified`` checks each plan.
    """

    def __init__(self, system: System, scenario: Scenario, radii: np.ndarray,
                 settings: MPCSettings, verifier) -> None:
        self.system, self.settings, self.verifier = system, settings, verifier
        self.problem = AcadosProblem(system, scenario, radii, settings)
        self.T = self.problem.T
        self.verified_steps = 0
        self._plan: np.ndarray | None = None
        self._witness: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous plan."""
        self._plan, self._witness = None, None

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """One SQP-RTI iteration from the previous plan shifted (at first: u = 0)."""
        start = time.perf_counter()
        m = min(self.problem.N, self.T - t)
        if self._plan is None:
            guess = np.zeros((m, self.system.p))
        else:
            guess = np.vstack([self._plan[1:], np.zeros((1, self.system.p))])[:m]
        plan = self.problem.solve(X_t, x_t, t, guess, self._witness)
        u = np.clip(plan.u, self.system.u_low, self.system.u_high)
        self._plan, self._witness = u, plan.witness
        nominal = self.system.rollout(x_t, u)[:, 0]
        # our check of the plan is not part of the NMPC: kept out of its time
        checking = time.perf_counter()
        check = self.verifier.verified(nominal, t, plan.witness, u)
        self.verified_steps += bool(check.ok)
        start += time.perf_counter() - checking
        # a QP stopped at its cap is not a solve (acados's SQP-RTI returns 0 for it)
        solved = plan.status == SolverStatus.OPTIMAL
        return StepResult(
            u=u[0].copy(), status=StepStatus.SOLVED if solved else StepStatus.FALLBACK,
            solver_status=plan.status, iterations=plan.qp_iterations,
            solve_time=plan.solve_time,
            wall_time=time.perf_counter() - start, horizon=m, plan_u=u,
            plan_x=nominal, plan_z=plan.measured, plan_clearance=float(check.clearance),
            objective=plan.cost, witness=plan.witness)
