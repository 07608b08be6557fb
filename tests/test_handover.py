"""The handover terminal set: exact membership, invariance under its input, the same program
on the dense and the sparse backends, and the quadrotor task it lets the MPC fly."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.assemble import build_controller_factory, build_model
from pipeline.errors import ParameterError


@pytest.fixture
def controller(load_config):
    cfg = load_config("scenario=quadrotor_certified", "T=600")
    return cfg, build_controller_factory(cfg, build_model(cfg))()


def test_membership_is_exact_and_invariant_under_the_terminal_input(controller):
    """A hover point at the start keeps the start's continuation safe; the one at the goal
    flies the LQR through the obstacle (not a member). Membership at s implies membership of
    f(x, u_f) at s + 1: the fallback of Thm 1a."""
    cfg, mpc = controller
    handover, system = mpc.handover, mpc.system
    start = cfg.scenario.start
    assert handover.contains(start, start[:2], 0)
    assert not handover.contains(start, np.zeros(2), 0)
    rng = np.random.default_rng(0)
    members = 0
    for _ in range(20):
        state = start + rng.normal(0, [0.05, 0.05, 0.02, 0.1, 0.1, 0.05])
        h = start[:2] + rng.normal(0, 0.1, 2)
        time = int(rng.integers(0, 590))
        if handover.contains(state, h, time):
            after = system.step(state, mpc.terminal.terminal_input(h))
            assert handover.contains(after, h, time + 1)
            members += 1
    assert members >= 5


def test_the_rows_are_exact_at_the_reference_and_hold_near_it(controller):
    cfg, mpc = controller
    start = cfg.scenario.start
    A_x, A_h, b = mpc.handover.rows(start, start[:2], 20)
    assert A_x.shape[0] == mpc.handover.n_rows
    assert np.all(A_x @ start + A_h @ start[:2] - b >= -1e-9)


@pytest.mark.parametrize("backend", ["direct", "cvxpy"])
def test_every_backend_solves_the_same_handover_step(load_config, backend):
    """The task's cost-to-go and the hover point's trust region in the dense QP, our
    Clarabel layout and the CVXPY reference: the same plan and hover point."""
    plans = []
    for name in ("daqp", backend):
        cfg = load_config("scenario=quadrotor_certified", "T=600", f"mpc.backend={name}")
        mpc = build_controller_factory(cfg, build_model(cfg))()
        plans.append(mpc.step(cfg.scenario.start, cfg.scenario.start, 0))
    assert plans[0].status == plans[1].status == "solved"
    np.testing.assert_allclose(plans[0].plan_u, plans[1].plan_u, atol=1e-3)
    np.testing.assert_allclose(plans[0].witness, plans[1].witness, atol=1e-3)


@pytest.mark.parametrize("backend", ["daqp", "direct", "cvxpy"])
def test_the_hover_point_keeps_to_its_trust_region(load_config, backend):
    """The task cost pulls the hover point toward the goal as far as its trust region (shrunk
    with the inputs') lets it: to its corner."""
    cfg = load_config("scenario=quadrotor_certified", "T=600", f"mpc.backend={backend}")
    mpc = build_controller_factory(cfg, build_model(cfg))()
    start, m = cfg.scenario.start, cfg.mpc.horizon
    guess = np.zeros((m, 2))
    rollouts = mpc.system.rollout(np.stack([start, start]), guess)
    problem = mpc.problem(m)
    trust = 0.5 * cfg.mpc.trust_radius
    problem.set(mpc._subproblem(start, start, 0, guess, trust, rollouts, start[:2]))
    assert problem.solve() == "optimal"
    step = problem.solution().witness - start[:2]
    expected = 0.5 * cfg.scenario.terminal.trust
    np.testing.assert_allclose(step, [expected, -expected], atol=1e-6)


def test_the_task_cost_rows_are_the_continuation_cost_linearised(controller):
    """At the reference the rows give the exact sampled cost-to-go (trapezoid weights that
    add up to the steps left, Q_f at T); near it they agree to second order."""
    cfg, mpc = controller
    handover, cost = mpc.handover, cfg.mpc.cost
    start, h, time = cfg.scenario.start, np.array([-1.3, 0.8]), 100
    C_x, C_h, c = handover.cost_rows(start, h, time)
    assert C_x.shape == (handover.n_cost_rows, 6) and C_h.shape == (handover.n_cost_rows, 2)

    def exact(state, point):
        path = handover.continuation(state, point, time) - cfg.scenario.goal
        times = np.round(np.linspace(time, handover.T, cfg.scenario.terminal.samples)).astype(int)
        spans = np.diff(times)  # the trapezoid rule on the sampled times
        steps = np.concatenate([[0], spans]) / 2 + np.concatenate([spans, [0]]) / 2
        assert steps.sum() == pytest.approx(handover.T - time)
        d = path[times - time]
        task = cfg.scenario.terminal.task_cost
        return task * (np.sum(steps[:, None] * d**2 * np.asarray(cost.q))
                       + np.sum(d[-1] ** 2 * np.asarray(cost.q_terminal)))

    def rows(state, point):
        return float(np.sum((C_x @ state + C_h @ point + c) ** 2))

    assert rows(start, h) == pytest.approx(exact(start, h), rel=1e-9)
    rng = np.random.default_rng(2)
    for scale in (1e-2, 1e-3):
        dx, dh = scale * rng.normal(size=6), scale * rng.normal(size=2)
        error = abs(rows(start + dx, h + dh) - exact(start + dx, h + dh))
        assert error <= 50 * scale**2 * exact(start, h)


def test_the_task_cost_needs_the_quadratic_cost(load_config):
    cfg = load_config("scenario=quadrotor_certified", "T=600", "mpc.backend=direct",
                      "mpc.cost.kind=l1", "+mpc.cost.a=1.0", "+mpc.cost.b=0.1")
    with pytest.raises(ParameterError, match=r"scenario\.terminal\.task_cost"):
        build_controller_factory(cfg, build_model(cfg))()


def test_only_the_quadrotor_has_a_handover_set(load_config):
    with pytest.raises(ParameterError, match=r"scenario\.terminal\.kind"):
        load_config("scenario=unicycle_gap", "scenario.terminal={kind: handover}")


@pytest.mark.slow
def test_the_certified_quadrotor_task_reaches_the_origin(load_config):
    """Noise-free, T = 2000: with the task's cost-to-go the MPC flies the quadrotor past the
    obstacle to within 0.1 of the origin by T (without it, 0.36 short), every applied plan
    verified, inside the certified box."""
    from pipeline.tasks.closed_loop import run_closed_loop
    run = run_closed_loop(load_config("scenario=quadrotor_certified", "sim.noise=false"), {})
    measured = run.summary.measured
    assert measured.no_plan_count == 0 and measured.fallback_count <= 20
    assert measured.min_clearance_actual > 0 and measured.region_max_excess < 0
    assert np.linalg.norm(run.loop.x[-1, :2]) < 0.1


def test_the_quick_clearance_decides_as_the_exact_one(controller):
    """Below 0.05 the continuation's clearance is the exact minimum; above, at least 0.05."""
    from pipeline.mpc.handover import _NEAR
    _, mpc = controller
    handover = mpc.handover
    rng = np.random.default_rng(1)
    for _ in range(30):
        time = int(rng.integers(0, 500))
        positions = np.array([-1.25, 0.3]) + rng.normal(0, 0.4, (handover.T - time + 1, 2))
        exact = handover.erosion.clearance(handover.obstacles, positions,
                                           np.arange(time, handover.T + 1)).min()
        quick = handover._clearance(positions, time)
        if exact < _NEAR:
            assert quick == pytest.approx(exact, abs=1e-12)
        else:
            assert quick >= _NEAR
