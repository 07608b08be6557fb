"""The comparison controller: u = 0, the system's own stabiliser alone (no erosion)."""

from __future__ import annotations

import numpy as np

from pipeline.mpc.base import SolverStatus, StepResult, StepStatus
from pipeline.systems import System

__all__ = ["StabiliserOnly"]


class StabiliserOnly:
    """u = 0 at every step (every system's stabiliser is inside f).

    A :class:`~pipeline.mpc.base.Controller`, so the same closed loop, tables and Monte Carlo
    apply; its steps are reported with status :attr:`StepStatus.STABILISER`.
    """

    def __init__(self, system: System) -> None:
        self.system = system

    def reset(self) -> None:
        """Nothing to forget."""

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """Return u = 0."""
        zero = np.zeros(self.system.p)
        return StepResult(u=zero, status=StepStatus.STABILISER, solver_status=SolverStatus.NONE,
                          iterations=0, solve_time=0.0, wall_time=0.0, horizon=0,
                          plan_u=np.zeros((0, self.system.p)), plan_x=np.asarray(x_t)[None],
                          plan_z=np.asarray(X_t)[None], plan_clearance=float("nan"),
                          objective=float("nan"))
