"""The closed-loop MPC task: one run of the set-erosion MPC on a scenario, with its metrics.

:func:`run_closed_loop` assembles the run (:mod:`pipeline.assemble`), checks the terminal set,
runs the Monte Carlo (:mod:`pipeline.sim.montecarlo`) and reduces it to a typed
:class:`RunSummary` (built once: the runs table is its :meth:`RunSummary.row`, and the
console prints from its fields) plus the steps and trajectories tables.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from pipeline import tubes
from pipeline.assemble import (
    Model,
    at_delta,
    build_controller_factory,
    build_model,
    gaussian_covariance,
    resolve_bound,
)
from pipeline.config import RunConfig
from pipeline.erosion import Erosion
from pipeline.errors import ParameterError
from pipeline.metric import metric_tube
from pipeline.mpc import StabiliserOnly
from pipeline.mpc.body import DeclaredBody, body_of
from pipeline.mpc.scp import tightened_path_constraints
from pipeline.provenance import git_commit, package_versions
from pipeline.scenarios import Scenario
from pipeline.sim.coverage import CHECK_DELTAS, check_coverage, coverage_frame
from pipeline.sim.montecarlo import TrajectoryJudge, TrajectoryOutcome, run_trajectories
from pipeline.sim.rollout import ClosedLoop, closed_loop
from pipeline.sim.statistics import clopper_pearson
from pipeline.systems import DeclaredSystem, PathConstraints, System
from pipeline.terminal import BallTerminal, HandoverTerminal, HoverTerminal, TerminalSet

__all__ = [
    "MPCRun",
    "MonteCarloSummary",
    "RunIdentity",
    "RunSetUp",
    "RunSummary",
    "check_terminal_set",
    "run_closed_loop",
    "set_up",
    "simulate",
    "tabulate",
    "thm2_bound",
]


@dataclass(frozen=True)
class MPCRun:
    """A closed-loop run (one trajectory or a Monte Carlo) and its tables.

    Attributes
    ----------
    loop : ClosedLoop or None
        Trajectory 0 (its steps are the steps table); None when the set-up was infeasible
        (then only ``summary`` is filled).
    tube : Tube
    erosion : Erosion
        The tube's erosion (radii in its own norm).
    summary : RunSummary
        The run's row, typed (``summary.row()`` is the runs table's one row).
    steps : pandas.DataFrame
        One row per t = 0..T of trajectory 0 (:data:`pipeline.sinks.parquet.STEPS_SCHEMA`).
    trajectories : pandas.DataFrame
        One row per trajectory (:data:`pipeline.sinks.parquet.TRAJECTORIES_SCHEMA`).
    samples : list of (T + 1, n) arrays
        Actual trajectories kept for the recording.
    stabiliser_nominal : (T + 1, n) array
        The nominal trajectory under the stabiliser alone (u = 0), for comparison.
    coverage : pandas.DataFrame or None
        The tube's coverage checks at :data:`~pipeline.sim.coverage.CHECK_DELTAS` and the
        run's δ (:data:`pipeline.sinks.parquet.COVERAGE_SCHEMA`); None without noise or
        with one trajectory.
    body_position : callable or None
        The system's map from states to where the body is (for the recording).
    body_radii : (T + 1,) array or None
        A declared body's radii ``κ r_t`` (:mod:`pipeline.mpc.body`), None for a body on
        the first two states.
    """

    loop: ClosedLoop | None
    tube: tubes.Tube
    erosion: Erosion
    summary: RunSummary
    steps: pd.DataFrame | None
    trajectories: pd.DataFrame | None
    samples: list
    stabiliser_nominal: np.ndarray | None
    coverage: pd.DataFrame | None = None
    body_position: Callable[[np.ndarray], np.ndarray] | None = None
    body_radii: np.ndarray | None = None

    @property
    def runs(self) -> pd.DataFrame:
        """The runs table's one row (:meth:`RunSummary.row`) as a frame."""
        return pd.DataFrame([self.summary.row()])


