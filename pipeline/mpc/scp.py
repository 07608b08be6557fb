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

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.erosion import Erosion, as_erosion
from pipeline.errors import ParameterError
from pipeline.mpc.base import (
    Linearisation,
    Restriction,
    RestrictionSpec,
    SolverStatus,
    StepResult,
    StepStatus,
    SubproblemData,
)
from pipeline.mpc.body import DeclaredBody, body_of
from pipeline.mpc.cvxpy_restriction import ConvexRestriction
from pipeline.mpc.dense import DenseQPRestriction
from pipeline.mpc.direct import DirectRestriction
from pipeline.mpc.handover import Handover
from pipeline.mpc.settings import MPCSettings
from pipeline.scenarios import Scenario
from pipeline.systems import PathConstraints, System
from pipeline.terminal import HandoverTerminal

__all__ = ["BACKENDS", "PATH_MARGIN", "Improvement", "Phase1Result", "SetErosionMPC",
           "Verification", "path_constraints", "tightened_path_constraints"]

#: The least back-off of the path rows inside every subproblem (the real-time iteration backs
#: them off by ``rti_backoff`` anyway): the verification keeps them strictly, and a solver's
#: answer meets its rows only to about 1e-9, an SCP iterate its linearisation to about 1e-6.
PATH_MARGIN = 1e-4


#: Convex-restriction backends by the name ``mpc.backend`` gives.
BACKENDS: dict[str, Callable[[RestrictionSpec, MPCSettings], Restriction]] = {
    "direct": lambda spec, settings: DirectRestriction(spec, settings.solver_options),
    "cvxpy": lambda spec, settings: ConvexRestriction(spec, settings.solver,
                                                      settings.solver_options),
    # the condensed QP (quadratic costs); phase 1's penalised problem stays on Clarabel
    "daqp": lambda spec, settings: (DenseQPRestriction(spec) if spec.soft is None
                                    else DirectRestriction(spec, settings.solver_options)),
}


@dataclass(frozen=True)
class Verification:
    """A plan's check on the true nonlinear nominal rollout."""

    #: Clear of every inflated obstacle and in the terminal set (within ``check_tol``).
    ok: bool
    #: Worst clearance to the inflated obstacles.
    clearance: float


@dataclass(frozen=True)
class Improvement:
    """What one step's search found: the best verified plan (if any) and what it cost."""

    #: The verified plan's inputs (m, p); None if no iterate passed verification.
    plan_u: np.ndarray | None = None
    objective: float = float("nan")
    witness: np.ndarray | None = None
    #: Both predictions rolled out on the true dynamics, (m + 1, 2, n).
    rollouts: np.ndarray | None = None
    clearance: float = float("nan")
    #: The last solve's status.
    solver_status: SolverStatus = SolverStatus.NOT_RUN
    #: Subproblems solved and seconds inside the solver.
    iterations: int = 0
    solve_time: float = 0.0

    def counting(self, status: SolverStatus, seconds: float) -> Improvement:
        """This search after one more solve."""
        return dataclasses.replace(self, solver_status=status, iterations=self.iterations + 1,
                                   solve_time=self.solve_time + seconds)

    def verified(self, plan_u: np.ndarray, objective: float, witness: np.ndarray | None,
                 rollouts: np.ndarray, clearance: float) -> Improvement:
        """This search with a new verified plan."""
        return dataclasses.replace(self, plan_u=plan_u, objective=objective, witness=witness,
                                   rollouts=rollouts, clearance=clearance)

    def after(self, iterations: int, seconds: float) -> Improvement:
        """This search preceded by ``iterations`` solves taking ``seconds`` (phase 1)."""
        return dataclasses.replace(self, iterations=self.iterations + iterations,
                                   solve_time=self.solve_time + seconds)


@dataclass(frozen=True)
class Phase1Result:
    """What the search for a first feasible plan found."""

    #: Inputs whose nominal rollout is verified (or the last iterate if none was).
    guess: np.ndarray
    #: The terminal witness that goes with them.
    witness: np.ndarray | None
    iterations: int
    solve_time: float


def path_constraints(system: System, erosion: Erosion) -> PathConstraints | None:
    """What the actual state and input must keep at every step: the system's own path
    constraints and the faces of the region where the tube's L holds, stacked."""
    own = system.path_constraints()
    parts = [] if own is None else [own]
    region = erosion.region_rows()
    if region is not None and region[0].shape[0]:
        G, g = region
        parts.append(PathConstraints(G=G, H=np.zeros((G.shape[0], system.p)), g=g,
                                     label="tube region"))
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    return PathConstraints(G=np.vstack([p.G for p in parts]), H=np.vstack([p.H for p in parts]),
                           g=np.concatenate([p.g for p in parts]),
                           label=" and ".join(p.label for p in parts))


