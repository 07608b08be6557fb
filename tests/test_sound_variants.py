"""The sound variants' section of the claims table and its coverage figure, from rows."""

from __future__ import annotations

import pandas as pd

from pipeline.report.sound_variants import figure, section
from pipeline.sim.coverage import CoverageCheck, coverage_frame
from pipeline.sinks.parquet import COVERAGE_SCHEMA, write_table


def row(**values) -> dict:
    base = {"run_dir": "r", "system": "unicycle_lookahead", "scenario": "unicycle_lookahead_gap",
            "controller": "mpc", "bound": "liu", "delta": 1e-3, "d_min": 1.04,
            "n_trajectories": 3000, "noisy": True, "setup_error": "", "safety_rate": 1.0,
            "safety_ci_low": 0.9988, "safety_ci_high": 1.0, "feasible_rate": 1.0,
            "fallback_count": 0, "feasible_every_step": True,
            "feasible": True, "target_safety": 0.999,
            "reading": "eta_squared", "lipschitz_choice": "paper",
            "exactness_max_residual": 0.0, "region_max_excess": float("nan")}
    return {**base, **values}


def _coverage(tmp_path, name, misses):
    checks = [CoverageCheck(bound="liu", delta=d, trajectory_level=True, n_trajectories=3000,
                            misses=m, miss_rate=m / 3000, miss_ci_low=lo, miss_ci_high=hi,
                            verdict="violated" if lo > d else "consistent")
              for d, m, lo, hi in misses]
    directory = tmp_path / name
    write_table(coverage_frame(checks), directory / "coverage.parquet", COVERAGE_SCHEMA)
    return str(directory)


def test_verdicts_follow_the_rows_and_a_broken_model_fails(tmp_path):
    good = _coverage(tmp_path, "good", [(0.3, 2, 1e-4, 2e-3), (1e-3, 0, 0.0, 1e-3)])
    bad = _coverage(tmp_path, "bad", [(0.3, 2400, 0.78, 0.81)])
    free = {"noisy": False, "n_trajectories": 1}
    rows = pd.DataFrame([
        row(run_dir=good),
        row(delta=1e-5, **free), row(bound="kohler", delta=0.02, feasible_every_step=False,
                                     feasible=False, **free),
        row(run_dir=bad, system="unicycle", scenario="unicycle_gap",
            exactness_max_residual=float("nan"), lipschitz_exceeded_fraction=0.6,
            lipschitz_checked_steps=87000),
    ])
    text = "\n".join(section(rows))
    assert ("our tube feasible at δ = 1e-05 | a verified plan at t = 0 (noise-free) | "
            "**holds**" in text)
    assert "per-time bound infeasible for δ <= 0.02 | δ = 0.02: infeasible | **holds**" in text
    assert "look-ahead point (exact L): Monte Carlo safe at δ = 1e-3 | 3000/3000" in text
    assert "the error model is exact at every visited step | largest q-residual 0" in text
    assert "paper L (Aicardi): the tube's L holds at the visited steps" in text
    assert "**violated**" in text and "**consistent**" in text
    # a residual above rounding means the inversion saturated: the model broke
    broken = "\n".join(section(pd.DataFrame([row(run_dir=good, exactness_max_residual=1e-3)])))
    assert "exact at every visited step | largest q-residual 0.001" in broken
    assert "**fails**" in broken
    assert figure(rows, tmp_path / "fig.png").stat().st_size > 10_000



def test_the_goal_distances_come_from_the_runs_goal(tmp_path):
    """The task row reads the goal from the runs row's cfg.scenario.goal column (a renamed
    column fails here, not in make reproduce)."""
    import numpy as np
    import pandas as pd
    import pytest

    from pipeline import config
    from pipeline.compose import compose_raw
    from pipeline.report.sound_variants import goal_distances
    from pipeline.sinks.parquet import TRAJECTORIES_SCHEMA, read_table, write_table
    from pipeline.tasks.closed_loop import run_closed_loop

    raw = compose_raw("scenario=unicycle_gap", "T=3", "mpc.horizon=3")
    cfg = config.parse(raw)
    result = run_closed_loop(cfg, config.flatten(raw))  # the cfg.* columns, as a run has
    write_table(result.trajectories, tmp_path / "trajectories.parquet", TRAJECTORIES_SCHEMA)
    run = pd.Series({**result.summary.row(), "run_dir": str(tmp_path)})
    last = np.asarray(read_table(tmp_path / "trajectories.parquet")["positions"][0][-1])
    expected = np.linalg.norm(last - cfg.closed_loop_scenario.goal[:2])
    assert goal_distances(run) == pytest.approx([expected])