def check_terminal_set(system: System, scenario: Scenario, reach: np.ndarray,
                       samples: int = 2000, seed: int = 0,
                       erosion: Erosion | None = None) -> None:
    """Assumption 3.1: X_f lies in the eroded safe set and its terminal input keeps it.

    ``reach`` is the tube's reach in the plane at each time (``r_t`` for a ball, the disc
    around an ellipsoidal tube's shadow otherwise). For a ball X_f: it must keep
    ``max reach_t`` from every obstacle (exact for a ball tube), and states sampled in it
    (any heading) must stay in it under u = 0. For the hover set: states sampled in E(h) for
    hover points at the start and the goal must stay in E(h) under ``u_f(h)``. With the
    path constraints tightened by ``erosion``'s tube, X_f must keep them under its terminal
    input (:func:`check_terminal_path`).

    Raises
    ------
    ParameterError
        Naming the terminal field and, for the ball, the largest radius that would do.
    """
    terminal = scenario.terminal
    if isinstance(terminal, HandoverTerminal):
        return  # invariant and inside the eroded safe set by construction (checked per plan)
    rng = np.random.default_rng(seed)
    r_max = float(np.max(reach))
    if isinstance(terminal, BallTerminal):
        rho, centre = terminal.radius, terminal.center
        room = float(scenario.min_clearance(centre, r_max)[0])
        if room < terminal.reach:
            raise ParameterError("scenario.terminal.radius", rho,
                                 f"at most {max(room, 0.0):.4g}: X_f must lie in the safe set "
                                 f"eroded by the tube's reach max_t reach_t = {r_max:.4g} "
                                 "(max_t r_t for a ball tube; Assumption 3.1)")
        states = np.tile(scenario.goal, (samples, 1))
        angle = rng.uniform(0, 2 * np.pi, samples)
        radius = rho * np.sqrt(rng.uniform(0, 1, samples))
        # uniform in the disc, mapped through S⁻¹ (the identity for a ball)
        disc = np.stack([radius * np.cos(angle), radius * np.sin(angle)], -1)
        states[:, list(terminal.position)] = centre + disc @ np.linalg.inv(terminal.shape).T
        for index in system.angle_indices:  # any heading: the set holds positions only
            states[:, index] = rng.uniform(-np.pi, np.pi, samples)
        witnesses: list[np.ndarray | None] = [None]
        batches = [states]
    elif isinstance(terminal, HoverTerminal):
        hover_points = [scenario.start[:2], scenario.goal[:2]]
        witnesses, batches = list(hover_points), []
        for h in hover_points:
            # uniform on the boundary of E(h), the hardest place to stay inside
            directions = rng.standard_normal((samples, system.n))
            directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, terminal.P, directions)
                                  )[:, None] / np.sqrt(terminal.level)
            batches.append(terminal.embed @ h + directions)
    else:  # pragma: no cover - parse_scenario builds only these kinds
        raise TypeError(type(terminal))
    for witness, states in zip(witnesses, batches, strict=True):
        after = system.step(states, terminal.terminal_input(witness))
        if isinstance(terminal, BallTerminal):
            inside = terminal.inside(after)
            field, value = "scenario.terminal.radius", terminal.radius
        else:
            assert witness is not None  # a hover set's witnesses are its hover points
            inside = terminal.level_of(after, witness) <= terminal.level
            field, value = "scenario.terminal.level", terminal.level
        if not np.all(inside):
            raise ParameterError(field, value,
                                 "a set its terminal input keeps invariant (Assumption 3.1); "
                                 f"{int(np.sum(~inside))} of {inside.size} sampled states left it")
    path, bounds = (None, None) if erosion is None else tightened_path_constraints(system,
                                                                                 erosion)
    if path is not None and bounds is not None:
        check_terminal_path(terminal, path, bounds)


