"""Set-erosion MPC: SCP over the convex restriction, hard constraints, verified plans.

At time t with measured X_t and nominal x_t (THEORY section 7), over a horizon that shrinks
so that t + m <= T:

1. roll the current input guess out from both states on the true dynamics;
2. linearise both predictions about those rollouts and take the tangent half-spaces of every
   obstacle eroded by the tube at ``t + k`` (inflated by ``r_{t+k}``, or by the shadow of an
   ellipsoidal tube: :mod:`pipeline.erosion`) at the nominal rollout's positions;
3. solve the convex restriction (trust region around the guess); repeat until the inputs
   move less than ``tol`` or ``max_iter`` is reached;
4. re-check the plan on the true nonlinear nominal rollout: every inflated obstacle and the
   terminal set. Only a verified plan is applied.

When no verified plan is found the controller falls back to the previous verified plan
shifted by one step plus the terminal input (the candidate of Thm 1a, which is feasible for
the nominal because x_{t+1} = f(x_t, u_t) exactly). Every status and fallback is recorded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pipeline.erosion import Erosion, as_erosion
from pipeline.mpc.direct import DirectRestriction
from pipeline.mpc.problem import ConvexRestriction, CostSpec
from pipeline.scenarios import Scenario
from pipeline.systems import System

__all__ = ["MPCSettings", "SetErosionMPC", "StabiliserOnly", "StepResult", "StepStatus"]


class StepStatus:
    """What a controller step did (stored as strings in the tables)."""

    SOLVED = "solved"                    # a verified plan from this step's SCP
    FALLBACK = "fallback"                # shifted previous verified plan + terminal input
    NO_PLAN = "no_plan"                  # nothing verified yet: terminal input only, unsafe


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the MPC and its SCP loop."""

    #: Prediction horizon m (inputs), shrunk near T so that t + m <= T.
    horizon: int = 20
    #: Stage and terminal cost of the prediction from X_t.
    cost: CostSpec = field(default_factory=lambda: CostSpec("l1"))
    #: SCP iteration cap.
    max_iter: int = 10
    #: SCP convergence: max change of the inputs between iterations.
    tol: float = 1e-3
    #: SCP convergence, alternatively: relative change of the objective between two verified
    #: iterates (an L1 cost has flat directions where the inputs can keep moving).
    objective_tol: float = 1e-4
    #: Trust region ``‖u - u_prev‖∞ <= trust_radius`` of the first SCP iteration.
    trust_radius: float = 1.0
    #: Factor on the trust radius after each iteration (< 1 makes the SCP converge: an LP-like
    #: L1 subproblem otherwise jumps between vertices).
    trust_shrink: float = 0.5
    #: How the convex restriction is solved: "direct" (laid out once and handed to Clarabel
    #: through its data update, :mod:`pipeline.mpc.direct`) or "cvxpy" (the DPP reference
    #: model, any installed CVXPY solver). The tests hold both to the same answers.
    backend: str = "direct"
    #: CVXPY solver name (the "cvxpy" backend; "direct" is Clarabel).
    solver: str = "CLARABEL"
    #: Allowed violation when re-checking a plan on the true dynamics.
    check_tol: float = 1e-6
    #: Slack penalty of the phase-1 problem that finds a first feasible plan.
    phase1_penalty: float = 1e3
    #: Iteration cap of phase 1.
    phase1_max_iter: int = 30
    #: Options passed to the solver (e.g. ``max_threads``).
    solver_options: dict = field(default_factory=dict)


