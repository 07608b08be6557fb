"""Monte Carlo over closed-loop trajectories: reproducible, worker-independent, able to fail."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest

from pipeline import config
from pipeline.compose import compose_raw
from pipeline.sinks.parquet import TRAJECTORIES_SCHEMA, write_table
from pipeline.tasks.closed_loop import run_closed_loop

DETERMINISTIC = [
    "trajectory", "safe", "covered", "covered_position", "feasible", "terminal_reached",
    "min_clearance", "nominal_min_clearance_inflated", "fallback_count", "no_plan_count",
    "cost", "nominal_cost",
]


def parsed(*overrides: str) -> config.RunConfig:
    return config.parse(compose_raw("scenario=unicycle_gap", *overrides))


@pytest.mark.slow
def test_small_monte_carlo_is_identical_with_one_and_two_workers(tmp_path):
    common = ("sim.n_trajectories=4", "T=8", "mpc.horizon=8")
    one = run_closed_loop(parsed(*common, "sim.workers=1"), {})
    two = run_closed_loop(parsed(*common, "sim.workers=2"), {})
    assert one.trajectories[DETERMINISTIC].equals(two.trajectories[DETERMINISTIC])
    assert len(one.trajectories) == 4 and one.trajectories["trajectory"].tolist() == [0, 1, 2, 3]
    # different trajectories really got different noise
    assert one.trajectories["cost"].nunique() == 4
    path = write_table(one.trajectories, tmp_path / "trajectories.parquet", TRAJECTORIES_SCHEMA)
    assert pq.read_schema(path).remove_metadata() == TRAJECTORIES_SCHEMA
    row = one.runs.iloc[0]
    assert row["n_trajectories"] == 4 and 0 <= row["safety_ci_low"] <= row["safety_rate"]


@pytest.mark.slow
def test_stabiliser_alone_is_measurably_unsafe():
    """The same metric that reports the MPC safe reports the stabiliser alone unsafe."""
    result = run_closed_loop(parsed("sim.controller=stabiliser", "sim.n_trajectories=300"), {})
    row = result.runs.iloc[0]
    assert row["safety_rate"] < 0.9
    assert row["safety_ci_high"] < row["target_safety"]
    assert row["no_plan_count"] == 0 and row["fallback_count"] == 0
    # the tube itself held for the stabiliser (u = 0 is the regime it was checked in)
    assert row["coverage_position_rate"] > 0.99


@pytest.mark.slow
def test_monte_carlo_of_the_mpc_is_safe_and_reports_its_confidence():
    result = run_closed_loop(parsed("sim.n_trajectories=6", "sim.workers=2"), {})
    row = result.runs.iloc[0]
    assert row["safety_rate"] == 1.0 and row["feasible_every_step"]
    assert row["confirmable_delta"] > 0.3  # six samples confirm almost nothing
    assert row["coverage_position_rate"] == 1.0
    # Thm 2 bounds the gap from above only (the MPC optimises the cost of X, not of x)
    assert row["deterministic_cost"] > 0 and row["cost_gap"] <= row["thm2_bound"]
    assert len(result.samples) == 6
    # the paper's L = 0.96 is not a Lipschitz constant where these trajectories go (THEORY
    # section 6): the visited one-step ratios say so
    assert row["lipschitz_checked_steps"] == 6 * 29  # t = 0 has X_0 = x_0: no ratio
    assert row["lipschitz_exceeded_fraction"] > 0 and row["lipschitz_max_visited_ratio"] > 0.96
    per_trajectory = result.trajectories
    assert per_trajectory["lipschitz_exceeded"].sum() == round(
        row["lipschitz_exceeded_fraction"] * row["lipschitz_checked_steps"])


def test_the_safety_rate_counts_path_constraints():
    """ampyc's segway in its state box, no obstacles: the stabiliser alone leaves the box in
    some trajectories, and the safety rate (every constraint) says so; obstacles alone would
    have called every trajectory safe."""
    result = run_closed_loop(config.parse(compose_raw("scenario=ampyc_segway_box",
                                                      "sim.n_trajectories=200")), {})
    row = result.runs.iloc[0]
    assert row["obstacle_safety_rate"] == 1.0
    assert row["path_safety_rate"] < 1.0 and row["path_max_excess"] > 0.0
    assert row["safety_rate"] == row["path_safety_rate"]
    assert row["safety_ci_high"] < row["target_safety"]
    frame = result.trajectories
    assert (frame["safe"] == (frame["obstacle_safe"] & frame["path_safe"])).all()
    assert ((frame["path_excess"] > 0) == ~frame["path_safe"]).all()


def test_a_state_box_is_validated_in_one_line():
    from pipeline.assemble import build_system
    from pipeline.errors import ParameterError

    for bad, field in (("{low: [0.1], high: [0.2, 0.3]}", "system.state_box.low"),
                       ("{low: [0.5, null], high: [0.2, 0.3]}", "system.state_box"),
                       ("{low: [0, 0], high: [0, 1]}", "system.state_box")):
        with pytest.raises(ParameterError, match=field.replace(".", r"\.")) as error:
            build_system(config.parse(compose_raw("scenario=ampyc_segway_box",
                                                  f"system.state_box={bad}")).system)
        assert "\n" not in str(error.value)