def check_terminal_path(terminal: TerminalSet, path: PathConstraints,
                        path_bounds: np.ndarray) -> None:
    """The terminal input keeps the path constraints everywhere in X_f, at every time.

    The fallback of Thm 1a appends the terminal input at a state of X_f, so X_f must lie in
    ``path`` (tightened by the tube: ``path_bounds``, (T + 1, R)) at every time.
    Exact by support functions: a ball ``‖p - c‖ <= ρ`` with rows on the position,
    ``sup a·p = a·c + ρ‖a‖``; the hover set's ellipsoids ``(x - ĥ)ᵀP(x - ĥ) <= c`` with rows
    off the position (where ĥ is 0), ``sup a·x = sqrt(c aᵀP⁻¹a)``, for every hover point.

    Raises
    ------
    ParameterError
        Naming the terminal set's size field.
    """
    G, position = path.G, list(terminal.position)
    limit = path_bounds.min(axis=0)
    if isinstance(terminal, BallTerminal):
        if np.any(np.delete(G, position, axis=1) != 0):
            raise ParameterError("scenario.terminal.kind", terminal.kind,
                                 f"a terminal set that can be checked against '{path.label}': "
                                 "a ball or ellipsoid bounds the position only, and a row "
                                 "bounds another state")
        a = G[:, position]
        worst = (a @ terminal.center + terminal.support(a)
                 + path.H @ terminal.terminal_input(None))
        field, value = "scenario.terminal.radius", terminal.radius
    elif isinstance(terminal, HoverTerminal):
        if np.any(G[:, position] != 0) or np.any(path.H != 0):
            bounded = [position[i] for i in np.flatnonzero(G[:, position].any(axis=0))]
            raise ParameterError("scenario.terminal.kind", "hover",
                                 f"a terminal set that can be checked against '{path.label}': "
                                 "the hover set's hover points range over the positions, so "
                                 "its rows must be off the position (here a row bounds "
                                 f"position state {bounded} or an input)")
        worst = np.sqrt(terminal.level * np.einsum("ri,ij,rj->r", G, np.linalg.inv(terminal.P),
                                                   G))
        field, value = "scenario.terminal.level", terminal.level
    else:
        raise TypeError(f"no path check for a {type(terminal).__name__} terminal set")
    excess = float(np.max(worst - limit))
    if excess > 0:
        raise ParameterError(field, value,
                             f"a terminal set inside '{path.label}' at every time, shrunk by "
                             f"the tube (the worst row exceeds its bound by {excess:.3g})")


@dataclass(frozen=True)
class RunIdentity:
    """What a run was: its configuration's key facts, the resolved bound and provenance."""

    system: str
    scenario: str
    bound: str
    controller: str
    delta: float
    T: int
    seed: int
    L: float
    lipschitz_source: str
    sigma: float
    noise: str
    noise_source: str
    d_min: float
    horizon: int
    solver: str
    trajectory_level: bool
    max_radius: float
    max_reach: float
    metric_condition: float
    metric_samples: int
    git_commit: str
    package_versions: str
    obstacles: str
    setup_error: str = ""
    #: The job: "ok", or a failure kept local to its row ("invalid_config", "error").
    status: str = "ok"
    error: str = ""
    config_hash: str = ""
    overrides: str = ""


@dataclass(frozen=True)
class MonteCarloSummary:
    """What the run's trajectories measured (each one a :class:`TrajectoryOutcome`)."""

    n_trajectories: int
    #: every constraint kept: the obstacles and the system's path constraints
    safety_rate: float
    safety_ci_low: float
    safety_ci_high: float
    #: each kind separately: obstacles only, path constraints (state box, input rows) only
    obstacle_safety_rate: float
    path_safety_rate: float
    path_max_excess: float
    target_safety: float
    #: With zero failures in N, the one-sided 95% bound 0.05^(1/N) is all N can confirm.
    confirmable_delta: float
    coverage_rate: float
    coverage_ci_low: float
    coverage_ci_high: float
    coverage_position_rate: float
    #: Thm 1: every trajectory's first step found a verified plan (the shifted plan then
    #: keeps every later step feasible; fallbacks are solver misses, counted below).
    feasible: bool
    feasible_rate: float
    #: No fallback at any step of any trajectory (the solver solved every step).
    feasible_every_step: bool
    fallback_count: int
    no_plan_count: int
    min_clearance_actual: float
    min_clearance_nominal_inflated: float
    stabiliser_min_clearance_inflated: float
    terminal_reached: bool
    total_cost: float
    nominal_total_cost: float
    deterministic_cost: float
    deterministic_stage_cost: list | None
    cost_gap: float
    thm2_bound: float
    solve_time_median: float
    solve_time_p90: float
    step_time_median: float
    step_time_p90: float
    lipschitz_checked_steps: int
    lipschitz_exceeded_fraction: float
    lipschitz_max_visited_ratio: float
    exactness_max_residual: float
    region_max_excess: float