@dataclass(frozen=True)
class StepResult:
    """One MPC step.

    Attributes
    ----------
    u : (p,) array
        Input applied to both X and x.
    status : str
        A :class:`StepStatus` value.
    solver_status : str
        CVXPY's status of the last solve this step ("optimal", "infeasible", ...).
    iterations : int
        SCP iterations run.
    solve_time : float
        Seconds spent inside the solver (sum over iterations).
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
    status: str
    solver_status: str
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


class SetErosionMPC:
    """The controller of paper eq. (3) for one system, scenario and tube.

    Parameters
    ----------
    system : System
    scenario : Scenario
    erosion : Erosion or (T + 1,) array
        The tube: its radii ``r_0..r_T`` and the norm they are measured in; an array of
        radii means Euclidean balls (the erosion depth at each time).
    settings : MPCSettings
    """

    def __init__(self, system: System, scenario: Scenario, erosion: Erosion | np.ndarray,
                 settings: MPCSettings) -> None:
        self.system = system
        self.scenario = scenario
        self.position = (0, 1)
        self.erosion = erosion = as_erosion(erosion)
        self.radii = erosion.radii
        self.T = self.radii.shape[0] - 1
        self.settings = settings
        self.terminal = scenario.terminal
        #: X_f must lie in the safe set eroded by every r_t (Assumption 3.1); for an
        #: ellipsoidal tube, by the disc around its largest shadow (on the safe side)
        self.terminal_inflation = erosion.max_reach
        self._problems: dict[tuple[int, bool], ConvexRestriction | DirectRestriction] = {}
        self._plan_u: np.ndarray | None = None
        self._plan_witness: np.ndarray | None = None

    # --- problems, built once per horizon ----------------------------------------------------

    def problem(self, m: int, soft: bool = False) -> ConvexRestriction | DirectRestriction:
        """The convex restriction for horizon m (built on first use, then re-used).

        ``soft=True`` gives the phase-1 variant with penalised slacks.
        """
        key = (m, soft)
        if key not in self._problems:
            s, cfg = self.scenario, self.settings
            args = (self.system.n, self.system.p, m, len(s.obstacles), self.position,
                    self.system.u_low, self.system.u_high, s.goal, s.terminal, cfg.cost)
            soft_weight = cfg.phase1_penalty if soft else None
            if cfg.backend == "direct":
                self._problems[key] = DirectRestriction(*args, soft=soft_weight,
                                                        solver_options=cfg.solver_options)
            else:
                self._problems[key] = ConvexRestriction(*args, soft=soft_weight)
        return self._problems[key]

    def reset(self) -> None:
        """Forget the previous plan and the solvers' state (start of a new trajectory)."""
        self._plan_u = None
        self._plan_witness = None
        for problem in self._problems.values():
            problem.reset()

    # --- helpers -----------------------------------------------------------------------------

    def _linearise(self, rollouts: np.ndarray, u: np.ndarray) -> tuple[tuple[np.ndarray, ...],
                                                                       ...]:
        """``(A, B, c)`` of each rollout in ``(m + 1, B, n)`` about itself, in one batch."""
        states, after = rollouts[:-1], rollouts[1:]
        inputs = np.broadcast_to(u[:, None], (*states.shape[:2], u.shape[1]))
        A = self.system.jac_x(states, inputs)
        B = self.system.jac_u(states, inputs)
        c = after - np.einsum("kbij,kbj->kbi", A, states) - np.einsum("kbij,kbj->kbi", B, inputs)
        return tuple((A[:, b], B[:, b], c[:, b]) for b in range(states.shape[1]))

    def clearance(self, states: np.ndarray, t: int) -> float:
        """Worst clearance of states ``x_{t+1..t+m}`` to the obstacles inflated by r."""
        m = states.shape[0] - 1
        if m == 0 or not self.scenario.obstacles:
            return np.inf
        pos = states[1:, list(self.position)]
        return float(np.min(self.erosion.clearance(self.scenario.obstacles, pos,
                                                   np.arange(t + 1, t + 1 + m))))

    def verified(self, plan_x: np.ndarray, t: int,
                 witness: np.ndarray | None) -> tuple[bool, float]:
        """Check a nominal rollout against the inflated obstacles and the terminal set."""
        clearance = self.clearance(plan_x, t)
        terminal = self.terminal.contains(plan_x[-1], witness, self.terminal_inflation,
                                          self.settings.check_tol)
        return clearance >= -self.settings.check_tol and terminal, clearance

    def _guess(self, m: int) -> np.ndarray:
        if self._plan_u is None:
            return np.zeros((m, self.system.p))
        terminal_input = self.terminal.terminal_input(self._plan_witness)
        shifted = np.vstack([self._plan_u[1:], terminal_input[None]])
        return shifted[:m]

    def _solve(self, problem: ConvexRestriction | DirectRestriction) -> tuple[str, float]:
        status = problem.solve(self.settings.solver, **self.settings.solver_options)
        return status, problem.solve_time

    # --- the step ----------------------------------------------------------------------------

    def _load(self, problem: ConvexRestriction | DirectRestriction, X_t: np.ndarray,
              x_t: np.ndarray, t: int, guess: np.ndarray, trust: float, rollouts: np.ndarray,
              witness: np.ndarray | None) -> None:
        """Linearise both predictions about the rollouts of ``guess`` and load the problem.

        ``rollouts`` is ``system.rollout([x_t, X_t], guess)``, shape (m + 1, 2, n): both
        predictions rolled out together, which halves the Python-level steps.
        """
        m = guess.shape[0]
        plan_x = rollouts[:, 0]
        normals = offsets = None
        if self.scenario.obstacles:
            normals, offsets = self.erosion.halfspaces(self.scenario.obstacles,
                                                       plan_x[1:, list(self.position)],
                                                       np.arange(t + 1, t + 1 + m))
        lin_x, lin_z = self._linearise(rollouts, guess)
        problem.set(z0=X_t, x0=x_t, lin_z=lin_z, lin_x=lin_x, normals=normals, offsets=offsets,
                    u_ref=guess, trust=trust, witness=witness,
                    inflation=self.terminal_inflation)

    def _phase1(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                witness: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None, int, float]:
        """SCP on the penalised problem until the guess's true nominal rollout is feasible."""
        problem = self.problem(guess.shape[0], soft=True)
        seconds = 0.0
        for iteration in range(1, self.settings.phase1_max_iter + 1):
            rollouts = self.system.rollout(np.stack([x_t, X_t]), guess)
            if self.verified(rollouts[:, 0], t, witness)[0]:
                return guess, witness, iteration - 1, seconds
            self._load(problem, X_t, x_t, t, guess, self.settings.trust_radius, rollouts,
                       witness)
            status, spent = self._solve(problem)
            seconds += spent
            if status != "optimal":
                break
            u, _, witness = problem.solution()
            guess = np.clip(u, self.system.u_low, self.system.u_high)
        return guess, witness, self.settings.phase1_max_iter, seconds

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """Compute the input at time t from the measured and the nominal state."""
        start = time.perf_counter()
        m = min(self.settings.horizon, self.T - t)
        if m < 1:
            raise ValueError(f"no MPC step at t = {t} >= T = {self.T}")
        cfg = self.settings
        X_t, x_t = np.asarray(X_t, dtype=float), np.asarray(x_t, dtype=float)
        guess = self._guess(m)
        witness = self._plan_witness
        solve_time, iterations = 0.0, 0
        if self._plan_u is None:  # no verified plan to start from: find one first
            guess, witness, iterations, solve_time = self._phase1(
                X_t, x_t, t, guess, self.terminal.initial_witness(x_t))
        problem = self.problem(m)
        status, candidate, objective = "not_run", None, float("nan")
        candidate_witness = None
        rollouts = self.system.rollout(np.stack([x_t, X_t]), guess)
        for k in range(cfg.max_iter):
            self._load(problem, X_t, x_t, t, guess, cfg.trust_radius * cfg.trust_shrink**k,
                       rollouts, witness)
            status, spent = self._solve(problem)
            solve_time += spent
            iterations += 1
            if status != "optimal":  # optimal_inaccurate counts as a failure
                break
            u, value, new_witness = problem.solution()
            new = np.clip(u, self.system.u_low, self.system.u_high)
            change = float(np.max(np.abs(new - guess)))
            guess, witness = new, new_witness
            rollouts = self.system.rollout(np.stack([x_t, X_t]), new)
            ok, clearance = self.verified(rollouts[:, 0], t, witness)
            if ok:
                previous = objective
                candidate, objective = new, value
                candidate_witness, candidate_rollouts = witness, rollouts
                candidate_clearance = clearance
                if abs(objective - previous) <= cfg.objective_tol * max(1.0, abs(objective)):
                    break
            if change < cfg.tol:
                break
        if candidate is not None:  # its rollouts and clearance are known from the loop
            result_status, plan_u, plan_witness = StepStatus.SOLVED, candidate, candidate_witness
            plans, clearance = candidate_rollouts, candidate_clearance
        else:
            plan_u, plan_witness = self._guess(m), self._plan_witness
            objective = float("nan")
            result_status = (StepStatus.FALLBACK if self._plan_u is not None
                             else StepStatus.NO_PLAN)
            plans = self.system.rollout(np.stack([x_t, X_t]), plan_u)
            _, clearance = self.verified(plans[:, 0], t, plan_witness)
        if result_status != StepStatus.NO_PLAN:
            # the verified plan the next step shifts (its witness keeps X_f invariant)
            self._plan_u, self._plan_witness = plan_u, plan_witness
        return StepResult(
            u=plan_u[0].copy(), status=result_status, solver_status=status,
            iterations=iterations, solve_time=solve_time,
            wall_time=time.perf_counter() - start, horizon=m, plan_u=plan_u,
            plan_x=plans[:, 0], plan_z=plans[:, 1], plan_clearance=clearance,
            objective=objective, witness=plan_witness)


class StabiliserOnly:
    """The comparison controller: u = 0, the system's own stabiliser alone (no erosion).

    It has the controller interface, so the same closed loop, tables and Monte Carlo apply;
    its steps are reported with status ``stabiliser``.
    """

    STATUS = "stabiliser"

    def __init__(self, system: System) -> None:
        self.system = system

    def reset(self) -> None:
        """Nothing to forget."""

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """Return u = 0."""
        zero = np.zeros(self.system.p)
        return StepResult(u=zero, status=self.STATUS, solver_status="none", iterations=0,
                          solve_time=0.0, wall_time=0.0, horizon=0,
                          plan_u=np.zeros((0, self.system.p)), plan_x=np.asarray(x_t)[None],
                          plan_z=np.asarray(X_t)[None], plan_clearance=float("nan"),
                          objective=float("nan"))
