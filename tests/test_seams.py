"""The declared seams: controller and restriction protocols, statuses, the bound registry."""

from __future__ import annotations

import enum
from dataclasses import replace

import numpy as np
import pytest

from pipeline import bounds, tubes
from pipeline.assemble import build_controller_factory, build_model
from pipeline.errors import ParameterError
from pipeline.metric import MetricSettings
from pipeline.mpc import (
    BACKENDS,
    Controller,
    Restriction,
    SetErosionMPC,
    SolverStatus,
    StabiliserOnly,
    StepStatus,
)
from pipeline.tasks.closed_loop import run_closed_loop


def test_controllers_and_backends_satisfy_their_protocols(load_config):
    cfg = load_config("scenario=unicycle_gap")
    model = build_model(cfg)
    mpc = build_controller_factory(cfg, model)()
    assert isinstance(mpc, SetErosionMPC) and isinstance(mpc, Controller)
    assert isinstance(StabiliserOnly(model.system), Controller)
    quadrotor = load_config("scenario=quadrotor_obstacle")  # daqp needs a quadratic cost
    quad_model = build_model(quadrotor)
    for backend in BACKENDS:
        for case, built in ((cfg, model), (quadrotor, quad_model)):
            if backend == "daqp" and case.mpc.cost.kind != "quadratic":
                continue
            for soft in (False, True):
                problem = SetErosionMPC(built.system, case.scenario, built.erosion,
                                        replace(case.mpc, backend=backend)
                                        ).problem(5, soft)
                assert isinstance(problem, Restriction), backend


def test_statuses_are_str_enums_and_the_tables_hold_plain_strings(load_config):
    assert issubclass(StepStatus, enum.StrEnum) and issubclass(SolverStatus, enum.StrEnum)
    assert SolverStatus.parse("optimal") is SolverStatus.OPTIMAL
    assert SolverStatus.parse("no such status") is SolverStatus.SOLVER_ERROR
    result = run_closed_loop(load_config("scenario=unicycle_gap", "T=8", "mpc.horizon=8",
                                         "sim.noise=false"), {})
    for column in ("status", "solver_status"):
        values = result.steps[column].dropna().tolist()
        assert values and all(type(v) is str for v in values), column
    assert set(result.steps["status"][:-1]) <= {s.value for s in StepStatus}


def test_every_bound_is_registered_and_parses_its_own_options():
    assert set(tubes.available()) | {"liu_metric", "liu_certified", "prs", "prs_union",
                                  "shaped", "shaped_certified"} == \
        set(bounds.available())
    liu = bounds.get("liu").parse_options({"name": "liu", "eps": 0.3, "dt": None}, T=30)
    assert liu == {"eps": 0.3}
    metric = bounds.get("liu_metric").parse_options(
        {"name": "liu_metric", "eps": None, "dt": 5, "metric": {"states": 7}}, T=30)
    assert metric["dt"] == 5 and metric["metric"] == MetricSettings(states=7)
    # an option the bound does not take is an error naming it, not silently ignored
    with pytest.raises(ParameterError, match=r"bound\.eps"):
        bounds.get("kohler").parse_options({"name": "kohler", "eps": 0.5}, T=30)
    certified = bounds.get("liu_certified").parse_options(
        {"name": "liu_certified", "box": {"low": [0] * 6, "high": [1] * 6}, "grid": 0.01}, T=30)
    assert certified["grid"] == 0.01 and certified["metric"] == MetricSettings()
    with pytest.raises(ParameterError, match=r"bound\.grid"):
        bounds.get("liu_certified").parse_options({"name": "liu_certified", "box": {},
                                                   "grid": -1}, T=30)
    assert bounds.get("prs_union").parse_options({"name": "prs_union"}, T=30) == \
        {"rows": False}
    assert bounds.get("prs_union").parse_options({"name": "prs_union", "rows": True},
                                                 T=30) == {"rows": True}
    with pytest.raises(ParameterError, match=r"bound\.rows"):
        bounds.get("prs").parse_options({"name": "prs", "rows": True}, T=30)
    shaped = bounds.get("shaped").parse_options({"name": "shaped", "eps": None, "dt": 2},
                                                T=30)
    assert shaped["dt"] == 2 and shaped["metric"] == MetricSettings()
    with pytest.raises(ParameterError, match=r"bound\.eps"):
        bounds.get("prs").parse_options({"name": "prs", "eps": 0.5}, T=30)
    with pytest.raises(ParameterError, match="one of empirical, kohler, kohler_union, liu, "
                                             "liu_certified, liu_metric, prs, prs_union, shaped, "
                                             "shaped_certified"):
        bounds.get("nonsense")


def test_a_formula_bound_resolves_to_the_tube_formula(load_config):
    cfg = load_config("scenario=unicycle_gap", "bound=kohler", "delta=0.02")
    model = build_model(cfg)
    expected = tubes.compute("kohler", L=model.L, sigma=model.noise.sigma, n=3, T=cfg.T,
                             delta=0.02)
    np.testing.assert_array_equal(model.tube.radii, expected.radii)
    assert model.metric is None and model.lipschitz_source == "paper"