#: The runs row of a run whose set-up failed (nothing measured: infeasible).
_SETUP_FAILED = {"n_trajectories": 0, "feasible": False, "feasible_every_step": False,
                 "feasible_rate": 0.0,
                 "fallback_count": 0, "no_plan_count": 0, "terminal_reached": False}


@dataclass(frozen=True)
class RunSummary:
    """One run, typed: its identity, what it measured (None if the set-up failed) and its
    flattened config."""

    identity: RunIdentity
    measured: MonteCarloSummary | None
    #: The resolved config flattened to dotted keys (``cfg.<key>`` columns, JSON values).
    config: Mapping[str, Any] = field(default_factory=dict)

    @property
    def infeasible_setup(self) -> bool:
        """True if no MPC could be set up (the row says why in ``setup_error``)."""
        return self.measured is None

    def with_job(self, job: Mapping[str, str]) -> RunSummary:
        """This summary with the job's ``config_hash`` and ``overrides`` filled in."""
        identity = replace(self.identity,
                           config_hash=job.get("config_hash", self.identity.config_hash),
                           overrides=job.get("overrides", self.identity.overrides))
        return RunSummary(identity=identity, measured=self.measured,
                          config=self.config)

    def row(self) -> dict[str, Any]:
        """The runs table's row: identity, measurements and ``cfg.*`` columns."""
        row = dict(vars(self.identity))
        row.update({f"cfg.{key}": json.dumps(value)
                    for key, value in sorted(self.config.items())})
        row.update(vars(self.measured) if self.measured is not None else _SETUP_FAILED)
        return row


def run_closed_loop(cfg: RunConfig, flat_config: Mapping[str, Any],
                    progress: bool = False) -> MPCRun:
    """Run the configured closed loop (``sim.n_trajectories`` seeded trajectories) and tabulate.

    Parameters
    ----------
    cfg : RunConfig
        A validated config with task ``mpc``.
    flat_config : mapping
        The resolved config flattened to dotted keys (stored with the run).
    progress : bool
        Show a progress bar for a Monte Carlo.
    """
    if cfg.shards > 1:
        raise ValueError("sim.shards > 1 splits the Monte Carlo into jobs: a shard runs with "
                         "pipeline.tasks.shards.run_shard and the shards merge into the run")
    setup = set_up(cfg, flat_config)
    if isinstance(setup, MPCRun):
        return setup
    return tabulate(cfg, flat_config, simulate(cfg, setup, progress=progress), setup)


@dataclass(frozen=True)
class RunSetUp:
    """A run's assembled parts (what simulating and tabulating both need)."""

    model: Model
    erosion: Erosion
    identity: RunIdentity


