"""The closed-loop MPC task: one run of the set-erosion MPC on a scenario, with its metrics."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline import tubes
from pipeline.config import RunConfig, build_model
from pipeline.errors import ParameterError
from pipeline.mpc import SetErosionMPC, StepStatus
from pipeline.provenance import git_commit, package_versions
from pipeline.scenarios import Scenario
from pipeline.simulate import ClosedLoop, closed_loop
from pipeline.systems import System
from pipeline.terminal import BallTerminal, HoverTerminal

__all__ = ["MPCRun", "check_terminal_set", "run_closed_loop"]


@dataclass(frozen=True)
class MPCRun:
    """A closed-loop run and its tables.

    Attributes
    ----------
    loop : ClosedLoop
    tube : Tube
    runs : pandas.DataFrame
        One row (:data:`pipeline.sinks.parquet.RUNS_SCHEMA`).
    steps : pandas.DataFrame
        One row per t = 0..T (:data:`pipeline.sinks.parquet.STEPS_SCHEMA`).
    stabiliser_nominal : (T + 1, n) array
        The nominal trajectory under the stabiliser alone (u = 0), for comparison.
    """

    loop: ClosedLoop
    tube: tubes.Tube
    runs: pd.DataFrame
    steps: pd.DataFrame
    stabiliser_nominal: np.ndarray


def check_terminal_set(system: System, scenario: Scenario, radii: np.ndarray,
                       samples: int = 2000, seed: int = 0) -> None:
    """Assumption 3.1: X_f lies in the eroded safe set and its terminal input keeps it.

    For a ball: it must keep ``max r_t`` from every obstacle (exact), and states sampled in it
    (any heading) must stay in it under u = 0. For the hover set: states sampled in E(h) for
    hover points at the start and the goal must stay in E(h) under ``u_f(h)``.

    Raises
    ------
    ParameterError
        Naming the terminal field and, for the ball, the largest radius that would do.
    """
    terminal = scenario.terminal
    rng = np.random.default_rng(seed)
    r_max = float(np.max(radii))
    if isinstance(terminal, BallTerminal):
        rho, centre = terminal.radius, terminal.center
        room = float(scenario.min_clearance(centre, r_max)[0])
        if room < rho:
            raise ParameterError("scenario.terminal.radius", rho,
                                 f"at most {max(room, 0.0):.4g}: X_f must lie in the safe set "
                                 f"eroded by max r_t = {r_max:.4g} (Assumption 3.1)")
        states = np.tile(scenario.goal, (samples, 1))
        angle = rng.uniform(0, 2 * np.pi, samples)
        radius = rho * np.sqrt(rng.uniform(0, 1, samples))
        states[:, 0] = centre[0] + radius * np.cos(angle)
        states[:, 1] = centre[1] + radius * np.sin(angle)
        if system.name == "unicycle":
            states[:, 2] = rng.uniform(-np.pi, np.pi, samples)
        witnesses = [None]
        batches = [states]
    elif isinstance(terminal, HoverTerminal):
        witnesses = [scenario.start[:2], scenario.goal[:2]]
        batches = []
        for h in witnesses:
            # uniform on the boundary of E(h), the hardest place to stay inside
            directions = rng.standard_normal((samples, system.n))
            directions /= np.sqrt(np.einsum("ij,jk,ik->i", directions, terminal.P, directions)
                                  )[:, None] / np.sqrt(terminal.level)
            batches.append(terminal.embed @ h + directions)
    else:  # pragma: no cover - parse_scenario builds only these kinds
        raise TypeError(type(terminal))
    for witness, states in zip(witnesses, batches, strict=True):
        after = system.step(states, terminal.terminal_input(witness))
        if witness is None:
            inside = terminal.inside(after)
            field, value = "scenario.terminal.radius", terminal.radius
        else:
            inside = terminal.level_of(after, witness) <= terminal.level
            field, value = "scenario.terminal.level", terminal.level
        if not np.all(inside):
            raise ParameterError(field, value,
                                 "a set its terminal input keeps invariant (Assumption 3.1); "
                                 f"{int(np.sum(~inside))} of {inside.size} sampled states left it")


def _stabiliser_nominal(system: System, x0: np.ndarray, T: int) -> np.ndarray:
    states = np.empty((T + 1, system.n))
    states[0] = x0
    for t in range(T):
        states[t + 1] = system.step(states[t], np.zeros(system.p))
    return states


def run_closed_loop(cfg: RunConfig, flat_config: dict) -> MPCRun:
    """Run the configured closed loop once (seeded) and tabulate it.

    Parameters
    ----------
    cfg : RunConfig
        A validated config with task ``mpc``.
    flat_config : dict
        The resolved config flattened to dotted keys (stored with the run).
    """
    model = build_model(cfg)
    system, noise, L, source = model.system, model.noise, model.L, model.lipschitz_source
    tube = tubes.compute(cfg.bound.name, L=L, sigma=noise.sigma, n=system.n, T=cfg.T,
                         delta=cfg.delta, **cfg.bound.options())
    scenario = cfg.scenario
    check_terminal_set(system, scenario, tube.radii, seed=cfg.seed)
    controller = SetErosionMPC(system, scenario, tube.radii, cfg.mpc)
    rng = np.random.default_rng(cfg.seed)
    loop = closed_loop(system, controller, noise if cfg.noisy else None, scenario.start, cfg.T,
                       rng)
    stabiliser = _stabiliser_nominal(system, scenario.start, cfg.T)
    steps = _steps_table(cfg, scenario, tube.radii, loop)
    runs = _runs_row(cfg, flat_config, scenario, tube, loop, steps, stabiliser, L, source,
                     noise.sigma, noise.describe(), model.noise_source)
    return MPCRun(loop=loop, tube=tube, runs=runs, steps=steps, stabiliser_nominal=stabiliser)


def _steps_table(cfg: RunConfig, scenario: Scenario, radii: np.ndarray,
                 loop: ClosedLoop) -> pd.DataFrame:
    T = cfg.T
    goal = scenario.goal
    cost = cfg.mpc.cost
    stage = np.append(cost.stage(loop.X[:T], loop.u, goal), cost.terminal(loop.X[T], goal))
    nominal_stage = np.append(cost.stage(loop.x[:T], loop.u, goal),
                              cost.terminal(loop.x[T], goal))
    steps = loop.steps
    pad = [None]
    return pd.DataFrame({
        "t": np.arange(T + 1),
        "X": list(loop.X),
        "x": list(loop.x),
        "u": [*list(loop.u), None],
        "r_t": radii,
        "status": [s.status for s in steps] + ["final"],
        "solver_status": [s.solver_status for s in steps] + pad,
        "scp_iterations": [s.iterations for s in steps] + [0],
        "horizon": [s.horizon for s in steps] + [0],
        "solve_time": [s.solve_time for s in steps] + [np.nan],
        "wall_time": [s.wall_time for s in steps] + [np.nan],
        "objective": [s.objective for s in steps] + [np.nan],
        "stage_cost": stage,
        "nominal_stage_cost": nominal_stage,
        "clearance_actual": scenario.min_clearance(loop.X[:, :2]),
        "clearance_nominal_inflated": scenario.min_clearance(loop.x[:, :2], radii),
        "plan_clearance": [s.plan_clearance for s in steps] + [np.nan],
    })


def _runs_row(cfg: RunConfig, flat_config: dict, scenario: Scenario, tube: tubes.Tube,
              loop: ClosedLoop, steps: pd.DataFrame, stabiliser: np.ndarray, L: float,
              source: str, sigma: float, noise: str, noise_source: str) -> pd.DataFrame:
    statuses = steps["status"].iloc[:-1]
    timings = steps["solve_time"].iloc[:-1].to_numpy()
    walls = steps["wall_time"].iloc[:-1].to_numpy()
    row = {
        "system": cfg.system.name, "scenario": scenario.name, "bound": cfg.bound.name,
        "delta": cfg.delta, "T": cfg.T, "seed": cfg.seed, "L": L, "lipschitz_source": source,
        "sigma": sigma, "noise": noise if cfg.noisy else "none", "noise_source": noise_source,
        "d_min": scenario.d_min if scenario.d_min is not None else np.nan,
        "horizon": cfg.mpc.horizon, "solver": cfg.mpc.solver,
        "trajectory_level": tube.trajectory_level, "max_radius": tube.max_radius,
        "feasible_every_step": bool((statuses == StepStatus.SOLVED).all()),
        "fallback_count": int((statuses == StepStatus.FALLBACK).sum()),
        "no_plan_count": int((statuses == StepStatus.NO_PLAN).sum()),
        "min_clearance_actual": float(steps["clearance_actual"].min()),
        "min_clearance_nominal_inflated": float(steps["clearance_nominal_inflated"].min()),
        "stabiliser_min_clearance_inflated": float(
            np.min(scenario.min_clearance(stabiliser[:, :2], tube.radii))),
        "terminal_reached": bool(scenario.terminal.contains(
            loop.x[-1], loop.steps[-1].witness, tube.max_radius, 1e-6)),
        "total_cost": float(steps["stage_cost"].sum()),
        "nominal_total_cost": float(steps["nominal_stage_cost"].sum()),
        "solve_time_median": float(np.median(timings)),
        "solve_time_p90": float(np.quantile(timings, 0.9)),
        "step_time_median": float(np.median(walls)),
        "step_time_p90": float(np.quantile(walls, 0.9)),
        "scp_iterations_mean": float(steps["scp_iterations"].iloc[:-1].mean()),
        "git_commit": git_commit(),
        "package_versions": json.dumps(package_versions(), sort_keys=True),
        "obstacles": json.dumps(scenario.obstacle_configs()),
    }
    row.update({f"cfg.{key}": json.dumps(value) for key, value in sorted(flat_config.items())})
    return pd.DataFrame([row])
