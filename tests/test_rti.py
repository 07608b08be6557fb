"""Real-time iteration (mpc.scheme=rti): Thm 1 kept, agreement with the SCP, the re-used t = 0."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.assemble import build_controller_factory, build_model
from pipeline.mpc import RealTimeMPC, SetErosionMPC, StepStatus
from pipeline.sim.rollout import closed_loop


def _loops(cfg, model, seeds, controller=None, **settings):
    cfg = replace(cfg, mpc=replace(cfg.mpc, **settings))
    controller = controller or build_controller_factory(cfg, model)()
    return controller, [closed_loop(model.system, controller, model.noise, cfg.scenario.start,
                                    cfg.T, np.random.default_rng(seed)) for seed in seeds]


@pytest.mark.parametrize("scenario", ["scenario=unicycle_gap", "scenario=quadrotor_obstacle"])
def test_rti_applies_only_verified_plans_or_the_shifted_verified_plan(load_config, scenario):
    cfg = load_config(scenario, "T=40", "delta=1e-2")
    model = build_model(cfg)
    controller, loops = _loops(cfg, model, range(4), scheme="rti")
    assert isinstance(controller, RealTimeMPC)
    for loop in loops:
        previous = None
        for t, step in enumerate(loop.steps):
            # every applied plan's nominal rollout is re-checked here on the true sets
            check = controller.verified(step.plan_x, t, step.witness, step.plan_u)
            assert check.ok, (t, step.status, check.clearance)
            if step.status == StepStatus.FALLBACK:  # Thm 1a: the previous plan, shifted
                terminal = controller.terminal.terminal_input(previous.witness)
                expected = np.vstack([previous.plan_u[1:], terminal[None]])[:step.horizon]
                np.testing.assert_array_equal(step.plan_u, expected)
            else:
                assert step.status == StepStatus.SOLVED
            np.testing.assert_array_equal(step.u, step.plan_u[0])
            previous = step
        # after t = 0 one subproblem per step, a few more only when a plan is rejected
        later = [s.iterations for s in loop.steps[1:]]
        assert max(later) <= 1 + cfg.mpc.rti_retries and np.mean(later) < 1.5


@pytest.mark.slow
def test_rti_agrees_with_the_scp_on_safety_and_cost(load_config):
    cfg = load_config("scenario=unicycle_gap")
    model = build_model(cfg)
    seeds = range(24)
    _, scp = _loops(cfg, model, seeds, scheme="scp")
    _, rti = _loops(cfg, model, seeds, scheme="rti")
    for loops in (scp, rti):
        assert all(np.all(cfg.scenario.min_clearance(loop.X[:, :2]) > 0) for loop in loops)
    cost = {name: np.mean([cfg.mpc.cost.stage(loop.X[:-1], loop.u, cfg.scenario.goal).sum()
                           for loop in loops]) for name, loops in (("scp", scp), ("rti", rti))}
    assert cost["rti"] == pytest.approx(cost["scp"], rel=0.02)
    fallbacks = sum(s.status == StepStatus.FALLBACK for loop in rti for s in loop.steps)
    assert fallbacks <= 0.01 * sum(len(loop.steps) for loop in rti)


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["scp", "rti"])
def test_a_reused_first_step_gives_the_trajectories_a_fresh_controller_gives(load_config,
                                                                            scheme):
    cfg = load_config("scenario=unicycle_gap", "T=20", "mpc.horizon=15")
    model = build_model(cfg)
    shared, kept = _loops(cfg, model, range(3), scheme=scheme, reuse_first_step=True)
    assert isinstance(shared, SetErosionMPC)
    for seed, loop in zip(range(3), kept, strict=True):
        _, (fresh,) = _loops(cfg, model, [seed], scheme=scheme, reuse_first_step=True)
        np.testing.assert_array_equal(loop.u, fresh.u)
        np.testing.assert_array_equal([s.objective for s in loop.steps],
                                      [s.objective for s in fresh.steps])
        # the re-used step did its work once: later trajectories spend no solver time on it
        assert (loop.steps[0].solve_time == 0.0) == (seed > 0)
