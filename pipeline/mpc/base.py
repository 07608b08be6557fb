"""The MPC's seams: what a controller and a convex-restriction backend must provide.

A **controller** (:class:`Controller`) is reset at the start of a trajectory and asked for
one input per step; it answers with a :class:`StepResult`. A **restriction**
(:class:`Restriction`) is one convex subproblem of the set-erosion MPC for a fixed horizon,
built once from a :class:`RestrictionSpec` and re-solved with new data
(:class:`SubproblemData`) every iteration; :mod:`pipeline.mpc.cvxpy_restriction` (the DPP
reference) and :mod:`pipeline.mpc.direct` (Clarabel, laid out by hand) implement it.

Statuses are :class:`enum.StrEnum` members, so they compare equal to, and are stored in the
tables as, their plain string values.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from pipeline.mpc.settings import CostSpec
from pipeline.terminal import TerminalSet

__all__ = ["Controller", "Linearisation", "Restriction", "RestrictionSpec", "Solution",
           "SolverStatus", "StepResult", "StepStatus", "SubproblemData"]


class StepStatus(enum.StrEnum):
    """What a controller step did."""

    #: A verified plan from this step's optimisation.
    SOLVED = "solved"
    #: The previous verified plan, shifted by one step, plus the terminal input (Thm 1a).
    FALLBACK = "fallback"
    #: Nothing verified yet: the terminal input alone, with no guarantee.
    NO_PLAN = "no_plan"
    #: The comparison controller u = 0 (no optimisation at all).
    STABILISER = "stabiliser"


class SolverStatus(enum.StrEnum):
    """A convex solve's outcome, in CVXPY's words (both backends record the same strings)."""

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    INFEASIBLE = "infeasible"
    INFEASIBLE_INACCURATE = "infeasible_inaccurate"
    UNBOUNDED = "unbounded"
    UNBOUNDED_INACCURATE = "unbounded_inaccurate"
    USER_LIMIT = "user_limit"
    SOLVER_ERROR = "solver_error"
    #: No solve was attempted in this step.
    NOT_RUN = "not_run"
    #: The controller has no solver (the stabiliser alone).
    NONE = "none"

    @classmethod
    def parse(cls, value: str) -> SolverStatus:
        """The member for a solver's status string; an unknown one is a solver error."""
        try:
            return cls(value)
        except ValueError:
            return cls.SOLVER_ERROR


@dataclass(frozen=True)
class StepResult:
    """One controller step.

    Attributes
    ----------
    u : (p,) array
        Input applied to both X and x.
    status : StepStatus
    solver_status : SolverStatus
        The last convex solve of this step.
    iterations : int
        Convex subproblems solved.
    solve_time : float
        Seconds spent inside the solver (sum over subproblems).
    wall_time : float
        Seconds for the whole step.
    horizon : int
        Horizon used (shrinks near T).
    plan_u, plan_x, plan_z : arrays
        The applied plan's inputs (m, p), nominal rollout (m+1, n) and prediction from X_t.
    plan_clearance : float
        Worst clearance of the plan's true nominal rollout to the inflated obstacles.
    objective : float
        The plan's cost (NaN for a fallback).
    witness : array or None
        The terminal set's witness of the plan (hover point), if the set has one.
    """

    u: np.ndarray
    status: StepStatus
    solver_status: SolverStatus
    iterations: int
    solve_time: float
    wall_time: float
    horizon: int
    plan_u: np.ndarray
    plan_x: np.ndarray
    plan_z: np.ndarray
    plan_clearance: float
    objective: float
    witness: np.ndarray | None = None

    @property
    def fallback(self) -> bool:
        """True if this step did not apply a freshly solved plan."""
        return self.status != StepStatus.SOLVED


@runtime_checkable
class Controller(Protocol):
    """A feedback law for the paired closed loop (:func:`pipeline.sim.rollout.closed_loop`)."""

    def reset(self) -> None:
        """Forget everything from the previous trajectory."""

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """The input at time t from the measured state X_t and the nominal state x_t."""