def check_body(system: System, scenario: Scenario, tube: tubes.Tube,
               region: tuple[Sequence[float], Sequence[float]], *, seed: int,
               samples: int = 2000) -> None:
    """Refuse a body the MPC would not protect.

    A declared ``system.body`` is what the MPC keeps clear (:mod:`pipeline.mpc.body`). For a
    hand-written system the convex restriction keeps the first two states clear of the
    inflated obstacles, and the safety verdict judges ``system.body_position``. The two
    agree only where the body lies within the tube's margin of those states (the look-ahead
    unicycle's body is ℓ from q, and its tube adds ℓ). Checked on the start, the goal and
    states sampled in the Lipschitz region.

    Raises
    ------
    ParameterError
        ``system.body``, with the largest distance found and the margin.
    """
    if isinstance(system, DeclaredSystem) and system.body_declared:
        return  # the MPC keeps a declared body itself clear (pipeline/mpc/body.py)
    low, high = (np.asarray(v, dtype=float) for v in region)
    rng = np.random.default_rng(seed)
    states = np.vstack([scenario.start, scenario.goal,
                        rng.uniform(np.where(np.isfinite(low), low, -1.0),
                                    np.where(np.isfinite(high), high, 1.0),
                                    (samples, system.n))])
    gap = float(np.max(np.linalg.norm(system.body_position(states) - states[:, :2], axis=1)))
    if gap > tube.margin + 1e-9:
        raise ParameterError("system.body", f"up to {gap:.4g} from the first two states",
                             f"a body the MPC protects: the first two states (the point it "
                             f"keeps clear of the obstacles), or within the tube's margin "
                             f"{tube.margin:.4g} of them (declare the body's coordinates as "
                             f"the first two states)")


def set_up(cfg: RunConfig, flat_config: Mapping[str, Any]) -> RunSetUp | MPCRun:
    """Assemble the run and check its terminal set; a recorded set-up failure is returned as
    the finished :class:`MPCRun` (nothing to simulate)."""
    model = build_model(cfg)
    erosion = model.erosion
    identity = _identity(cfg, model, erosion)
    if cfg.controller != "stabiliser":
        check_body(model.system, cfg.closed_loop_scenario, model.tube,
                   (cfg.system.lipschitz_low, cfg.system.lipschitz_high), seed=cfg.seed)
    try:
        if cfg.controller != "stabiliser":  # u = 0 alone needs no terminal set
            # an ellipsoidal tube's shadows lie in discs of radius reach_t (on the safe side)
            check_terminal_set(model.system, cfg.closed_loop_scenario, erosion.reach, seed=cfg.seed,
                               erosion=erosion)
    except ParameterError as error:
        if not cfg.record_setup_errors:
            raise
        # the eroded safe set leaves no room for X_f: no MPC of this tube can be set up
        summary = RunSummary(replace(identity, setup_error=str(error)), None, flat_config)
        return MPCRun(loop=None, tube=model.tube, erosion=erosion, summary=summary,
                      steps=None, trajectories=None, samples=[], stabiliser_nominal=None)
    return RunSetUp(model, erosion, identity)


def simulate(cfg: RunConfig, setup: RunSetUp, *,
             progress: bool = False) -> list[TrajectoryOutcome]:
    """The outcomes of this job's trajectories: all of them, or its shard's
    (:attr:`RunConfig.shard_indices`)."""
    model = setup.model
    judge = TrajectoryJudge(model.system, cfg.closed_loop_scenario, cfg.mpc_settings.cost,
                            setup.erosion, model.L)
    return run_trajectories(model.system, model.noise if cfg.noisy else None,
                            build_controller_factory(cfg, model, setup.erosion),
                            cfg.closed_loop_scenario.start, cfg.T, judge, seed=cfg.seed,
                            count=cfg.n_trajectories, workers=cfg.workers,
                            keep=cfg.record_trajectories, progress=progress,
                            indices=cfg.shard_indices)


