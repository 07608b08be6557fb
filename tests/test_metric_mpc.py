"""bound=liu_metric end to end: config errors, cached fits, κ choice, the MPC on the ellipsoid."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline import assemble, config, metric
from pipeline.compose import compose_raw
from pipeline.erosion import Erosion
from pipeline.errors import ParameterError
from pipeline.lipschitz import visited_ratios
from pipeline.report.claims import evaluate, markdown
from pipeline.report.soundness import smallest_feasible
from pipeline.sinks.metric_cache import NpzMetricCache
from pipeline.systems.linear import Linear
from pipeline.tasks.closed_loop import run_closed_loop

#: small fits (seconds) for the tests; the config default fits 80 800 Jacobians
SMALL = ("bound=liu_metric", "bound.metric.states=40", "bound.metric.check_states=400",
         "bound.metric.conditions=[10]", "bound.metric.rounds=1", "bound.metric.cache=null")


def parsed(*overrides: str) -> config.RunConfig:
    return config.parse(compose_raw(*overrides))


@pytest.mark.parametrize(("override", "field"), [
    ("bound.metric.conditions=[0.5]", "bound.metric.conditions"),
    ("bound.metric.conditions=[]", "bound.metric.conditions"),
    ("bound.metric.states=0", "bound.metric.states"),
    ("bound.metric.tol=0", "bound.metric.tol"),
    ("+bound.metric.sample=3", "bound.metric.sample"),
])
def test_bad_metric_settings_name_the_field(override: str, field: str) -> None:
    with pytest.raises(ParameterError) as error:
        parsed("bound=liu_metric", override)
    assert field in str(error.value)


def test_fits_are_cached_on_the_inputs_and_reused(tmp_path, monkeypatch) -> None:
    system = Linear(A=[[0.5, 1.5], [0.0, 0.5]], B=[[0.0], [1.0]], u_max=1.0)
    settings = metric.MetricSettings(states=5, check_states=20, conditions=(10.0, 100.0),
                                     rounds=1, cache=str(tmp_path))
    cache = NpzMetricCache(settings.cache)
    first = metric.fit_metrics(system, [-1, -1], [1, 1], settings, seed=0, cache=cache,
                               cache_key={"a": 1})
    assert len(first) == 2 and len(list(tmp_path.glob("*.npz"))) == 1
    # 5 + 20 states, each with the 2 input vertices
    assert all(m.samples == 50 and m.fit_samples >= 10 for m in first)
    assert all(m.L < 0.8 < m.euclidean_L for m in first)   # ‖A‖₂ = 1.65, ρ(A) = 0.5
    monkeypatch.setattr(metric, "contraction_metric", lambda *a, **k: pytest.fail("refit"))
    again = metric.fit_metrics(system, [-1, -1], [1, 1], settings, seed=0, cache=cache,
                               cache_key={"a": 1})
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.M, b.M)
        assert (a.L, a.condition, a.samples, a.max_condition) == (
            b.L, b.condition, b.samples, b.max_condition)
    with pytest.raises(pytest.fail.Exception):  # another key is another fit
        metric.fit_metrics(system, [-1, -1], [1, 1], settings, seed=1, cache=cache,
                           cache_key={"a": 1})


@pytest.mark.slow
def test_refits_on_the_worst_checking_jacobians_lower_the_checked_L() -> None:
    cfg = parsed("system=unicycle")
    system = assemble.build_system(cfg.system)
    low, high = cfg.system.lipschitz_low, cfg.system.lipschitz_high
    base = metric.MetricSettings(states=40, check_states=2000, conditions=(10.0,), rounds=0,
                                 added=50, cache=None)
    plain = metric.fit_metrics(system, low, high, base, seed=0)[0]
    refit = metric.fit_metrics(system, low, high, metric.MetricSettings(
        **{**base.__dict__, "rounds": 2}), seed=0)[0]
    assert refit.L < plain.L - 1e-3       # the random fit alone misses the worst Jacobians
    # 40 states × 4 input vertices, plus 50 checking Jacobians per refit (2, or 1 if the
    # first refit already held on the whole checking sample)
    assert plain.fit_samples == 160 and refit.fit_samples in (210, 260)


def test_select_metric_keeps_the_least_eroding_candidate() -> None:
    def candidate(M, L):
        return metric.Metric(M=np.asarray(M, float), L=L, condition=1.0, samples=1,
                             euclidean_L=L)

    wide = candidate(np.eye(3), 0.99)                      # σ_M = σ, slow contraction
    tight = candidate(np.diag([1.0, 1.0, 4.0]), 0.3)       # σ_M = 2σ, fast contraction
    stiff = candidate(np.diag([1.0, 1.0, 1e4]), 0.29)      # smallest L, but σ_M = 100σ
    candidates = [wide, stiff, tight]
    chosen, tube = metric.select_metric(
        candidates, lambda m: metric.metric_tube(m, sigma=0.01, n=3, T=30, delta=1e-3))
    assert chosen is tight and tube.name == "liu_metric" and tube.weight is tight.M
    depth = [Erosion(metric.metric_tube(m, 0.01, 3, 30, 1e-3).radii, m.M).max_reach
             for m in candidates]
    assert depth[2] < min(depth[0], depth[1])   # neither the smallest L nor the smallest κ


def test_visited_ratios_in_the_metric_norm_stay_below_its_L() -> None:
    A = np.array([[0.5, 1.5], [0.0, 0.5]])
    fitted = metric.contraction_metric(A[None])
    system = Linear(A=A.tolist(), B=[[0.0], [1.0]], u_max=1.0)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 2))
    X = x + rng.normal(size=(200, 2))
    u = np.zeros((199, 1))
    euclidean = visited_ratios(system, X, x, u)
    weighted = visited_ratios(system, X, x, u, weight=fitted.M)
    assert euclidean.max() > 1.0                      # the Euclidean norm expands
    assert weighted.max() <= fitted.L * (1 + 1e-9)    # the metric's does not


@pytest.mark.slow
def test_mpc_with_the_metric_tube_plans_around_the_ellipses_and_reports_the_metric() -> None:
    # a small noise so that the metric tube of the unicycle fits the gap
    cfg = parsed("scenario=unicycle_gap", "noise.variance=1e-7", "sim.n_trajectories=3",
                 *SMALL)
    result = run_closed_loop(cfg, {})
    row = result.runs.iloc[0]
    assert row["bound"] == "liu_metric" and row["lipschitz_source"].startswith("metric L_M")
    assert 1.0 < row["L"] < 1.3 and row["metric_condition"] >= 1.0
    assert row["metric_samples"] == (40 + 400) * 4
    assert row["feasible_every_step"] and row["safety_rate"] == 1.0
    assert row["max_reach"] <= row["max_radius"] + 1e-12   # λ_min(M) = 1: shadows shrink
    steps = result.steps
    # every applied plan keeps the nominal outside obstacle ⊕ shadow (exact clearance)
    assert steps["clearance_nominal_inflated"].min() >= -1e-6
    tube = result.tube
    erosion = Erosion(tube.radii, tube.weight)
    positions = result.loop.x[:, :2]
    disc_clearance = cfg.scenario.min_clearance(positions, erosion.reach)  # the enclosing disc
    assert np.all(steps["clearance_nominal_inflated"].to_numpy() >= disc_clearance - 1e-9)
    # coverage and the Lipschitz check are measured in the metric's norm
    system = assemble.build_system(cfg.system)
    error = erosion.error_norm(system.difference(result.loop.X, result.loop.x))
    assert bool(result.trajectories["covered"].iloc[0]) == bool(np.all(error <= tube.radii
                                                                       + 1e-12))
    assert row["lipschitz_checked_steps"] > 0


def test_the_soundness_section_and_the_smallest_feasible_gap() -> None:
    def row(**values):
        base = {"run_dir": "r", "system": "unicycle", "controller": "mpc", "bound": "liu",
                "delta": 1e-3, "d_min": 1.04, "n_trajectories": 1,
                "requested_trajectories": 1, "noisy": False, "setup_error": "",
                "safety_rate": 1.0, "safety_ci_low": 0.0, "safety_ci_high": 1.0,
                "feasible_rate": 1.0, "max_radius": 0.27, "max_reach": 0.27,
                "feasible_every_step": True, "target_safety": 0.999, "L": 0.96,
                "reading": "eta_squared", "lipschitz_choice": "paper",
                "scenario": "unicycle_gap", "no_plan_count": 0}
        return {**base, **values}

    rows = pd.DataFrame([
        row(), row(d_min=0.6, feasible_every_step=False),
        row(bound="liu_metric", lipschitz_choice="metric", L=1.15, max_reach=13.0,
            feasible_every_step=False, setup_error="X_f ..."),
        row(bound="liu_metric", lipschitz_choice="metric", L=1.15, max_reach=13.0,
            d_min=0.6, feasible_every_step=False, setup_error="X_f ..."),
        row(bound="liu_metric", lipschitz_choice="metric", L=1.15, max_reach=13.0,
            scenario="unicycle_free", noisy=True, n_trajectories=10, coverage_rate=0.9,
            coverage_ci_low=0.55, coverage_ci_high=0.99, lipschitz_exceeded_fraction=0.128,
            lipschitz_checked_steps=290, lipschitz_max_visited_ratio=7.5),
    ])
    text = markdown(evaluate(rows), rows)
    assert "| unicycle | metric |" in text and "cannot be set up" in text
    assert "9/10 (95% CI 0.550–0.990)" in text and "12.8% of 290" in text
    assert "| paper | 1.04 |" in text and "| metric | — |" in text
    feasible = smallest_feasible(rows).set_index("choice")
    assert feasible.loc["paper", "smallest_d_min"] == 1.04
    assert np.isnan(feasible.loc["metric", "smallest_d_min"])
    rows.loc[1, "feasible_every_step"] = True   # fits the grid's narrowest gap: "or narrower"
    assert "| paper | ≤ 0.6 |" in markdown(evaluate(rows), rows)
