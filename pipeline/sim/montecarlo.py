"""Monte Carlo over closed-loop trajectories, in parallel worker processes.

The simulation takes what it needs, not a run config: the system, the noise, a factory of
the controller, the start, the horizon, the seed, the count and a :class:`TrajectoryJudge`
(the scenario, cost and tube a trajectory is measured against). Trajectory i draws its noise
from child i of ``SeedSequence(seed)``, so the results do not depend on how many workers run
them or in which order. Each worker builds its own controller (and with it its solvers) once.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from pipeline.erosion import Erosion
from pipeline.lipschitz import visited_ratios
from pipeline.mpc import Controller, CostSpec, StepStatus
from pipeline.mpc.body import Body, DeclaredBody, body_of
from pipeline.mpc.handover import Handover
from pipeline.mpc.scp import tightened_path_constraints
from pipeline.noise import NoiseModel
from pipeline.scenarios import Scenario
from pipeline.sim.rollout import ClosedLoop, closed_loop
from pipeline.sim.threads import one_blas_thread
from pipeline.systems import System
from pipeline.terminal import HandoverTerminal

__all__ = ["TrajectoryJudge", "TrajectoryOutcome", "run_trajectories", "trajectory_seeds"]


@dataclass(frozen=True)
class TrajectoryOutcome:
    """What one trajectory did (scalars), plus its states when they are kept.

    Attributes
    ----------
    index : int
    safe : bool
        Every constraint kept: ``obstacle_safe`` and ``path_safe``.
    obstacle_safe : bool
        Every X_t's body position, t <= T, strictly outside every true obstacle.
    path_safe : bool
        The system's own path constraints (a declared ``state_box``, a class's rows) kept by
        every ``(X_t, u_t)``, t < T, and their state-only rows by X_T.
    path_excess : float
        The largest ``G X_t + H u_t - g`` over the rows and steps (<= 0: kept; -inf without
        path constraints).
    covered : bool
        ``‖X_t - x_t‖ <= r_t`` for every t (the tube held, in the full state).
    covered_position : bool
        The same for the position part only (what the obstacle erosion relies on).
    feasible : bool
        Feasible as Thm 1 defines it: the first step (t = 0) found a verified plan (then
        every step has one: the shifted plan at worst).
    solved_every_step : bool
        Every MPC step applied a freshly solved, verified plan (no fallback: no solver miss).
    terminal_reached : bool
        The nominal x_T lies in the terminal set (of the last plan's witness).
    min_clearance : float
        Smallest clearance of X to the true obstacles.
    nominal_min_clearance : float
        Smallest clearance of x to the obstacles inflated by r_t.
    fallback_count, no_plan_count : int
    cost, nominal_cost : float
        ``Σ L(X_t, u_t) + Φ(X_T)`` and the same along the nominal x.
    solve_times, step_times : (T,) arrays
        Solver seconds and whole-step seconds of each MPC step.
    stage_cost, nominal_stage_cost : (T + 1,) arrays
        Instantaneous cost ``L(X_t, u_t)`` (``Φ(X_T)`` last), and the same along x.
    positions : (K, 2) array
        Positions of X, thinned to at most about 500 points (for figures).
    lipschitz_checked, lipschitz_exceeded : int
        Visited steps with a defined one-step ratio ``‖f(X,u) - f(x,u)‖ / ‖X - x‖``, and
        how many of them exceeded the L the tube uses (:func:`pipeline.lipschitz.visited_ratios`).
    lipschitz_max_ratio : float
        The largest of those ratios (NaN if none is defined, e.g. without noise).
    region_excess : float
        For a tube with a region (where its L holds): how far the actual X left it at the
        worst visited step (<= 0: inside at every step); NaN without one.
    error_path : (T + 1,) array
        ``‖X_t - x_t‖`` in the tube's norm at each t (coverage checks at other δ use it).
    exactness_residual : float
        For a system with an exact error model: the largest per-step residual of that model
        along X (0 up to rounding: the error stayed linear at every visited step); NaN
        without one.
    loop : ClosedLoop or None
        The full trajectory, kept for the first ``keep`` indices only.
    """

    index: int
    safe: bool
    obstacle_safe: bool
    path_safe: bool
    path_excess: float
    covered: bool
    covered_position: bool
    feasible: bool
    solved_every_step: bool
    terminal_reached: bool
    min_clearance: float
    nominal_min_clearance: float
    fallback_count: int
    no_plan_count: int
    cost: float
    nominal_cost: float
    solve_times: np.ndarray
    step_times: np.ndarray
    stage_cost: np.ndarray
    nominal_stage_cost: np.ndarray
    positions: np.ndarray
    lipschitz_checked: int
    lipschitz_exceeded: int
    lipschitz_max_ratio: float
    region_excess: float
    error_path: np.ndarray
    exactness_residual: float
    loop: ClosedLoop | None


def trajectory_seeds(seed: int, count: int) -> list[np.random.SeedSequence]:
    """Independent, reproducible seed sequences, one per trajectory."""
    return np.random.SeedSequence(seed).spawn(count)


@dataclass(frozen=True)
class TrajectoryJudge:
    """What a trajectory is measured against: its scenario, cost, tube and Lipschitz constant.

    Attributes
    ----------
    system : System
    scenario : Scenario
        Obstacles (safety), goal (cost) and terminal set.
    cost : CostSpec
    erosion : Erosion
        The tube: errors are measured in its norm.
    L : float
        The Lipschitz constant the tube uses (checked on the visited pairs).
    """

    system: System
    scenario: Scenario
    cost: CostSpec
    erosion: Erosion
    L: float

    @functools.cached_property
    def body(self) -> Body:
        """The point kept clear of the obstacles (two states, or a declared body)."""
        return body_of(self.system, self.erosion)

    @functools.cached_property
    def _handover(self) -> Handover | None:
        """The handover set's check (its matrix powers are built once per judge)."""
        terminal = self.scenario.terminal
        if not isinstance(terminal, HandoverTerminal):
            return None
        return Handover(terminal, self.system, self.erosion, self.scenario.obstacles, self.body,
                        *tightened_path_constraints(self.system, self.erosion))

    def _terminal_reached(self, loop: ClosedLoop) -> bool:
        """The nominal x_T lies in X_f (of the last plan's witness; the handover set at T)."""
        witness = loop.steps[-1].witness
        if self._handover is not None:
            return self._handover.contains(loop.x[-1], witness, loop.u.shape[0], 1e-6)
        return self.scenario.terminal.contains(loop.x[-1], witness, self.erosion.max_reach,
                                               1e-6)

    def outcome(self, index: int, loop: ClosedLoop, keep: bool) -> TrajectoryOutcome:
        """Reduce one closed loop to its outcome (errors measured in the tube's norm)."""
        scenario, cost, erosion = self.scenario, self.cost, self.erosion
        T = loop.u.shape[0]
        radii = erosion.radii
        body = self.system.body_position(loop.X)
        clearance = scenario.min_clearance(body)
        difference = self.system.difference(loop.X, loop.x)
        error = erosion.error_norm(difference)
        if isinstance(self.body, DeclaredBody):  # the body's error against κ r_t
            position_error = np.linalg.norm(body - self.body.points(loop.x), axis=-1)
            position_radii = self.body.erosion.radii
        else:
            position_error = erosion.position_norm(difference[:, :2])
            position_radii = radii
        stage = np.append(cost.stage(loop.X[:T], loop.u, scenario.goal),
                          cost.terminal(loop.X[T], scenario.goal))
        nominal = np.append(cost.stage(loop.x[:T], loop.u, scenario.goal),
                            cost.terminal(loop.x[T], scenario.goal))
        statuses = [s.status for s in loop.steps]
        ratios = visited_ratios(self.system, loop.X, loop.x, loop.u, weight=erosion.weight,
                                coordinates=erosion.coordinates)
        residual = self.system.exactness_residual(loop.X[:T], loop.u)
        obstacle_safe = bool(np.all(clearance > 0))
        path_excess = _path_excess(self.system, loop.X, loop.u)
        return TrajectoryOutcome(
            index=index, safe=obstacle_safe and path_excess <= 0.0,
            obstacle_safe=obstacle_safe, path_safe=path_excess <= 0.0,
            path_excess=path_excess,
            covered=bool(np.all(error <= radii + 1e-12)),
            covered_position=bool(np.all(position_error <= position_radii + 1e-12)),
            feasible=bool(statuses) and statuses[0] == StepStatus.SOLVED,
            solved_every_step=all(s == StepStatus.SOLVED for s in statuses),
            terminal_reached=self._terminal_reached(loop),
            min_clearance=float(clearance.min()),
            nominal_min_clearance=float(np.min(self.body.clearance(
                scenario.obstacles, loop.x, np.arange(T + 1)))),
            fallback_count=statuses.count(StepStatus.FALLBACK),
            no_plan_count=statuses.count(StepStatus.NO_PLAN),
            cost=float(stage.sum()), nominal_cost=float(nominal.sum()),
            solve_times=np.array([s.solve_time for s in loop.steps]),
            step_times=np.array([s.wall_time for s in loop.steps]),
            stage_cost=stage, nominal_stage_cost=nominal,
            positions=body[::max(1, (T + 1) // 500)],
            lipschitz_checked=int(ratios.size),
            lipschitz_exceeded=int(np.sum(ratios > self.L * (1 + 1e-9))),
            lipschitz_max_ratio=float(ratios.max()) if ratios.size else float("nan"),
            region_excess=float(np.max(erosion.region_excess(loop.X))),
            error_path=error,
            exactness_residual=float("nan") if residual is None else float(np.max(residual)),
            loop=loop if keep else None)


def _path_excess(system: System, X: np.ndarray, u: np.ndarray) -> float:
    """How far the actual trajectory exceeded the system's path constraints at worst."""
    path = system.path_constraints()
    if path is None:
        return float("-inf")
    T = u.shape[0]
    excess = X[:T] @ path.G.T + u @ path.H.T - path.g
    worst = float(excess.max()) if excess.size else float("-inf")
    state_only = ~np.any(path.H != 0.0, axis=1)
    if state_only.any():  # X_T has no input: only its state rows
        worst = max(worst, float((path.G[state_only] @ X[T] - path.g[state_only]).max()))
    return worst


# --- worker processes --------------------------------------------------------------------------

@dataclass
class _Worker:
    """What one worker process holds: its own controller and the shared inputs."""

    system: System
    noise: NoiseModel | None
    controller: Controller
    start: np.ndarray
    T: int
    judge: TrajectoryJudge
    keep: int

    def run(self, job: tuple[int, np.random.SeedSequence]) -> TrajectoryOutcome:
        """Trajectory ``index`` with the noise of its own seed sequence."""
        index, seed = job
        loop = closed_loop(self.system, self.controller, self.noise, self.start, self.T,
                           np.random.default_rng(seed))
        return self.judge.outcome(index, loop, keep=index < self.keep)


#: This process's worker (set by the pool's initializer, or in-process for one worker).
_WORKER: _Worker | None = None


def _init_worker(system: System, noise: NoiseModel | None,
                 make_controller: Callable[[], Controller], start: np.ndarray, T: int,
                 judge: TrajectoryJudge, keep: int) -> None:
    global _WORKER
    _WORKER = _Worker(system, noise, make_controller(), start, T, judge, keep)


def _init_pool_worker(*inputs: Any) -> None:
    # one of several worker processes: one BLAS thread each (pipeline.sim.threads)
    one_blas_thread()
    _init_worker(*inputs)


def _run_index(job: tuple[int, np.random.SeedSequence]) -> TrajectoryOutcome:
    if _WORKER is None:
        raise RuntimeError("the worker process was not initialised (_init_worker)")
    return _WORKER.run(job)


def run_trajectories(system: System, noise: NoiseModel | None,
                     make_controller: Callable[[], Controller], start: np.ndarray, T: int,
                     judge: TrajectoryJudge, *, seed: int, count: int, workers: int = 1,
                     keep: int = 1, progress: bool = True,
                     indices: range | None = None) -> list[TrajectoryOutcome]:
    """Run ``count`` closed-loop trajectories (or those of ``indices``) and return their
    outcomes in index order.

    Parameters
    ----------
    system : System
    noise : NoiseModel or None
        None: the noise-free closed loop (X = x).
    make_controller : callable
        A picklable factory of the controller; each worker calls it once.
    start : (n,) array
    T : int
        Horizon.
    judge : TrajectoryJudge
        How each trajectory is reduced to its outcome.
    seed : int
        Seeds every trajectory's noise (child i of ``SeedSequence(seed)``).
    count : int
        Number of trajectories.
    workers : int
        Worker processes (1: run in this process).
    keep : int
        Keep the full trajectories of the first ``keep`` indices.
    progress : bool
        Show a progress bar on stderr.
    indices : range, optional
        Run only these of the ``count`` trajectories (a shard of the Monte Carlo); each
        keeps its own seed and index, so the shards of a split together give the outcomes of
        the whole run.
    """
    global _WORKER
    inputs = (system, noise, make_controller, np.asarray(start, dtype=float), T, judge, keep)
    seeds = trajectory_seeds(seed, count)
    indices = range(count) if indices is None else indices
    if indices and (indices.start < 0 or indices.stop > count):
        raise ValueError(f"indices {indices} are not among the {count} trajectories")
    jobs = [(i, seeds[i]) for i in indices]
    bar = tqdm(total=len(jobs), desc="trajectories",
               disable=not progress or len(jobs) <= 1, unit="traj")
    outcomes: list[TrajectoryOutcome] = []
    if workers <= 1:
        previous = _WORKER
        # one BLAS thread here too, for the run only: with a second job on the other core,
        # OpenBLAS's two threads on an MPC step's small matrices took the certified
        # quadrotor's dense-QP set-up from 0.9 to 17 ms (pipeline.sim.threads)
        with threadpool_limits(limits=1):
            _init_worker(*inputs)
            try:
                for job in jobs:
                    outcomes.append(_run_index(job))
                    bar.update()
            finally:
                _WORKER = previous
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_pool_worker,
                                 initargs=inputs) as pool:
            # small chunks keep the progress bar moving; a trajectory outweighs the IPC
            chunks = max(1, min(4, len(jobs) // (8 * workers)))
            for outcome in pool.map(_run_index, jobs, chunksize=chunks):
                outcomes.append(outcome)
                bar.update()
    bar.close()
    return outcomes