def tabulate(cfg: RunConfig, flat_config: Mapping[str, Any],
             outcomes: list[TrajectoryOutcome], setup: RunSetUp | None = None) -> MPCRun:
    """The run of ``cfg`` from the outcomes of all its trajectories (in index order): its
    summary and tables, as one process running them all would give."""
    prepared = setup if setup is not None else set_up(cfg, flat_config)
    if isinstance(prepared, MPCRun):
        return prepared
    setup = prepared
    if [o.index for o in outcomes] != list(range(cfg.n_trajectories)):
        raise ValueError(f"tabulate needs the outcomes of trajectories 0..{cfg.n_trajectories - 1}"
                         f" in order, got {len(outcomes)}")
    model, erosion, scenario = setup.model, setup.erosion, cfg.closed_loop_scenario
    system = model.system
    make_controller = build_controller_factory(cfg, model, erosion)
    judge = TrajectoryJudge(system, scenario, cfg.mpc_settings.cost, erosion, model.L)
    deterministic = None
    if cfg.n_trajectories > 1 and cfg.noisy:  # the noise-free closed loop, for the costs
        free = closed_loop(system, make_controller(), None, scenario.start, cfg.T,
                           np.random.default_rng(0))
        deterministic = judge.outcome(0, free, keep=False)
    loop = outcomes[0].loop
    # the nominal under u = 0 is noise-free: the same closed loop, stabiliser alone
    stabiliser = closed_loop(system, StabiliserOnly(system), None, scenario.start, cfg.T,
                             np.random.default_rng(0)).x
    summary = RunSummary(setup.identity, _measured(cfg, model, erosion, outcomes, stabiliser,
                                                   deterministic), flat_config)
    return MPCRun(loop=loop, tube=model.tube, erosion=erosion, summary=summary,
                  steps=_steps_table(cfg, system, scenario, erosion, outcomes[0]),
                  trajectories=_trajectories_table(outcomes),
                  samples=[o.loop.X for o in outcomes if o.loop is not None],
                  stabiliser_nominal=stabiliser,
                  coverage=_coverage(cfg, model, outcomes) if cfg.noisy else None,
                  body_position=system.body_position,
                  body_radii=_body_radii(system, erosion))


def _body_radii(system: System, erosion: Erosion) -> np.ndarray | None:
    """A declared body's radii ``κ r_t`` (None: the body is the first two states)."""
    body = body_of(system, erosion)
    return body.erosion.radii if isinstance(body, DeclaredBody) else None


def thm2_bound(L: float, sigma: float, n: int, T: int, lipschitz_cost: float) -> float:
    """Thm 2: ``J(X,u) - J̃(x,u) <= Σ_{t=0}^{T} sqrt(n L_c² σ² (L^{2t} - 1)/(L² - 1))``."""
    return float(np.sum(np.sqrt(n * lipschitz_cost**2 * sigma**2
                                * tubes.geometric_sum(L * L, np.arange(T + 1)))))


def _coverage(cfg: RunConfig, model: Model, outcomes: list[TrajectoryOutcome]
              ) -> pd.DataFrame | None:
    """The run's tube checked against its error paths at CHECK_DELTAS and the run's δ.

    The tube holds for any shared input, so the same paths test it at every δ; the tube at
    another δ is the run's bound resolved there (a metric tube keeps the run's metric, whose
    norm the paths are measured in).
    """
    if len(outcomes) < 2:
        return None
    errors = np.stack([o.error_path for o in outcomes])
    # an estimated or certified L is the run's (the same number at every δ)
    reused = cfg.lipschitz in ("estimated", "certified")
    fixed = replace(cfg, lipschitz=model.L) if reused else cfg
    checks = []
    for delta in sorted({*CHECK_DELTAS, cfg.delta}, reverse=True):
        if model.metric is not None:
            options = {k: v for k, v in cfg.bound.options.items() if k in ("eps", "dt")}
            tube = metric_tube(model.metric, model.noise.sigma, model.system.n, cfg.T, delta,
                               **options)
        else:
            tube = resolve_bound(at_delta(fixed, delta), model.system, model.noise.sigma,
                                 gaussian_covariance(model.noise)).tube
        checks.append(check_coverage(errors, tube, cfg.bound.name))
    return coverage_frame(checks)


def _thm2(cfg: RunConfig, model: Model) -> float:
    """Thm 2's bound for the run; with an exact error model, for its tracked error (whose
    noise is σ_q in n_q dimensions) plus the drift of the noise's bias."""
    system = model.system
    lipschitz_cost = cfg.mpc_settings.cost.state_lipschitz(system.n)
    exact = system.error_model(model.noise.sigma)
    if exact is None:
        return thm2_bound(model.L, model.noise.sigma, system.n, cfg.T, lipschitz_cost)
    drift = exact.bias * tubes.geometric_sum(exact.L, np.arange(cfg.T + 1))
    return (thm2_bound(exact.L, exact.sigma, exact.n, cfg.T, lipschitz_cost)
            + float(lipschitz_cost * drift.sum()))


