"""The claims table: each verdict follows from the measured rows, and a failed claim says so."""

from __future__ import annotations

import pandas as pd

from pipeline.report.claims import evaluate, markdown


def row(**values) -> dict:
    base = {"run_dir": "r", "system": "unicycle", "controller": "mpc", "bound": "liu",
            "delta": 1e-3, "d_min": 1.04, "n_trajectories": 1000,
            "requested_trajectories": 1000, "noisy": True,
            "setup_error": "", "safety_rate": 1.0, "safety_ci_low": 0.9963,
            "safety_ci_high": 1.0, "feasible_rate": 1.0, "max_radius": 0.27,
            "feasible_every_step": True, "target_safety": 0.999, "L": 0.96,
            "reading": "eta_squared", "lipschitz_choice": "paper"}
    return {**base, **values}


def table_of(rows: list[dict]) -> pd.DataFrame:
    return evaluate(pd.DataFrame(rows)).set_index("claim")["holds"]


def test_all_safe_at_paper_size_holds_and_one_unsafe_fails():
    holds = table_of([row()])
    assert holds.iloc[0] == "holds"
    assert table_of([row(safety_rate=0.999)]).iloc[0] == "fails"
    assert table_of([row(n_trajectories=100, requested_trajectories=100)]).iloc[0] == (
        "holds at N = 100")
    # a setup error runs no trajectory: still a measured failure, not a missing cell
    assert table_of([row(setup_error="no room for X_f", n_trajectories=0)]).iloc[0] == "fails"


def test_feasibility_claims_follow_the_noise_free_runs():
    free = {"noisy": False, "n_trajectories": 1, "requested_trajectories": 1}
    rows = [row(delta=1e-5, **free), row(bound="kohler", delta=0.02, **free),
            row(bound="kohler", delta=0.01, feasible_every_step=False, **free)]
    holds = table_of(rows)
    assert holds.iloc[1] == "holds"  # ours feasible at 1e-5
    assert holds.iloc[2] == "fails"  # Köhler still feasible at 0.02
    rows[1]["feasible_every_step"] = False
    assert table_of(rows).iloc[2] == "holds"


def test_stabiliser_is_unsafe_only_if_the_interval_excludes_one_minus_delta():
    unsafe = row(controller="stabiliser", safety_rate=0.669, safety_ci_high=0.698)
    assert table_of([unsafe]).iloc[4] == "holds"
    lucky = row(controller="stabiliser", safety_rate=0.999, safety_ci_high=1.0)
    assert table_of([lucky]).iloc[4] == "fails"
    assert table_of([unsafe]).iloc[5] == "not measured"  # no quadrotor run given


def test_every_reading_gets_its_own_lines_in_the_markdown():
    rows = pd.DataFrame([row(), row(reading="literal", safety_rate=0.98, run_dir="s")])
    text = markdown(evaluate(rows), rows)
    assert "| literal | paper | 980/1000 safe" in text and "**fails**" in text
    assert "| eta_squared | paper | 1000/1000 safe" in text and "**holds**" in text


def test_an_unsafe_noise_free_closed_loop_fails_the_monte_carlo_claim_without_a_monte_carlo():
    nominal = row(system="quadrotor", noisy=False, n_trajectories=1, requested_trajectories=1,
                  safety_rate=0.0, no_plan_count=1387, feasible_every_step=False)
    holds = table_of([nominal])
    assert holds.iloc[3] == "fails"
    assert table_of([{**nominal, "safety_rate": 1.0}]).iloc[3] == "not measured"


def test_a_run_with_a_verified_first_plan_is_feasible_whatever_its_fallbacks():
    """Thm 1: a verified plan at t = 0 makes the run feasible; later fallbacks are solver
    misses and are reported beside it, not as infeasibility."""
    free = {"noisy": False, "n_trajectories": 1, "requested_trajectories": 1}
    rows = [row(delta=1e-5, feasible=True, feasible_every_step=False, fallback_count=4,
                **free)]
    table = evaluate(pd.DataFrame(rows)).set_index("claim")
    cell = table.iloc[1]
    assert cell["holds"] == "holds" and "4 fallbacks" in cell["measured"]
