"""What a closed-loop MPC run leaves behind: its tables, its recording and its console summary.

Used by the entry point for a run and by the merge of a split Monte Carlo
(:mod:`pipeline.tasks.shards`), so a merged run writes exactly what a single one does.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config import RunConfig
from pipeline.sinks.parquet import (
    COVERAGE_SCHEMA,
    STEPS_SCHEMA,
    TRAJECTORIES_SCHEMA,
    runs_schema,
    write_table,
)
from pipeline.sinks.rerun import log_closed_loop
from pipeline.tasks.closed_loop import MPCRun, RunSummary

__all__ = ["print_coverage", "print_summary", "write_mpc_run"]


def write_mpc_run(cfg: RunConfig, result: MPCRun, job: Mapping[str, str],
                  out_dir: Path) -> list[Path]:
    """Write runs.parquet, steps.parquet, trajectories.parquet and recording.rrd; print the
    summary. ``job`` gives the row's ``config_hash`` and ``overrides``."""
    summary = result.summary.with_job(job)  # config hash and overrides of the job
    runs = pd.DataFrame([summary.row()])
    if result.loop is None:  # recorded set-up failure (feasibility sweeps)
        path = write_table(runs, out_dir / "runs.parquet", runs_schema(runs), allow_missing=True)
        print(f"infeasible: {summary.identity.setup_error}")
        print(f"wrote {path}")
        return [path]
    steps, trajectories = result.steps, result.trajectories
    if steps is None or trajectories is None:
        raise ValueError("a measured closed-loop run has its steps and trajectories")
    written = [
        write_table(runs, out_dir / "runs.parquet", runs_schema(runs)),
        write_table(steps, out_dir / "steps.parquet", STEPS_SCHEMA),
        write_table(trajectories, out_dir / "trajectories.parquet", TRAJECTORIES_SCHEMA),
    ]
    if result.coverage is not None and len(result.coverage):
        written.append(write_table(result.coverage, out_dir / "coverage.parquet",
                                   COVERAGE_SCHEMA))
    written.append(log_closed_loop(
        out_dir / "recording.rrd", scenario=cfg.closed_loop_scenario, radii=result.tube.radii,
        weight=result.tube.weight, margin=result.tube.margin,
        body_position=result.body_position, body_radii=result.body_radii,
        X=result.loop.X, x=result.loop.x, steps=result.loop.steps,
        stage_cost=steps["stage_cost"].to_numpy(),
        clearance_actual=steps["clearance_actual"].to_numpy(),
        clearance_nominal=steps["clearance_nominal_inflated"].to_numpy(),
        stabiliser_nominal=result.stabiliser_nominal, samples=result.samples[1:],
        name=f"{cfg.closed_loop_scenario.name} {cfg.bound.name} δ={cfg.delta:g} seed={cfg.seed}"))
    print_summary(summary)
    print_coverage(result.coverage)
    for path in written:
        print(f"wrote {path}")
    print(f"view it: rerun {written[-1]}")
    return written


#: bounds that measure the tube in a contraction metric, where a system whose Euclidean L is
#: at least 1 may still contract
METRIC_BOUNDS = ("shaped", "liu_metric", "liu_certified", "shaped_certified")


def growth_hint(L: float, bound: str) -> str:
    """One line saying that a tube grows, and what could help (empty if it does not)."""
    if not L >= 1.0:
        return ""
    others = [b for b in METRIC_BOUNDS if b != bound]
    return (f"the tube grows like L^t (L = {L:.4g} >= 1 in its norm): nothing contracts the "
            f"error; a contraction metric may ({', '.join('bound=' + b for b in others)}), "
            "or a stabiliser that contracts it (docs/bounds.md)")