def tightened_path_constraints(system: System, erosion: Erosion
                               ) -> tuple[PathConstraints | None, np.ndarray | None]:
    """:func:`path_constraints` and their right-hand sides tightened by the tube at every
    time, ``(T + 1, R)`` (both None without path constraints)."""
    path = path_constraints(system, erosion)
    return path, (None if path is None else erosion.tighten(path.G, path.g))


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
        self.erosion = erosion = as_erosion(erosion)
        #: the point kept clear of the obstacles: two states, or a declared body
        #: (pipeline/mpc/body.py); its rows read the states ``position``
        self.body = body_of(system, erosion)
        self.position = self.body.columns
        self.radii = erosion.radii
        self.T = self.radii.shape[0] - 1
        self.settings = settings
        self.terminal = scenario.terminal
        #: X_f must lie in the safe set eroded by every r_t (Assumption 3.1); for an
        #: ellipsoidal tube, by the disc around its largest shadow (on the safe side)
        self.terminal_inflation = erosion.max_reach
        #: The path constraints on the actual state and input (the system's and the tube's
        #: region, :func:`path_constraints`), tightened by the tube
        #: for the nominal: ``G x + H u <= g - r_t · support(G)`` at each t, shape (T + 1, R).
        self.path, self.path_bounds = tightened_path_constraints(system, erosion)
        #: The handover set's checks and rows (None for the other terminal kinds).
        self.handover = None
        if (isinstance(self.body, DeclaredBody) and scenario.obstacles
                and not isinstance(self.terminal, HandoverTerminal)):
            raise ParameterError("scenario.terminal", type(self.terminal).__name__,
                                 "a handover set with a declared system.body (its "
                                 "continuation is checked at the body; the other sets are "
                                 "checked on the first two states)")
        if isinstance(self.terminal, HandoverTerminal):
            quadratic = settings.cost.kind == "quadratic"
            if self.terminal.task_cost and not quadratic:
                raise ParameterError("scenario.terminal.task_cost", self.terminal.task_cost,
                                     "0 unless mpc.cost.kind is quadratic (the cost-to-go "
                                     "weighs the continuation with its q and q_terminal)")
            self.handover = Handover(
                self.terminal, system, erosion, scenario.obstacles, self.body, self.path,
                self.path_bounds,
                stage_weights=np.asarray(settings.cost.q) if quadratic else None,
                terminal_weights=np.asarray(settings.cost.q_terminal) if quadratic else None)
        if settings.backend not in BACKENDS:
            raise ValueError(f"mpc.backend {settings.backend!r} is not one of "
                             f"{', '.join(BACKENDS)}")
        self._problems: dict[tuple[int, bool], Restriction] = {}
        self._plan_u: np.ndarray | None = None
        self._plan_witness: np.ndarray | None = None
        #: The t = 0 step, keyed by (X_0, x_0): a Monte Carlo starts every trajectory there,
        #: and a freshly reset controller computes the same step each time (tested).
        self._first: tuple[bytes, StepResult] | None = None

    # --- problems, built once per horizon ----------------------------------------------------

    def problem(self, m: int, soft: bool = False) -> Restriction:
        """The convex restriction for horizon m (built on first use, then re-used).

        ``soft=True`` gives the phase-1 variant with penalised slacks.
        """
        key = (m, soft)
        if key not in self._problems:
            self._problems[key] = BACKENDS[self.settings.backend](self.spec(m, soft),
                                                                  self.settings)
        return self._problems[key]

    def spec(self, m: int, soft: bool = False) -> RestrictionSpec:
        """The structure of the convex restriction for horizon m (phase 1 if ``soft``)."""
        s, cfg = self.scenario, self.settings
        return RestrictionSpec(
            n=self.system.n, p=self.system.p, m=m, n_obstacles=len(s.obstacles),
            position=self.position, u_low=self.system.u_low, u_high=self.system.u_high,
            goal=s.goal, terminal=s.terminal, cost=cfg.cost,
            soft=cfg.phase1_penalty if soft else None,
            path_G=None if self.path is None else self.path.G,
            path_H=None if self.path is None else self.path.H,
            n_terminal_rows=0 if self.handover is None else self.handover.n_rows,
            n_terminal_cost_rows=0 if self.handover is None else self.handover.n_cost_rows)

    def reset(self) -> None:
        """Forget the previous plan and the solvers' state (start of a new trajectory)."""
        self._plan_u = None
        self._plan_witness = None
        for problem in self._problems.values():
            problem.reset()

    # --- helpers -----------------------------------------------------------------------------

    def _linearise(self, rollouts: np.ndarray, u: np.ndarray) -> list[Linearisation]:
        """The dynamics of each rollout in ``(m + 1, B, n)`` about itself, in one batch."""
        A, B, c = self.system.linearise(rollouts, u)
        return [Linearisation(A[:, b], B[:, b], c[:, b]) for b in range(rollouts.shape[1])]

    def clearance(self, states: np.ndarray, t: int) -> float:
        """Worst clearance of states ``x_{t+1..t+m}`` to the obstacles inflated by r."""
        m = states.shape[0] - 1
        if m == 0 or not self.scenario.obstacles:
            return np.inf
        return float(np.min(self.body.clearance(self.scenario.obstacles, states[1:],
                                                np.arange(t + 1, t + 1 + m))))

    def path_violation(self, plan_x: np.ndarray, plan_u: np.ndarray, t: int) -> float:
        """Largest excess of ``G x_k + H u_k`` over its tightened bound, k = 0..m-1 (<= 0: kept)."""
        if self.path is None or self.path_bounds is None:
            return -np.inf
        m = plan_u.shape[0]
        rows = plan_x[:m] @ self.path.G.T + plan_u @ self.path.H.T
        return float(np.max(rows - self.path_bounds[t:t + m]))

    def verified(self, plan_x: np.ndarray, t: int, witness: np.ndarray | None,
                 plan_u: np.ndarray) -> Verification:
        """Check a nominal rollout against the inflated obstacles, the path constraints and
        the terminal set."""
        tol = self.settings.check_tol
        clearance = self.clearance(plan_x, t)
        if self.handover is not None:
            terminal = self.handover.contains(plan_x[-1], witness, t + plan_u.shape[0], tol)
        else:
            terminal = self.terminal.contains(plan_x[-1], witness, self.terminal_inflation, tol)
        # strictly, as the Monte Carlo judges them: at t = 0 (r_0 = 0) the actual state is
        # the nominal one, and a plan kept only within tol broke them by the solver's 1e-10
        path_ok = self.path_violation(plan_x, plan_u, t) <= 0.0
        return Verification(ok=clearance >= -tol and terminal and path_ok, clearance=clearance)

    def _guess(self, m: int) -> np.ndarray:
        if self._plan_u is None:
            return np.zeros((m, self.system.p))
        terminal_input = self.terminal.terminal_input(self._plan_witness)
        shifted = np.vstack([self._plan_u[1:], terminal_input[None]])
        return shifted[:m]

    # --- the step ----------------------------------------------------------------------------

    def _load(self, problem: Restriction, X_t: np.ndarray,
              x_t: np.ndarray, t: int, guess: np.ndarray, trust: float, rollouts: np.ndarray,
              witness: np.ndarray | None) -> None:
        """Load the subproblem about the rollouts of ``guess`` (:meth:`_subproblem`)."""
        problem.set(self._subproblem(X_t, x_t, t, guess, trust, rollouts, witness))

    def _subproblem(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                    trust: float, rollouts: np.ndarray, witness: np.ndarray | None,
                    backoff: float = 0.0) -> SubproblemData:
        """Linearise both predictions about the rollouts of ``guess``: one subproblem's data.

        ``rollouts`` is ``system.rollout([x_t, X_t], guess)``, shape (m + 1, 2, n): both
        predictions rolled out together, which halves the Python-level steps. ``backoff``
        inflates the obstacles further and shrinks the terminal set, in the subproblem only.
        """
        m = guess.shape[0]
        plan_x = rollouts[:, 0]
        normals = offsets = None
        if self.scenario.obstacles:
            normals, offsets = self.body.halfspaces(self.scenario.obstacles, plan_x[1:],
                                                    np.arange(t + 1, t + 1 + m))
        lin_x, lin_z = self._linearise(rollouts, guess)
        if backoff and offsets is not None:
            offsets = offsets + backoff  # unit normals in the body's plane: it grows by backoff
        path_b = (None if self.path_bounds is None
                  else self.path_bounds[t:t + m] - max(backoff, PATH_MARGIN))
        terminal_rows = terminal_cost = None
        if self.handover is not None:
            assert witness is not None  # a handover set always has its witness
            A_x, A_h, lower = self.handover.rows(plan_x[-1], witness, t + m)
            # backed off only as far as the reference allows: the shifted plan (verified)
            # stays feasible for the subproblem however close its continuation runs
            room = np.maximum(A_x @ plan_x[-1] + A_h @ np.asarray(witness) - lower, 0.0)
            terminal_rows = (A_x, A_h, lower + np.minimum(backoff, room))
            if self.handover.n_cost_rows:  # the cost-to-go of the cost prediction z
                terminal_cost = self.handover.cost_rows(rollouts[-1, 1], witness, t + m)
        return SubproblemData(z0=X_t, x0=x_t, lin_z=lin_z, lin_x=lin_x, normals=normals,
                              offsets=offsets, u_ref=guess, trust=trust, witness=witness,
                              inflation=self.terminal_inflation + backoff,
                              terminal_margin=backoff, path_b=path_b,
                              terminal_rows=terminal_rows, terminal_cost=terminal_cost,
                              witness_trust=self.witness_trust(trust))

    def witness_trust(self, trust: float) -> float:
        """The handover point's trust region at the inputs' ``trust`` (shrunk with it)."""
        if self.handover is None or not isinstance(self.terminal, HandoverTerminal):
            return np.inf
        return self.terminal.trust * trust / self.settings.trust_radius

    def _phase1(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                witness: np.ndarray | None) -> Phase1Result:
        """SCP on the penalised problem until the guess's true nominal rollout is feasible."""
        problem = self.problem(guess.shape[0], soft=True)
        seconds = 0.0
        for iteration in range(1, self.settings.phase1_max_iter + 1):
            rollouts = self.system.rollout(np.stack([x_t, X_t]), guess)
            if self.verified(rollouts[:, 0], t, witness, guess).ok:
                return Phase1Result(guess, witness, iteration - 1, seconds)
            self._load(problem, X_t, x_t, t, guess, self.settings.trust_radius, rollouts,
                       witness)
            status = problem.solve()
            seconds += problem.solve_time
            if status != SolverStatus.OPTIMAL:
                break
            solution = problem.solution()
            guess = np.clip(solution.u, self.system.u_low, self.system.u_high)
            witness = solution.witness
        return Phase1Result(guess, witness, self.settings.phase1_max_iter, seconds)

    def _scp(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
             witness: np.ndarray | None) -> Improvement:
        """SCP from ``guess``: shrinking trust regions until the inputs or the objective settle.

        Keeps the last verified iterate (the plan the step applies, if any).
        """
        cfg = self.settings
        problem = self.problem(guess.shape[0])
        best = Improvement()
        objective = float("nan")
        rollouts = self.system.rollout(np.stack([x_t, X_t]), guess)
        # the last plan known to be verified. An unverified step is still taken (the next
        # linearisation about it usually repairs it), but when the subproblem about it is
        # infeasible the search goes back to this plan with the next, smaller, trust region
        # instead of stopping: where a constraint's linearisation is not a restriction (a
        # body's concave height), the step away from a verified plan can overshoot into a
        # point about which the linearised constraints leave nothing. Whether the starting
        # guess is verified is checked only when it is needed.
        anchor: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = None
        start: tuple[np.ndarray, np.ndarray | None, np.ndarray] | None = (guess, witness,
                                                                            rollouts)
        on_anchor = False  # the present reference is the anchor (going back cannot help)
        for k in range(cfg.max_iter):
            self._load(problem, X_t, x_t, t, guess, cfg.trust_radius * cfg.trust_shrink**k,
                       rollouts, witness)
            status = problem.solve()
            best = best.counting(status, problem.solve_time)
            if status != SolverStatus.OPTIMAL:  # optimal_inaccurate counts as a failure
                if anchor is None and start is not None and not on_anchor and k > 0:
                    if self.verified(start[2][:, 0], t, start[1], start[0]).ok:
                        anchor = start
                    start = None
                if anchor is None or on_anchor:
                    break
                guess, witness, rollouts = anchor
                on_anchor = True
                continue
            solution = problem.solution()
            new = np.clip(solution.u, self.system.u_low, self.system.u_high)
            change = float(np.max(np.abs(new - guess)))
            guess, witness = new, solution.witness
            rollouts = self.system.rollout(np.stack([x_t, X_t]), new)
            check = self.verified(rollouts[:, 0], t, witness, new)
            on_anchor = False
            if check.ok:
                anchor, start = (guess, witness, rollouts), None
                previous = objective
                objective = solution.objective
                best = best.verified(new, objective, witness, rollouts, check.clearance)
                if abs(objective - previous) <= cfg.objective_tol * max(1.0, abs(objective)):
                    break
            if change < cfg.tol:
                break
        return best

    def initial_guesses(self, m: int, guess: np.ndarray) -> list[np.ndarray]:
        """Where the search for a first plan starts at t = 0: ``guess`` (zero inputs), then
        each input held at ±half its range for the whole horizon (2p more)."""
        guesses = [guess]
        for i in range(self.system.p):
            for side in (self.system.u_high, self.system.u_low):
                constant = np.zeros((m, self.system.p))
                constant[:, i] = 0.5 * side[i]
                guesses.append(constant)
        return guesses

    def _first_plan(self, X_t: np.ndarray, x_t: np.ndarray, t: int,
                    guess: np.ndarray) -> Improvement:
        """Phase 1 then the SCP from each initial guess in turn (all of them at t = 0, where
        feasibility is decided (Thm 1), only ``guess`` later) until a plan is verified."""
        guesses = self.initial_guesses(guess.shape[0], guess) if t == 0 else [guess]
        iterations, seconds = 0, 0.0  # spent on the guesses before this one
        for start in guesses:
            found = self._phase1(X_t, x_t, t, start, self.terminal.initial_witness(x_t))
            result = self._scp(X_t, x_t, t, found.guess, found.witness).after(
                iterations + found.iterations, seconds + found.solve_time)
            if result.plan_u is not None:
                break
            iterations, seconds = result.iterations, result.solve_time
        return result

    def _improve(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                 witness: np.ndarray | None) -> Improvement:
        """This scheme's search for a better verified plan from ``guess`` (here: the SCP)."""
        return self._scp(X_t, x_t, t, guess, witness)

    def step(self, X_t: np.ndarray, x_t: np.ndarray, t: int) -> StepResult:
        """Compute the input at time t from the measured and the nominal state."""
        start = time.perf_counter()
        X_t, x_t = np.asarray(X_t, dtype=float), np.asarray(x_t, dtype=float)
        if t == 0 and self.settings.reuse_first_step:
            key = X_t.tobytes() + x_t.tobytes()
            if self._first is not None and self._first[0] == key:
                first = self._first[1]
                if first.status != StepStatus.NO_PLAN:  # the verified plan the next step shifts
                    self._plan_u, self._plan_witness = first.plan_u, first.witness
                # the work was done once: this trajectory spends only the look-up
                return dataclasses.replace(first, solve_time=0.0,
                                           wall_time=time.perf_counter() - start)
            result = self._step(X_t, x_t, t, start)
            self._first = (key, result)
            # the next step then meets fresh solvers, as after a re-used first step: Clarabel's
            # answers differ in the last digits after data updates, and must not depend on it
            for problem in self._problems.values():
                problem.reset()
            return result
        return self._step(X_t, x_t, t, start)

    def _step(self, X_t: np.ndarray, x_t: np.ndarray, t: int, start: float) -> StepResult:
        m = min(self.settings.horizon, self.T - t)
        if m < 1:
            raise ValueError(f"no MPC step at t = {t} >= T = {self.T}")
        guess = self._guess(m)
        witness = self._plan_witness
        if self._plan_u is None and t > 0 and self.settings.first_plan_only:
            result = Improvement()  # infeasible at t = 0 (Thm 1): the rest is not searched
        elif self._plan_u is None:  # no verified plan to start from: find one, then the SCP
            result = self._first_plan(X_t, x_t, t, guess)
        else:
            result = self._improve(X_t, x_t, t, guess, witness)
        if result.plan_u is not None:  # its rollouts and clearance are known from the search
            status, plan_u, plan_witness = StepStatus.SOLVED, result.plan_u, result.witness
            plans, clearance, objective = result.rollouts, result.clearance, result.objective
            assert plans is not None  # a found plan comes with its rollouts
        else:  # Thm 1a: the previous verified plan, shifted, stays feasible for the nominal
            plan_u, plan_witness = self._guess(m), self._plan_witness
            objective = float("nan")
            status = StepStatus.FALLBACK if self._plan_u is not None else StepStatus.NO_PLAN
            plans = self.system.rollout(np.stack([x_t, X_t]), plan_u)
            clearance = self.verified(plans[:, 0], t, plan_witness, plan_u).clearance
        if status != StepStatus.NO_PLAN:
            # the verified plan the next step shifts (its witness keeps X_f invariant)
            self._plan_u, self._plan_witness = plan_u, plan_witness
        return StepResult(
            u=plan_u[0].copy(), status=status, solver_status=result.solver_status,
            iterations=result.iterations, solve_time=result.solve_time,
            wall_time=time.perf_counter() - start, horizon=m, plan_u=plan_u,
            plan_x=plans[:, 0], plan_z=plans[:, 1], plan_clearance=clearance,
            objective=objective, witness=plan_witness)
