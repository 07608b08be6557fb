"""The direct Clarabel path gives the CVXPY reference's answers."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
from scipy import sparse
from test_mpc import quad_raw, raw_config

from pipeline import config
from pipeline.assemble import build_controller_factory, build_model
from pipeline.erosion import as_erosion
from pipeline.mpc import SetErosionMPC, SolverStatus
from pipeline.mpc.conic import ClarabelSession, ConicTemplate
from pipeline.mpc.cvxpy_restriction import ConvexRestriction
from pipeline.sim.montecarlo import TrajectoryJudge, run_trajectories
from pipeline.sim.rollout import closed_loop

# --- the conic template ---------------------------------------------------------------------


def test_template_lays_out_the_matrix_it_was_given_and_updates_in_place():
    t = ConicTemplate()
    x, y = t.variable(2), t.variable(3)
    eq = t.rows("zero", 2)
    t.coefficients(eq, x, 1.0)
    block = t.coefficients(eq[:, None], y[None, :])  # values per solve
    le = t.rows("nonneg", 3)
    t.coefficients(le, y, -1.0)
    t.rhs(le, [1.0, 2.0, 3.0])
    t.rows("nonneg", 1)  # merged into the previous nonneg block
    program = t.compile()
    assert program.cones == [("zero", 2), ("nonneg", 4)]
    values = np.arange(6.0).reshape(2, 3) + 1
    program.set(block, values)
    dense = np.zeros((6, 5))
    dense[[0, 1], [0, 1]] = 1.0
    dense[:2, 2:] = values
    dense[[2, 3, 4], [2, 3, 4]] = -1.0
    np.testing.assert_array_equal(program.A.toarray(), dense)
    np.testing.assert_array_equal(program.b, [0, 0, 1, 2, 3, 0])
    assert sparse.isspmatrix_csc(program.A) and program.A.has_sorted_indices


def test_template_rejects_an_entry_written_twice():
    t = ConicTemplate()
    x = t.variable(2)
    rows = t.rows("zero", 2)
    t.coefficients(rows, x, 1.0)
    t.coefficients(rows[:1], x[:1], 2.0)
    with pytest.raises(ValueError, match="same entry"):
        t.compile()


def test_session_solves_a_known_qp_and_its_update():
    # min x² + y² - 2x  s.t.  x + y = b  ->  x = (b + 1)/2, y = (b - 1)/2
    t = ConicTemplate()
    v = t.variable(2)
    row = t.rows("zero", 1)
    t.coefficients(row, v, 1.0)
    t.quadratic_cost(v, 1.0)
    t.linear_cost(v[0], -2.0)
    program = t.compile()
    session = ClarabelSession(program)
    for b in (1.0, 3.0):
        program.b[row] = b
        assert session.solve() == "optimal"
        np.testing.assert_allclose(session.x, [(b + 1) / 2, (b - 1) / 2], atol=1e-7)


def test_session_rejects_unknown_settings():
    t = ConicTemplate()
    t.variable(1)
    with pytest.raises(ValueError, match=r"mpc\.solver_options\.no_such_setting"):
        ClarabelSession(t.compile(), {"no_such_setting": 1})


# --- same answers on recorded subproblems ----------------------------------------------------


def _controllers(raw: dict):
    cfg = config.parse(raw)
    model = build_model(cfg)
    tube = model.tube
    reference = SetErosionMPC(model.system, cfg.scenario, tube.radii,
                              replace(cfg.mpc, backend="cvxpy"))
    fast = SetErosionMPC(model.system, cfg.scenario, tube.radii, cfg.mpc)
    return cfg, model, reference, fast


@pytest.mark.parametrize("raw", [raw_config("seed=3"), quad_raw("T=60")],
                         ids=["unicycle", "quadrotor"])
@pytest.mark.slow
def test_fast_path_solves_the_recorded_subproblems_like_the_reference(raw, monkeypatch):
    cfg, model, reference, fast = _controllers(raw)
    recorded = []
    original = ConvexRestriction.set

    def record(self, data):
        recorded.append((self.m, self.soft is not None, copy.deepcopy(data)))
        return original(self, data)

    monkeypatch.setattr(ConvexRestriction, "set", record)
    noise = model.noise if cfg.noisy else None
    closed_loop(model.system, reference, noise, cfg.scenario.start, min(cfg.T, 60),
                np.random.default_rng(5))
    assert any(soft for _, soft, _ in recorded), "phase 1 was not exercised"
    compared = 0
    for m, soft, data in recorded[::3] + [r for r in recorded if r[1]]:
        a, b = reference.problem(m, soft), fast.problem(m, soft)
        a.set(data)
        b.set(data)
        status_a, status_b = a.solve(), b.solve()
        assert status_a == status_b
        if status_a != SolverStatus.OPTIMAL:
            continue
        # (the hover witness is free wherever the terminal set is not tight: not compared)
        sol_a, sol_b = a.solution(), b.solution()
        u_a, obj_a, u_b, obj_b = sol_a.u, sol_a.objective, sol_b.u, sol_b.objective
        # an L1 optimum need not be unique: then the objectives must agree
        assert (np.max(np.abs(u_a - u_b)) <= 1e-5
                or abs(obj_a - obj_b) <= 1e-6 * max(1.0, abs(obj_a))), (m, soft)
        compared += 1
    assert compared >= 20


@pytest.mark.slow
def test_monte_carlo_gives_the_same_safety_statistics_with_both_paths():
    raw = raw_config("sim.n_trajectories=6", "scenario.d_min=0.8")
    cfg = config.parse(raw)
    model = build_model(cfg)
    tube = model.tube
    erosion = as_erosion(tube.radii)
    judge = TrajectoryJudge(model.system, cfg.scenario, cfg.mpc.cost, erosion, model.L)

    def monte_carlo(backend: str):
        settings = replace(cfg, mpc=replace(cfg.mpc, backend=backend))
        return run_trajectories(model.system, model.noise,
                                build_controller_factory(settings, model, erosion),
                                cfg.scenario.start, cfg.T, judge, seed=cfg.seed, count=6,
                                workers=2, progress=False)

    runs = {backend: monte_carlo(backend) for backend in ("direct", "cvxpy")}

    def statistics(outcomes):
        return [(o.safe, o.feasible, o.covered_position, o.fallback_count) for o in outcomes]

    assert statistics(runs["direct"]) == statistics(runs["cvxpy"])
    # SCP iterates may part where an L1 optimum is not unique: costs agree on average
    costs = {b: np.mean([o.cost for o in r]) for b, r in runs.items()}
    assert costs["direct"] == pytest.approx(costs["cvxpy"], rel=0.02)


def _first_and_after_another(overrides: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Trajectory 1's inputs from a fresh controller, and from one that ran trajectory 2
    first (its solvers were built on trajectory 2's data)."""
    cfg, model, _, fresh = _controllers(raw_config(*overrides))
    _, _, _, used = _controllers(raw_config(*overrides))

    def run(controller, seed: int) -> np.ndarray:
        return closed_loop(model.system, controller, model.noise, cfg.scenario.start, cfg.T,
                           np.random.default_rng(seed)).u

    first = run(fresh, 1)
    run(used, 2)
    return first, run(used, 1)


@pytest.mark.slow
@pytest.mark.parametrize("equilibrate", ["false", "true"])
def test_a_trajectory_does_not_depend_on_the_trajectories_run_before_it(equilibrate):
    # without equilibration the solvers are kept across trajectories (no set-up per
    # trajectory); with it they are rebuilt at every trajectory's start
    first, again = _first_and_after_another(
        (f"mpc.solver_options.equilibrate_enable={equilibrate}",))
    np.testing.assert_array_equal(first, again)


@pytest.mark.slow
def test_keeping_an_equilibrated_solver_would_carry_history(monkeypatch):
    # the check above can fail: a solver kept with the scaling of another trajectory's data
    monkeypatch.setattr(ClarabelSession, "reset", lambda self: None)
    first, again = _first_and_after_another(("mpc.solver_options.equilibrate_enable=true",))
    assert not np.array_equal(first, again)
