"""Parquet tables with explicit schemas, written atomically (temp file, then rename)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.sinks.atomic import replace_atomically

__all__ = [
    "COVERAGE_SCHEMA",
    "MIN_WIDTH_SCHEMA",
    "PROBES_SCHEMA",
    "PROBES_TABLE_SCHEMA",
    "RUNS_SCHEMA",
    "SOUNDNESS_SCHEMA",
    "STEPS_SCHEMA",
    "SUMMARY_SCHEMA",
    "TRAJECTORIES_SCHEMA",
    "TUBE_SCHEMA",
    "WIDTH_SCHEMA",
    "read_table",
    "runs_schema",
    "sweep_schema",
    "thm1_feasible",
    "write_table",
]

#: One row per (bound, t): the radius curves of a tube comparison.
TUBE_SCHEMA = pa.schema(
    [
        ("system", pa.string()),
        ("bound", pa.string()),
        ("trajectory_level", pa.bool_()),
        ("guaranteed", pa.bool_()),
        ("t", pa.int32()),
        ("radius", pa.float64()),
        ("delta", pa.float64()),
        ("L", pa.float64()),
        ("lipschitz_source", pa.string()),
        ("sigma", pa.float64()),
        ("norm", pa.string()),
        ("noise", pa.string()),
        ("noise_source", pa.string()),
        ("n", pa.int32()),
        ("T", pa.int32()),
        ("eps", pa.float64()),
        ("dt", pa.int32()),
        ("seed", pa.int64()),
        ("git_commit", pa.string()),
        ("package_version", pa.string()),
    ]
)

#: One row per (bound, δ): the path width 2·max_t r_t each bound needs.
WIDTH_SCHEMA = pa.schema(
    [
        ("system", pa.string()),
        ("bound", pa.string()),
        ("trajectory_level", pa.bool_()),
        ("delta", pa.float64()),
        ("width", pa.float64()),
        ("L", pa.float64()),
        ("sigma", pa.float64()),
        ("T", pa.int32()),
    ]
)

#: One row per bound: the tube at δ and its coverage of independent stabiliser-only rollouts.
SUMMARY_SCHEMA = pa.schema(
    [
        ("system", pa.string()),
        ("bound", pa.string()),
        ("trajectory_level", pa.bool_()),
        ("guaranteed", pa.bool_()),
        ("delta", pa.float64()),
        ("r_T", pa.float64()),
        ("max_radius", pa.float64()),
        ("width", pa.float64()),
        ("eps", pa.float64()),
        ("dt", pa.int32()),
        ("L", pa.float64()),
        ("lipschitz_source", pa.string()),
        ("sigma", pa.float64()),
        ("norm", pa.string()),
        ("noise", pa.string()),
        ("check_samples", pa.int64()),
        ("coverage_all_t", pa.float64()),
        ("coverage_worst_t", pa.float64()),
        ("coverage_ci_low", pa.float64()),
        ("coverage_ci_high", pa.float64()),
        ("coverage_verdict", pa.string()),
    ]
)

#: One row per closed-loop run: identity, metrics and provenance. The flattened resolved
#: config follows as ``cfg.<dotted key>`` string columns (JSON values), see :func:`runs_schema`.
RUNS_SCHEMA = pa.schema(
    [
        ("system", pa.string()),
        ("scenario", pa.string()),
        ("bound", pa.string()),
        ("controller", pa.string()),
        ("delta", pa.float64()),
        ("T", pa.int32()),
        ("seed", pa.int64()),
        ("L", pa.float64()),
        ("lipschitz_source", pa.string()),
        ("sigma", pa.float64()),
        ("noise", pa.string()),
        ("noise_source", pa.string()),
        ("d_min", pa.float64()),
        ("horizon", pa.int32()),
        ("solver", pa.string()),
        ("trajectory_level", pa.bool_()),
        ("max_radius", pa.float64()),
        # the deepest erosion of the plane: max_t r_t (balls) or the disc around the largest
        # shadow of an ellipsoidal tube; and the contraction metric's cond(M) and samples
        ("max_reach", pa.float64()),
        ("metric_condition", pa.float64()),
        ("metric_samples", pa.int64()),
        ("n_trajectories", pa.int32()),
        # every constraint: obstacles and path constraints (each also separately)
        ("safety_rate", pa.float64()),
        ("safety_ci_low", pa.float64()),
        ("safety_ci_high", pa.float64()),
        ("obstacle_safety_rate", pa.float64()),
        ("path_safety_rate", pa.float64()),
        ("path_max_excess", pa.float64()),
        ("target_safety", pa.float64()),
        ("confirmable_delta", pa.float64()),
        ("coverage_rate", pa.float64()),
        ("coverage_ci_low", pa.float64()),
        ("coverage_ci_high", pa.float64()),
        ("coverage_position_rate", pa.float64()),
        # Thm 1: a verified plan at t = 0 in every trajectory (the share of them: _rate);
        # feasible_every_step: no fallback (solver miss) at any step
        ("feasible", pa.bool_()),
        ("feasible_rate", pa.float64()),
        ("feasible_every_step", pa.bool_()),
        ("fallback_count", pa.int32()),
        ("no_plan_count", pa.int32()),
        ("min_clearance_actual", pa.float64()),
        ("min_clearance_nominal_inflated", pa.float64()),
        ("stabiliser_min_clearance_inflated", pa.float64()),
        ("terminal_reached", pa.bool_()),
        ("total_cost", pa.float64()),
        ("nominal_total_cost", pa.float64()),
        ("deterministic_cost", pa.float64()),
        ("deterministic_stage_cost", pa.list_(pa.float64())),
        ("cost_gap", pa.float64()),
        ("thm2_bound", pa.float64()),
        ("solve_time_median", pa.float64()),
        ("solve_time_p90", pa.float64()),
        ("step_time_median", pa.float64()),
        ("step_time_p90", pa.float64()),
        # visited one-step ratios ‖f(X,u) - f(x,u)‖/‖X - x‖ (in the tube's norm) against the
        # L used
        ("lipschitz_checked_steps", pa.int64()),
        ("lipschitz_exceeded_fraction", pa.float64()),
        ("lipschitz_max_visited_ratio", pa.float64()),
        # a system with exact error dynamics: the largest per-step residual of that model
        # over every visited step of every trajectory (0 up to rounding: it held); NaN: none
        ("exactness_max_residual", pa.float64()),
        # a tube with a region (where its L is certified): how far the actual state left it
        # at the worst visited step of any trajectory (<= 0: inside everywhere); NaN: none
        ("region_max_excess", pa.float64()),
        ("setup_error", pa.string()),
        # the job: "ok", or a failure kept local to its row ("invalid_config", "error")
        ("status", pa.string()),
        ("error", pa.string()),
        ("config_hash", pa.string()),
        ("overrides", pa.string()),
        ("git_commit", pa.string()),
        ("package_versions", pa.string()),
        ("obstacles", pa.string()),
    ]
)

#: One row per closed-loop trajectory of a run (its Monte Carlo outcome).
TRAJECTORIES_SCHEMA = pa.schema(
    [
        ("trajectory", pa.int32()),
        ("safe", pa.bool_()),
        ("obstacle_safe", pa.bool_()),
        ("path_safe", pa.bool_()),
        ("path_excess", pa.float64()),
        ("covered", pa.bool_()),
        ("covered_position", pa.bool_()),
        ("feasible", pa.bool_()),
        ("solved_every_step", pa.bool_()),
        ("terminal_reached", pa.bool_()),
        ("min_clearance", pa.float64()),
        ("nominal_min_clearance_inflated", pa.float64()),
        ("fallback_count", pa.int32()),
        ("no_plan_count", pa.int32()),
        ("cost", pa.float64()),
        ("nominal_cost", pa.float64()),
        ("solve_time_median", pa.float64()),
        ("lipschitz_checked", pa.int32()),
        ("lipschitz_exceeded", pa.int32()),
        ("lipschitz_max_ratio", pa.float64()),
        ("exactness_residual", pa.float64()),
        ("region_excess", pa.float64()),
        ("stage_cost", pa.list_(pa.float64())),
        ("positions", pa.list_(pa.list_(pa.float64()))),
    ]
)

#: One row per coverage check of a run's tube at a δ (:mod:`pipeline.sim.coverage`).
COVERAGE_SCHEMA = pa.schema(
    [
        ("bound", pa.string()),
        ("delta", pa.float64()),
        ("trajectory_level", pa.bool_()),
        ("n_trajectories", pa.int32()),
        ("misses", pa.int32()),
        ("miss_rate", pa.float64()),
        ("miss_ci_low", pa.float64()),
        ("miss_ci_high", pa.float64()),
        ("verdict", pa.string()),
        ("worst_t", pa.int32()),
    ]
)

#: One probe of a narrowest-gap bisection (pipeline/tasks/min_width.py): a noise-free run
#: at one (bound, δ, d_min); feasible as Thm 1 defines it (a verified plan at t = 0).
PROBES_SCHEMA = pa.schema(
    [
        ("bound", pa.string()),
        ("delta", pa.float64()),
        ("d_min", pa.float64()),
        ("feasible", pa.bool_()),
        ("solved_every_step", pa.bool_()),
        ("fallback_count", pa.int32()),
        ("no_plan_count", pa.int32()),
        ("setup_error", pa.string()),
        # 2 max_t reach_t, and 2 reach_t at the step where the nominal crosses the wall
        ("max_width", pa.float64()),
        ("crossing_t", pa.int32()),
        ("crossing_width", pa.float64()),
        ("seconds", pa.float64()),
        ("config_hash", pa.string()),
    ]
)

#: The probes of a whole min_width experiment, in the order each bisection ran them.
PROBES_TABLE_SCHEMA = pa.schema([*PROBES_SCHEMA, ("probe", pa.int32())])

#: One row per (bound, δ): the narrowest feasible gap width found by bisection.
MIN_WIDTH_SCHEMA = pa.schema(
    [
        ("bound", pa.string()),
        ("delta", pa.float64()),
        ("narrowest", pa.float64()),
        ("widest_infeasible", pa.float64()),
        ("probes", pa.int32()),
        ("max_width", pa.float64()),
        ("crossing_width", pa.float64()),
        ("outcome", pa.string()),
    ]
)

#: One row per time step t = 0..T of a closed-loop run (u and solver fields null at t = T).
STEPS_SCHEMA = pa.schema(
    [
        ("t", pa.int32()),
        ("X", pa.list_(pa.float64())),
        ("x", pa.list_(pa.float64())),
        ("u", pa.list_(pa.float64())),
        ("r_t", pa.float64()),
        ("status", pa.string()),
        ("solver_status", pa.string()),
        ("scp_iterations", pa.int32()),
        ("horizon", pa.int32()),
        ("solve_time", pa.float64()),
        ("wall_time", pa.float64()),
        ("objective", pa.float64()),
        ("stage_cost", pa.float64()),
        ("nominal_stage_cost", pa.float64()),
        ("clearance_actual", pa.float64()),
        ("clearance_nominal_inflated", pa.float64()),
        ("plan_clearance", pa.float64()),
    ]
)


#: soundness.parquet: one row per (system, Lipschitz choice, δ); the feasibility columns are
#: the unicycle's (null elsewhere)
SOUNDNESS_SCHEMA = pa.schema([("system", pa.string()), ("choice", pa.string()),
                              ("delta", pa.float64()), ("L", pa.float64()),
                              ("depth", pa.float64()), ("smallest_d_min", pa.float64()),
                              ("largest_tried", pa.float64())])


def runs_schema(frame: pd.DataFrame) -> pa.Schema:
    """:data:`RUNS_SCHEMA` followed by the frame's ``cfg.*`` columns as strings."""
    extra = sorted(c for c in frame.columns if c.startswith("cfg."))
    return pa.schema(list(RUNS_SCHEMA) + [pa.field(c, pa.string()) for c in extra])


