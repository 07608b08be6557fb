"""The set-erosion MPC on the unicycle gap scenario: DPP, safety, terminal set, fallbacks."""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline import assemble, config
from pipeline.compose import compose_raw
from pipeline.errors import ParameterError
from pipeline.mpc import SetErosionMPC, StepStatus
from pipeline.run import flatten
from pipeline.sinks.parquet import RUNS_SCHEMA, STEPS_SCHEMA, runs_schema, write_table
from pipeline.sinks.rerun import ENTITY_PATHS, log_closed_loop, recorded_entity_paths
from pipeline.tasks.closed_loop import run_closed_loop


def raw_config(*overrides: str) -> dict:
    return compose_raw("scenario=unicycle_gap", *overrides)


@functools.cache
def gap_run(*overrides: str):
    raw = raw_config(*overrides)
    cfg = config.parse(raw)
    return cfg, run_closed_loop(cfg, flatten(raw))


def test_reference_problem_is_dpp_for_every_horizon_and_variant():
    cfg = config.parse(raw_config("mpc.backend=cvxpy"))
    result = gap_run()[1]
    controller = SetErosionMPC(assemble.build_system(cfg.system), cfg.scenario, result.tube.radii,
                               cfg.mpc)
    for m in (1, 7, 20):
        for soft in (False, True):
            assert controller.problem(m, soft=soft).is_dpp()


@pytest.mark.parametrize("noise", ["sim.noise=false", "sim.noise=true"])
def test_mpc_nominal_is_safe_where_the_stabiliser_alone_is_not(noise):
    cfg, result = gap_run(noise)
    row = result.runs.iloc[0]
    assert row["feasible_every_step"] and row["fallback_count"] == 0
    # every nominal state, on the true dynamics, is outside every inflated obstacle
    assert row["min_clearance_nominal_inflated"] >= -1e-6
    assert (result.steps["plan_clearance"].iloc[:-1] >= -1e-6).all()
    # the stabiliser alone runs the nominal into the eroded margin (Fig. 1(c))
    assert row["stabiliser_min_clearance_inflated"] < -0.1
    # the real state of this seed stays clear of the true obstacles
    assert row["min_clearance_actual"] > 0
    # Assumption 3.1 / terminal constraint: x_T in X_f
    assert row["terminal_reached"]
    assert cfg.scenario.terminal.contains(result.loop.x[-1], None, result.tube.max_radius)
    if noise == "sim.noise=false":
        np.testing.assert_allclose(result.loop.X, result.loop.x)


def test_horizon_shrinks_near_T():
    cfg, result = gap_run("sim.noise=false")
    horizons = result.steps["horizon"].iloc[:-1].to_numpy()
    expected = np.minimum(cfg.mpc.horizon, cfg.T - np.arange(cfg.T))
    np.testing.assert_array_equal(horizons, expected)
    assert all(s.plan_u.shape[0] == h for s, h in zip(result.loop.steps, expected, strict=True))


def test_a_gap_too_narrow_is_reported_infeasible_without_a_crash():
    _, result = gap_run("scenario.d_min=0.3", "T=12", "mpc.horizon=12")
    row = result.runs.iloc[0]
    assert not row["feasible_every_step"]
    assert row["fallback_count"] + row["no_plan_count"] == 12
    assert set(result.steps["status"].iloc[:-1]) <= {StepStatus.FALLBACK, StepStatus.NO_PLAN}
    assert set(result.steps["solver_status"].iloc[:-1]) == {"infeasible"}


def test_fallback_shifts_the_previous_verified_plan(monkeypatch):
    cfg = config.parse(raw_config("sim.noise=false"))
    system = assemble.build_system(cfg.system)
    radii = gap_run("sim.noise=false")[1].tube.radii
    controller = SetErosionMPC(system, cfg.scenario, radii, cfg.mpc)
    x0 = cfg.scenario.start
    first = controller.step(x0, x0, 0)
    assert first.status == StepStatus.SOLVED
    x1 = system.step(x0, first.u)
    monkeypatch.setattr(type(controller.problem(20)), "solve", lambda self, *a, **k:
                        "infeasible")
    second = controller.step(x1, x1, 1)
    assert second.status == StepStatus.FALLBACK and second.fallback
    np.testing.assert_allclose(second.u, first.plan_u[1])
    np.testing.assert_allclose(second.plan_u[-1], controller.terminal.terminal_input(None))
    # Thm 1a: the shifted plan is still feasible for the nominal
    assert second.plan_clearance >= -1e-6
    np.testing.assert_allclose(second.plan_x[:-1], first.plan_x[1:], atol=1e-9)


def test_bad_scenarios_are_rejected_in_one_line():
    for override, field in (("scenario.terminal.radius=5", "scenario.terminal.radius"),
                            ("scenario.obstacles=[{kind:circle,center:[2.0,3.5],radius:0.4}]",
                             "scenario.start"),
                            ("scenario.obstacles=[{kind:circle,center:[0.1,0.0],radius:0.4}]",
                             "scenario.goal"),
                            ("scenario.obstacles=[{kind:polygon,vertices:[[0,0],[1,1],[2,2]]}]",
                             "scenario.obstacles[0].vertices"),
                            ("scenario.layout.radius=-1", "scenario.layout.radius"),
                            ("mpc.horizon=0", "mpc.horizon"),
                            ("mpc.solver=NOPE", "mpc.solver")):
        with pytest.raises(ParameterError) as info:
            cfg = config.parse(raw_config(override))
            run_closed_loop(cfg, {})
        assert info.value.field == field, override