@dataclass(frozen=True)
class RestrictionSpec:
    """Everything that fixes the structure of one convex subproblem.

    Attributes
    ----------
    n, p : int
        State and input dimensions.
    m : int
        Horizon (number of inputs).
    n_obstacles : int
    position : tuple of ints
        The states an obstacle row reads: the planar position, or the states a declared
        body depends on (:mod:`pipeline.mpc.body`).
    u_low, u_high : (p,) arrays
        Input box.
    goal : (n,) array
    terminal : TerminalSet
        The terminal set ``x̃_m ∈ X_f``.
    cost : CostSpec
    soft : float or None
        If given, the obstacle, path and terminal constraints get non-negative slacks
        penalised with this weight: a phase-1 problem that is always feasible, used only to
        find a first feasible plan (the applied plans always come from the hard problem).
    path_G, path_H : (R, n) and (R, p) arrays, or None
        Rows of the path constraints ``G x̃_k + H u_k <= b_k``, k = 0..m-1, on the nominal
        prediction (their right-hand sides, tightened by the tube, come with each solve).
    """

    n: int
    p: int
    m: int
    n_obstacles: int
    position: tuple[int, ...]
    u_low: np.ndarray
    u_high: np.ndarray
    goal: np.ndarray
    terminal: TerminalSet
    cost: CostSpec
    soft: float | None = None
    path_G: np.ndarray | None = None
    path_H: np.ndarray | None = None
    #: Rows ``A_x x̃_m + A_h h >= b`` a terminal set gives per solve (the handover set, h its
    #: witness), 0: none.
    n_terminal_rows: int = 0
    #: Residuals ``C_x z_m + C_h h + c`` whose squares a terminal set adds to the cost per
    #: solve (the handover set's task cost-to-go), 0: none.
    n_terminal_cost_rows: int = 0

    @property
    def n_path(self) -> int:
        """Path-constraint rows per step (0 without them)."""
        return 0 if self.path_G is None else int(self.path_G.shape[0])


@dataclass(frozen=True)
class Linearisation:
    """Affine dynamics ``x_{k+1} ≈ A_k x_k + B_k u_k + c_k`` along one prediction."""

    #: (m, n, n)
    A: np.ndarray
    #: (m, n, p)
    B: np.ndarray
    #: (m, n)
    c: np.ndarray


@dataclass(frozen=True)
class SubproblemData:
    """The numbers of one subproblem solve (the structure is the :class:`RestrictionSpec`).

    Attributes
    ----------
    z0, x0 : (n,) arrays
        The measured state X_t and the nominal state x_t.
    lin_z, lin_x : Linearisation
        Both predictions' dynamics, linearised about the current guess.
    normals, offsets : (m, J, c) and (m, J) arrays, or None without obstacles
        ``normals[k, j]·x_{k+1}[position] >= offsets[k, j]`` (c = len(position))
        Tangent half-spaces ``normal · p_{k+1} >= offset`` of the eroded obstacles.
    u_ref : (m, p) array
        Centre of the trust region ``‖u - u_ref‖∞ <= trust``.
    trust : float
    witness : array or None
        The terminal set's reference witness (hover point), if it has one.
    inflation : float
        The erosion the terminal set must respect (the tube's largest reach).
    terminal_margin : float
        How far the terminal set is backed off inside this subproblem
        (:mod:`pipeline.mpc.terminal_forms`); 0: the true set.
    path_b : (m, R) array or None
        Right-hand sides of the path constraints at each step (tightened by the tube).
    terminal_rows : ((K, n), (K, 2), (K,)) arrays or None
        ``A_x x̃_m + A_h h >= b``: the handover set linearised (:mod:`pipeline.mpc.handover`).
    witness_trust : float
        Trust region of the witness, ``‖h - witness‖∞ <= witness_trust`` (inf: none; the
        handover set's hover point, whose rows are linearised in it).
    terminal_cost : ((K, n), (K, 2), (K,)) arrays or None
        ``‖C_x z_m + C_h h + c‖²`` added to the objective: the task's cost-to-go after the
        plan, on the cost prediction z (:meth:`pipeline.mpc.handover.Handover.cost_rows`).
    """

    z0: np.ndarray
    x0: np.ndarray
    lin_z: Linearisation
    lin_x: Linearisation
    normals: np.ndarray | None
    offsets: np.ndarray | None
    u_ref: np.ndarray
    trust: float
    witness: np.ndarray | None = None
    inflation: float = 0.0
    terminal_margin: float = 0.0
    path_b: np.ndarray | None = None
    terminal_rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    terminal_cost: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    witness_trust: float = np.inf


@dataclass(frozen=True)
class Solution:
    """A subproblem's solution."""

    #: (m, p) inputs
    u: np.ndarray
    #: The objective value.
    objective: float
    #: The terminal set's witness (hover point), or None.
    witness: np.ndarray | None


@runtime_checkable
class Restriction(Protocol):
    """A convex-restriction backend: one subproblem structure, solved again and again."""

    @property
    def solve_time(self) -> float:
        """Seconds inside the solver in the last solve."""

    def set(self, data: SubproblemData) -> None:
        """Load one solve's numbers."""

    def solve(self) -> SolverStatus:
        """Solve with the loaded numbers (never raises on solver failure)."""

    def solution(self) -> Solution:
        """The last solution (valid after an ``OPTIMAL`` solve)."""

    def reset(self) -> None:
        """Forget solver state (start of a trajectory)."""
