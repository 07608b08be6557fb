"""The condensed dense QP (``mpc.backend=daqp``) solves the sparse program's subproblems."""

from __future__ import annotations

import copy
import functools
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_mpc import raw_config

from pipeline import compose, config
from pipeline.assemble import build_model
from pipeline.errors import ParameterError
from pipeline.mpc import SetErosionMPC, SolverStatus
from pipeline.mpc import dense as dense_module
from pipeline.mpc.condense import predictions, predictions_reference
from pipeline.mpc.dense import DenseQPRestriction
from pipeline.mpc.direct import DirectRestriction
from pipeline.sim.rollout import closed_loop
from pipeline.terminal import BallTerminal


def test_compiled_condensing_equals_the_numpy_recursion():
    rng = np.random.default_rng(0)
    for m, n, p in ((1, 3, 2), (7, 6, 2), (20, 6, 2)):
        A = rng.normal(size=(m, n, n)) / np.sqrt(n)
        B, c, x0 = rng.normal(size=(m, n, p)), rng.normal(size=(m, n)), rng.normal(size=n)
        for kernel, reference in zip(predictions(A, B, c, x0),
                                     predictions_reference(A, B, c, x0), strict=True):
            np.testing.assert_allclose(kernel, reference, rtol=0, atol=1e-12)
        # and the map is the rollout of the affine dynamics
        G, d = predictions(A, B, c, x0)
        u = rng.normal(size=(m, p))
        x = x0
        for k in range(m):
            x = A[k] @ x + B[k] @ u[k] + c[k]
        np.testing.assert_allclose(G[m] @ u.ravel() + d[m], x, atol=1e-10)


@functools.cache
def recorded_quadrotor_subproblems() -> tuple:
    """The hard subproblems of 400 noisy closed-loop steps of the paper's quadrotor scenario
    (Clarabel path), with the controller that posed them."""
    cfg = compose.load("scenario=quadrotor_obstacle", "mpc.backend=direct", "T=400")
    model = build_model(cfg)
    controller = SetErosionMPC(model.system, cfg.scenario, model.erosion, cfg.mpc)
    recorded = []
    original = DirectRestriction.set

    def record(self, data):
        if self.soft is None:
            recorded.append((self.m, copy.deepcopy(data)))
        return original(self, data)

    DirectRestriction.set = record
    try:
        closed_loop(model.system, controller, model.noise, cfg.scenario.start, cfg.T,
                    np.random.default_rng(3))
    finally:
        DirectRestriction.set = original
    return controller, tuple(recorded[::4])


def _compare(spec_of, recorded) -> tuple[int, int]:
    """Solve every recorded subproblem both ways; returns (compared, cone active)."""
    problems: dict[int, tuple] = {}
    compared = active = 0
    for m, data in recorded:
        if m not in problems:
            spec = spec_of(m)
            problems[m] = DirectRestriction(spec, {"max_threads": 1}), DenseQPRestriction(spec)
        sparse, dense = problems[m]
        sparse.set(data)
        dense.set(data)
        status = sparse.solve()
        assert dense.solve() == status
        if status != SolverStatus.OPTIMAL:
            continue
        a, b = sparse.solution(), dense.solution()
        assert abs(a.objective - b.objective) <= 1e-6 * max(1.0, abs(a.objective)), m
        np.testing.assert_allclose(b.u, a.u, atol=1e-3)
        compared += 1
        active += dense._multiplier > 0
    return compared, active


@pytest.mark.slow
def test_dense_qp_agrees_with_clarabel_on_recorded_quadrotor_subproblems():
    controller, recorded = recorded_quadrotor_subproblems()
    compared, active = _compare(lambda m: controller.spec(m), recorded)
    assert compared >= 90
    assert active >= 20, "the terminal ellipsoid was never active: the multiplier is untested"


@pytest.mark.slow
def test_dense_qp_agrees_with_clarabel_with_a_terminal_ball():
    controller, recorded = recorded_quadrotor_subproblems()
    # a ball the early plans end in and the later ones cannot reach: the subproblems are
    # optimal with the ball inactive or active, or infeasible (statuses compared too)
    ball = BallTerminal(np.array([-1.45, 0.9]), 0.1, 2)
    compared, active = _compare(lambda m: replace(controller.spec(m), terminal=ball),
                                recorded)
    assert 100 <= compared < len(recorded) and active >= 5