def test_tables_and_recording(tmp_path):
    cfg, result = gap_run("sim.noise=true")
    runs = write_table(result.runs, tmp_path / "runs.parquet", runs_schema(result.runs))
    steps = write_table(result.steps, tmp_path / "steps.parquet", STEPS_SCHEMA)
    runs_read = pq.read_schema(runs).remove_metadata()
    assert runs_read.names[:len(RUNS_SCHEMA)] == RUNS_SCHEMA.names
    assert all(runs_read.field(f.name).type == f.type for f in RUNS_SCHEMA)
    assert all(name.startswith("cfg.") for name in runs_read.names[len(RUNS_SCHEMA):])
    assert "cfg.scenario.d_min" in runs_read.names and "cfg.delta" in runs_read.names
    assert pq.read_schema(steps).remove_metadata() == STEPS_SCHEMA
    assert pq.read_metadata(steps).num_rows == cfg.T + 1
    rrd = log_closed_loop(tmp_path / "recording.rrd", scenario=cfg.scenario,
                          radii=result.tube.radii, X=result.loop.X, x=result.loop.x,
                          steps=result.loop.steps,
                          stage_cost=result.steps["stage_cost"].to_numpy(),
                          clearance_actual=result.steps["clearance_actual"].to_numpy(),
                          clearance_nominal=result.steps["clearance_nominal_inflated"].to_numpy(),
                          stabiliser_nominal=result.stabiliser_nominal)
    assert rrd.stat().st_size > 10_000
    paths = recorded_entity_paths(rrd)
    assert set(ENTITY_PATHS) <= paths
    assert {f"world/obstacles/{k}" for k in range(len(cfg.scenario.obstacles))} <= paths


def test_same_seed_same_rows():
    raw = raw_config("sim.noise=true", "T=8", "mpc.horizon=8")
    a = run_closed_loop(config.parse(raw), {})
    b = run_closed_loop(config.parse(raw), {})
    np.testing.assert_array_equal(a.loop.X, b.loop.X)
    cols = ["t", "r_t", "status", "stage_cost", "clearance_actual"]
    assert a.steps[cols].equals(b.steps[cols])


# --- the quadrotor with the hover terminal set ---------------------------------------------

QUAD_TEST = ("scenario=quadrotor_obstacle", "T=300", "sim.noise=false",
             # a small circle on the stabiliser's path within the first 0.3 s
             "scenario.obstacles=[{kind:circle,center:[-1.49,0.80],radius:0.04}]")


def quad_raw(*overrides: str) -> dict:
    return compose_raw(*QUAD_TEST, *overrides)


@functools.cache
def quad_run():
    raw = quad_raw()
    cfg = config.parse(raw)
    return cfg, run_closed_loop(cfg, flatten(raw))


@pytest.mark.slow
def test_quadrotor_reference_problem_is_dpp():
    cfg, result = quad_run()
    controller = SetErosionMPC(assemble.build_system(cfg.system), cfg.scenario, result.tube.radii,
                               replace(cfg.mpc, backend="cvxpy"))
    for soft in (False, True):
        assert controller.problem(20, soft=soft).is_dpp()


def test_quadrotor_mpc_avoids_what_the_stabiliser_hits():
    cfg, result = quad_run()
    row = result.runs.iloc[0]
    assert row["feasible_every_step"]
    assert row["min_clearance_nominal_inflated"] >= -1e-6
    assert row["stabiliser_min_clearance_inflated"] < 0
    assert np.min(cfg.scenario.min_clearance(result.stabiliser_nominal[:, :2])) < 0  # a hit
    # x_T is in the hover set of the last plan's hover point, which is safe and reachable
    last = result.loop.steps[-1]
    terminal = cfg.scenario.terminal
    assert row["terminal_reached"]
    assert terminal.level_of(result.loop.x[-1], last.witness) <= terminal.level * (1 + 1e-6)
    assert np.all(np.abs(terminal.terminal_input(last.witness)) <= 3.0 + 1e-9)


def test_hover_terminal_set_checks():
    with pytest.raises(ParameterError) as info:
        run_closed_loop(config.parse(quad_raw("scenario.terminal.level=1e5")), {})
    assert info.value.field == "scenario.terminal.level"
    with pytest.raises(ParameterError) as info:
        config.parse(raw_config("scenario.terminal.kind=hover"))
    assert info.value.field == "scenario.terminal.kind"


def test_a_tube_with_no_room_for_the_terminal_set_is_an_error_or_an_infeasible_row():
    overrides = ("bound=kohler", "delta=1e-5")
    with pytest.raises(ParameterError) as info:
        run_closed_loop(config.parse(raw_config(*overrides)), {})
    assert info.value.field == "scenario.terminal.radius" and "Assumption 3.1" in str(info.value)
    result = run_closed_loop(config.parse(raw_config(*overrides, "sim.record_setup_errors=true")),
                             {})
    row = result.runs.iloc[0]
    assert not row["feasible_every_step"] and row["n_trajectories"] == 0
    assert "Assumption 3.1" in row["setup_error"] and result.loop is None