#: trajectories.parquet column -> TrajectoryOutcome attribute
_TRAJECTORY_COLUMNS = {
    "trajectory": "index", "safe": "safe", "obstacle_safe": "obstacle_safe",
    "path_safe": "path_safe", "path_excess": "path_excess", "covered": "covered",
    "covered_position": "covered_position", "feasible": "feasible",
    "solved_every_step": "solved_every_step",
    "terminal_reached": "terminal_reached", "min_clearance": "min_clearance",
    "nominal_min_clearance_inflated": "nominal_min_clearance",
    "fallback_count": "fallback_count", "no_plan_count": "no_plan_count", "cost": "cost",
    "nominal_cost": "nominal_cost", "stage_cost": "stage_cost",
    "lipschitz_checked": "lipschitz_checked", "lipschitz_exceeded": "lipschitz_exceeded",
    "lipschitz_max_ratio": "lipschitz_max_ratio",
    "exactness_residual": "exactness_residual",
    "region_excess": "region_excess",
}


def _trajectories_table(outcomes: list[TrajectoryOutcome]) -> pd.DataFrame:
    frame = pd.DataFrame({column: [getattr(o, attr) for o in outcomes]
                          for column, attr in _TRAJECTORY_COLUMNS.items()})
    frame["solve_time_median"] = [float(np.median(o.solve_times)) for o in outcomes]
    # positions thinned to at most ~500 points, so long runs stay small on disk
    frame["positions"] = [list(o.positions) for o in outcomes]
    return frame


def _steps_table(cfg: RunConfig, system: System, scenario: Scenario, erosion: Erosion,
                 outcome: TrajectoryOutcome) -> pd.DataFrame:
    T, loop = cfg.T, outcome.loop
    if loop is None:
        raise ValueError(f"trajectory {outcome.index} was not kept: it has no steps table")
    steps = loop.steps
    pad = [None]
    return pd.DataFrame({
        "t": np.arange(T + 1),
        "X": list(loop.X),
        "x": list(loop.x),
        "u": [*list(loop.u), None],
        "r_t": erosion.radii,
        "status": [str(s.status) for s in steps] + ["final"],
        "solver_status": [str(s.solver_status) for s in steps] + pad,
        "scp_iterations": [s.iterations for s in steps] + [0],
        "horizon": [s.horizon for s in steps] + [0],
        "solve_time": [s.solve_time for s in steps] + [np.nan],
        "wall_time": [s.wall_time for s in steps] + [np.nan],
        "objective": [s.objective for s in steps] + [np.nan],
        "stage_cost": outcome.stage_cost,
        "nominal_stage_cost": outcome.nominal_stage_cost,
        "clearance_actual": scenario.min_clearance(system.body_position(loop.X)),
        "clearance_nominal_inflated": body_of(system, erosion).clearance(
            scenario.obstacles, loop.x, np.arange(T + 1)),
        "plan_clearance": [s.plan_clearance for s in steps] + [np.nan],
    })


def _identity(cfg: RunConfig, model: Model, erosion: Erosion) -> RunIdentity:
    scenario, tube = cfg.closed_loop_scenario, model.tube
    return RunIdentity(
        system=cfg.system.name, scenario=scenario.name, bound=cfg.bound.name,
        controller=cfg.controller, delta=cfg.delta, T=cfg.T, seed=cfg.seed,
        L=model.L, lipschitz_source=model.lipschitz_source, sigma=model.noise.sigma,
        noise=model.noise.describe() if cfg.noisy else "none",
        noise_source=model.noise_source,
        d_min=scenario.d_min if scenario.d_min is not None else np.nan,
        horizon=cfg.mpc_settings.horizon, solver=cfg.mpc_settings.solver,
        trajectory_level=tube.trajectory_level, max_radius=tube.max_radius,
        max_reach=float(np.max(body_of(model.system, erosion).reach)),
        metric_condition=model.metric.condition if model.metric else np.nan,
        metric_samples=model.metric.samples if model.metric else 0,
        git_commit=git_commit(),
        package_versions=json.dumps(package_versions(), sort_keys=True),
        obstacles=json.dumps(scenario.obstacle_configs()))