def test_dense_qp_reports_an_infeasible_subproblem_as_clarabel_does():
    controller, recorded = recorded_quadrotor_subproblems()
    m, data = recorded[10]
    spec = controller.spec(m)
    # the obstacle's half-space pushed 100 further than any input can reach
    data = replace(data, offsets=data.offsets + 100.0)
    sparse, dense = DirectRestriction(spec), DenseQPRestriction(spec)
    sparse.set(data)
    dense.set(data)
    assert sparse.solve() == SolverStatus.INFEASIBLE
    assert dense.solve() == SolverStatus.INFEASIBLE


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_a_dropped_row_holds_at_every_vertex_of_the_box(seed):
    """Rows the screen drops hold on the whole box (checked at its 16 vertices, where a
    linear row takes its extremes); rows leaning on an unbounded coordinate are kept."""
    rng = np.random.default_rng(seed)
    size, n_rows, inf = 4, 30, 1e30
    lower = rng.uniform(-1.0, 0.0, size)
    upper = lower + rng.uniform(0.0, 1.0, size)
    unbounded = rng.random(size) < 0.2
    lower[unbounded], upper[unbounded] = -inf, inf
    rows = rng.normal(size=(n_rows, size)) * (rng.random((n_rows, size)) < 0.7)
    low = rng.normal(scale=2.0, size=n_rows)
    high = low + rng.uniform(0.0, 4.0, n_rows)
    low[rng.random(n_rows) < 0.3] = -inf
    high[rng.random(n_rows) < 0.3] = inf
    kept = dense_module._reachable(rows, low, high, lower, upper)
    vertices = np.array(np.meshgrid(*[(a, b) for a, b in zip(lower, upper, strict=True)],
                                    indexing="ij")).reshape(size, -1).T
    values = rows @ np.where(np.abs(vertices) < inf, vertices, 0.0).T   # (rows, vertices)
    for i in np.flatnonzero(~kept):
        assert not np.any(rows[i, unbounded]), "a row on an unbounded coordinate was dropped"
        assert np.all(values[i] >= low[i]) and np.all(values[i] <= high[i])
    # and the screen drops what it can: a row that holds with room to spare on the box
    centre = np.where(unbounded, 0.0, 0.5 * (lower + upper))
    loose = np.where(unbounded, 0.0, rows[0])[None]
    value = float(loose[0] @ centre)
    spread = float(np.abs(loose[0]) @ np.where(unbounded, 0.0, 0.5 * (upper - lower)))
    assert not dense_module._reachable(loose, np.array([value - spread - 0.1]),
                                       np.array([value + spread + 0.1]), lower, upper)[0]


def _solve_recorded(controller, recorded) -> list[tuple[SolverStatus, np.ndarray | None, int]]:
    """Each recorded subproblem's status, inputs (if optimal) and the rows DAQP was given."""
    problems: dict[int, DenseQPRestriction] = {}
    outcomes = []
    for m, data in recorded:
        dense = problems.setdefault(m, DenseQPRestriction(controller.spec(m)))
        dense.set(data)
        status = dense.solve()
        u = dense.solution().u if status == SolverStatus.OPTIMAL else None
        outcomes.append((status, u, dense._rows[0].shape[0]))
    return outcomes


def test_the_screened_qp_has_the_unscreened_optimum(monkeypatch):
    controller, recorded = recorded_quadrotor_subproblems()
    screened = _solve_recorded(controller, recorded[:60])
    monkeypatch.setattr(dense_module, "_reachable",
                        lambda rows, *_: np.ones(rows.shape[0], dtype=bool))
    unscreened = _solve_recorded(controller, recorded[:60])
    for (status, u, rows), (status_all, u_all, rows_all) in zip(screened, unscreened,
                                                                 strict=True):
        assert status == status_all and rows <= rows_all
        if u is not None:
            np.testing.assert_allclose(u, u_all, atol=1e-8)
    dropped = sum(all_rows - rows for (*_, rows), (*_, all_rows) in zip(screened, unscreened,
                                                                        strict=True))
    assert dropped > 0, "the screen never dropped a row: the comparison shows nothing"


def test_daqp_backend_needs_a_quadratic_cost():
    with pytest.raises(ParameterError, match=r"mpc\.backend"):
        config.parse(raw_config("mpc.backend=daqp"))
    spec = replace(recorded_quadrotor_subproblems()[0].spec(5),
                   cost=config.parse(raw_config()).mpc.cost)
    with pytest.raises(ValueError, match="quadratic"):
        DenseQPRestriction(spec)


def test_daqp_backend_keeps_phase_one_on_clarabel():
    controller = recorded_quadrotor_subproblems()[0]
    mpc = SetErosionMPC(controller.system, controller.scenario, controller.erosion,
                        replace(controller.settings, backend="daqp"))
    assert isinstance(mpc.problem(20), DenseQPRestriction)
    assert isinstance(mpc.problem(20, soft=True), DirectRestriction)


def test_a_back_off_never_shrinks_the_terminal_set_to_a_point():
    """mpc.rti_backoff (0.03) above a terminal radius (0.02) used to leave a radius of 0,
    and the dense QP's multiplier search divided by it (ZeroDivisionError)."""
    from pipeline.mpc.terminal_forms import dense_form
    from pipeline.terminal import BallTerminal

    terminal = BallTerminal(center=np.zeros(2), radius=0.02, p=1)
    form = dense_form(terminal, 3, (0, 1))
    assert form.radius(0.03) == pytest.approx(0.01)
    assert form.radius(0.005) == pytest.approx(0.015)
    assert form.radius(0.0) == 0.02


def test_dense_qp_agrees_with_clarabel_with_a_terminal_ellipsoid():
    """The ellipsoid ‖S (p - c)‖ <= r, S not diagonal: the condensed cone and the sparse SOC
    rows give the same plans and statuses."""
    from pipeline.terminal import EllipsoidTerminal

    controller, recorded = recorded_quadrotor_subproblems()
    angle = 0.4
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    shape = rotation @ np.diag([1.0, 3.0]) @ rotation.T
    ellipsoid = EllipsoidTerminal(np.array([-1.45, 0.9]), 0.3, 2, shape=shape)
    compared, active = _compare(lambda m: replace(controller.spec(m), terminal=ellipsoid),
                                recorded[:40])
    assert compared >= 10 and active >= 1