def sweep_schema(frame: pd.DataFrame) -> pa.Schema:
    """A gathered sweep's table: the ``job`` column, then :func:`runs_schema`."""
    return pa.schema([pa.field("job", pa.string()), *runs_schema(frame)])


def write_table(frame: pd.DataFrame, path: str | os.PathLike[str], schema: pa.Schema,
                allow_missing: bool = False) -> Path:
    """Write ``frame`` with exactly ``schema`` (column order and types) to ``path``.

    The file is written next to its destination and renamed into place, so a reader never
    sees a partial table. ``allow_missing`` fills absent columns with nulls (a run that
    measured nothing); otherwise a missing column is an error.
    """
    path = Path(path)
    missing = [name for name in schema.names if name not in frame.columns]
    if missing and not allow_missing:
        raise KeyError(f"table for {path.name} lacks columns {missing}")
    frame = frame.reindex(columns=schema.names) if allow_missing else frame[schema.names]
    for field in schema:
        if pa.types.is_list(field.type):  # a missing list (NaN after a concat) is a null
            frame = frame.assign(**{field.name: [
                value if isinstance(value, list | tuple | np.ndarray) else None
                for value in frame[field.name]]})
    table = pa.Table.from_pandas(frame, schema=schema, preserve_index=False)
    return replace_atomically(path, lambda tmp: pq.write_table(table, tmp))


def read_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a table written by :func:`write_table`."""
    return pq.read_table(path).to_pandas()


def thm1_feasible(rows: pd.DataFrame) -> pd.Series:
    """Feasibility as Thm 1 defines it, per runs row: a verified plan at t = 0
    (``feasible``); rows written before that column existed give the stricter "no fallback
    at any step" (``feasible_every_step``)."""
    if "feasible" in rows:
        return rows["feasible"].fillna(rows["feasible_every_step"]).astype(bool)
    return rows["feasible_every_step"].astype(bool)