def _measured(cfg: RunConfig, model: Model, erosion: Erosion,
              outcomes: list[TrajectoryOutcome], stabiliser: np.ndarray,
              deterministic: TrajectoryOutcome | None) -> MonteCarloSummary:
    scenario = cfg.closed_loop_scenario
    N = len(outcomes)
    solve = np.concatenate([o.solve_times for o in outcomes])
    walls = np.concatenate([o.step_times for o in outcomes])
    safe = sum(o.safe for o in outcomes)
    covered = sum(o.covered for o in outcomes)
    safety_low, safety_high = clopper_pearson(safe, N)
    coverage_low, coverage_high = clopper_pearson(covered, N)
    costs = np.array([o.cost for o in outcomes])
    nominal_costs = np.array([o.nominal_cost for o in outcomes])
    # the tube's Lipschitz assumption, checked on the pairs (X_t, x_t) the runs visited
    checked = sum(o.lipschitz_checked for o in outcomes)
    ratios = [o.lipschitz_max_ratio for o in outcomes if o.lipschitz_checked]
    return MonteCarloSummary(
        n_trajectories=N,
        safety_rate=safe / N, safety_ci_low=safety_low, safety_ci_high=safety_high,
        obstacle_safety_rate=sum(o.obstacle_safe for o in outcomes) / N,
        path_safety_rate=sum(o.path_safe for o in outcomes) / N,
        path_max_excess=float(max(o.path_excess for o in outcomes)),
        target_safety=1.0 - cfg.delta,
        confirmable_delta=1.0 - 0.05 ** (1.0 / N),
        coverage_rate=covered / N, coverage_ci_low=coverage_low,
        coverage_ci_high=coverage_high,
        coverage_position_rate=sum(o.covered_position for o in outcomes) / N,
        feasible=all(o.feasible for o in outcomes),
        feasible_rate=sum(o.feasible for o in outcomes) / N,
        feasible_every_step=all(o.solved_every_step for o in outcomes),
        fallback_count=int(sum(o.fallback_count for o in outcomes)),
        no_plan_count=int(sum(o.no_plan_count for o in outcomes)),
        min_clearance_actual=float(min(o.min_clearance for o in outcomes)),
        min_clearance_nominal_inflated=float(min(o.nominal_min_clearance for o in outcomes)),
        stabiliser_min_clearance_inflated=float(np.min(body_of(model.system, erosion).clearance(
            scenario.obstacles, stabiliser, np.arange(cfg.T + 1)))),
        terminal_reached=all(o.terminal_reached for o in outcomes),
        total_cost=float(costs.mean()), nominal_total_cost=float(nominal_costs.mean()),
        deterministic_cost=deterministic.cost if deterministic else np.nan,
        deterministic_stage_cost=(list(deterministic.stage_cost) if deterministic else None),
        cost_gap=float(np.mean(costs - nominal_costs)),
        thm2_bound=_thm2(cfg, model),
        solve_time_median=float(np.median(solve)),
        solve_time_p90=float(np.quantile(solve, 0.9)),
        step_time_median=float(np.median(walls)),
        step_time_p90=float(np.quantile(walls, 0.9)),
        lipschitz_checked_steps=int(checked),
        lipschitz_exceeded_fraction=(sum(o.lipschitz_exceeded for o in outcomes) / checked
                                     if checked else np.nan),
        lipschitz_max_visited_ratio=float(max(ratios)) if ratios else np.nan,
        exactness_max_residual=float(np.max([o.exactness_residual for o in outcomes])),
        region_max_excess=float(np.max([o.region_excess for o in outcomes])))