def print_summary(summary: RunSummary) -> None:
    """The console summary of a closed-loop run (from its typed summary)."""
    run, m = summary.identity, summary.measured
    if m is None:
        print(f"{run.scenario} ({run.system}): infeasible: {run.setup_error}")
        return
    print(f"{run.scenario} ({run.system}, {run.controller}), bound {run.bound} at "
          f"δ = {run.delta:g}: max r_t = {run.max_radius:.4g} (reach in the plane "
          f"{run.max_reach:.4g}), L = {run.L:.4g} "
          f"[{run.lipschitz_source}], noise {run.noise}")
    hint = growth_hint(run.L, run.bound)
    if hint:
        print(f"  {hint}")
    if m.n_trajectories > 1:
        print(f"  {m.n_trajectories} trajectories: safe {m.safety_rate:.4f} "
              f"(obstacles {m.obstacle_safety_rate:.4f}, path constraints "
              f"{m.path_safety_rate:.4f}; "
              f"95% CI {m.safety_ci_low:.4f}-{m.safety_ci_high:.4f}; target 1 - δ = "
              f"{m.target_safety:.4g}; this N confirms δ >= {m.confirmable_delta:.2g} "
              f"at best), tube held {m.coverage_rate:.4f} (95% CI "
              f"{m.coverage_ci_low:.4f}-{m.coverage_ci_high:.4f}; in position "
              f"{m.coverage_position_rate:.4f})")
        print(f"  mean cost {m.total_cost:.4g}, noise-free closed loop "
              f"{m.deterministic_cost:.4g}, gap J(X,u) - J̃(x,u) = {m.cost_gap:.4g} "
              f"(Thm 2 bound {m.thm2_bound:.4g})")
    if m.lipschitz_checked_steps:
        verdict = ("the tube's assumption does not hold on the visited region"
                   if m.lipschitz_exceeded_fraction > 0 else "within L everywhere visited")
        print(f"  Lipschitz check: the one-step ratio ‖f(X,u) - f(x,u)‖/‖X - x‖ exceeded "
              f"L = {run.L:.4g} at {m.lipschitz_exceeded_fraction:.1%} of "
              f"{m.lipschitz_checked_steps} visited steps (max "
              f"{m.lipschitz_max_visited_ratio:.3g}): {verdict}")
    if not np.isnan(m.exactness_max_residual):
        verdict = ("the error stayed exactly linear at every visited step"
                   if m.exactness_max_residual <= 1e-9 else
                   "the model's inversion saturated somewhere: the tube's assumption broke")
        print(f"  exact error model: largest per-step residual "
              f"{m.exactness_max_residual:.2g} over all visited steps: {verdict}")
    if not np.isnan(m.region_max_excess):
        verdict = ("inside at every visited step" if m.region_max_excess <= 0 else
                   "left it: the certificate does not cover every visited state")
        print(f"  certified region: the actual state's worst excess over the box "
              f"{m.region_max_excess:.3g}: {verdict}")
    print(f"  feasible (Thm 1: a verified plan at t = 0): {m.feasible}; solver misses: "
          f"{m.fallback_count} fallbacks (solved at every step: {m.feasible_every_step}); "
          f"steps without a plan {m.no_plan_count}")
    print(f"  min clearance: actual X to obstacles {m.min_clearance_actual:.4f}, "
          f"nominal x to inflated obstacles {m.min_clearance_nominal_inflated:.4f} "
          f"(stabiliser alone: {m.stabiliser_min_clearance_inflated:.4f})")
    print(f"  terminal set reached: {m.terminal_reached}, total cost "
          f"{m.total_cost:.4g} (nominal {m.nominal_total_cost:.4g})")
    print(f"  solver time per step: median {1e3 * m.solve_time_median:.1f} ms, p90 "
          f"{1e3 * m.solve_time_p90:.1f} ms; whole step median "
          f"{1e3 * m.step_time_median:.1f} ms")


def print_coverage(coverage: pd.DataFrame | None) -> None:
    """One line per coverage check of the run's tube (:mod:`pipeline.sim.coverage`)."""
    if coverage is None or not len(coverage):
        return
    parts = [f"δ = {row.delta:g}: {row.misses}/{row.n_trajectories} out "
             f"({row.miss_ci_low:.3g}-{row.miss_ci_high:.3g}) {row.verdict}"
             for row in coverage.itertuples()]
    print(f"  coverage of the tube ({coverage['bound'].iloc[0]}): " + "; ".join(parts))
