"""The look-ahead unicycle: exact inversion, exactly linear q-error, its noise model and tube."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.assemble import build_model
from pipeline.errors import ParameterError
from pipeline.noise import build as build_noise
from pipeline.sim.coverage import CHECK_DELTAS, check_coverage
from pipeline.sim.rollout import error_norms
from pipeline.systems import UnicycleLookahead, build
from tests.test_systems import assert_jacobians_match

SYSTEM = UnicycleLookahead()
coordinate = st.floats(-4.0, 4.0)
angle = st.floats(-math.pi, math.pi)
command = st.floats(-2.0, 2.0)


def _state(qx, qy, theta):
    return np.array([qx, qy, theta])


@settings(max_examples=200, deadline=None)
@given(coordinate, coordinate, angle, command, command)
def test_jacobians_match_finite_differences(qx, qy, theta, ux, uy):
    x, u = _state(qx, qy, theta), np.array([ux, uy])
    a = u - SYSTEM.gain * x[:2]
    wanted = SYSTEM.eta * (-math.sin(theta) * a[0] + math.cos(theta) * a[1]) / SYSTEM.lookahead
    # away from the switch to saturation, where f is not differentiable
    if abs(abs(wanted) - math.sin(SYSTEM.max_turn)) > 1e-3:
        assert_jacobians_match(SYSTEM, x, u, rtol=1e-5, atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(coordinate, coordinate, angle, command, command)
def test_the_body_moves_along_its_heading_and_q_follows_the_command_exactly(qx, qy, theta,
                                                                            ux, uy):
    x, u = _state(qx, qy, theta), np.array([ux, uy])
    after = SYSTEM.step(x, u)
    v, omega = SYSTEM.body_inputs(x, u)
    heading = np.array([math.cos(theta), math.sin(theta)])
    # a unicycle: the body moves η v along its heading and turns by η ω, nothing else
    np.testing.assert_allclose(SYSTEM.body_position(after),
                               SYSTEM.body_position(x) + SYSTEM.eta * v * heading, atol=1e-12)
    assert abs(SYSTEM.difference(after, x + np.array([0, 0, SYSTEM.eta * omega]))[2]) < 1e-12
    assert abs(SYSTEM.eta * omega) <= SYSTEM.max_turn + 1e-12
    np.testing.assert_allclose(np.linalg.norm(SYSTEM.body_position(x) - x[:2]),
                               SYSTEM.lookahead, rtol=1e-12)
    solvable = SYSTEM.eta * np.linalg.norm(u - SYSTEM.gain * x[:2]) <= (
        SYSTEM.lookahead * math.sin(SYSTEM.max_turn))
    if solvable:  # the sufficient condition the MPC keeps: q+ = (1 - ηk) q + η ũ to rounding
        assert SYSTEM.exactness_residual(x, u) < 1e-12


def test_saturated_steps_are_reported_by_the_residual():
    x = np.array([3.0, 0.0, math.pi / 2])  # heading across the command
    u = np.array([-2.0, 0.0])
    assert SYSTEM.exactness_residual(x, u) > 1e-3


@settings(max_examples=100, deadline=None)
@given(coordinate, coordinate, angle, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),
       st.floats(-1.0, 1.0), command, command)
def test_shared_inputs_make_the_q_error_exactly_linear_whatever_the_headings(
        qx, qy, theta, dqx, dqy, dtheta, ux, uy):
    X, x = _state(qx + dqx, qy + dqy, theta + dtheta), _state(qx, qy, theta)
    u = np.array([ux, uy])
    if max(SYSTEM.exactness_residual(X, u), SYSTEM.exactness_residual(x, u)) > 0:
        return  # a saturated step: outside the model (the MPC's constraint excludes it)
    e_after = SYSTEM.step(X, u)[:2] - SYSTEM.step(x, u)[:2]
    np.testing.assert_allclose(e_after, SYSTEM.error_model(1.0).L * (X[:2] - x[:2]),
                               atol=1e-12)


def test_noise_on_q_has_the_stated_bias_and_sub_gaussian_parameter():
    """ν = w_p + ℓ(h(θ + w_θ) - h(θ)) for Gaussian w: its mean has norm ℓ(1 - e^{-σ²/2}) <= ℓσ²/2,
    and its centred part's MGF stays below exp(λ²σ_q²/2), σ_q² = (1 + ℓ²)σ², but not below
    exp(λ²σ²/2) across the heading (a test that can fail: with ℓ = 1 the two differ by 2x)."""
    rng = np.random.default_rng(0)
    system = UnicycleLookahead(lookahead=1.0, gain=0.4)
    variance = 0.25
    noise = build_noise("gaussian", 3, variance=variance)
    state = np.array([0.5, -0.2, 0.7])
    samples = noise.sample(rng, (400_000,))
    nu = system.add_noise(np.broadcast_to(state, samples.shape), samples)[:, :2] - state[:2]
    model = system.error_model(noise.sigma)
    mean = nu.mean(axis=0)
    exact_bias = system.lookahead * (1 - math.exp(-variance / 2))
    assert np.linalg.norm(mean) == pytest.approx(exact_bias, abs=3e-3)
    assert exact_bias <= model.bias
    centred = nu - mean
    across = np.array([-math.sin(state[2]), math.cos(state[2])])
    lam = 2.0
    for direction in (across, np.array([math.cos(state[2]), math.sin(state[2])])):
        mgf = np.mean(np.exp(lam * centred @ direction))
        assert mgf <= math.exp(lam**2 * model.sigma**2 / 2) * 1.01
    mgf_across = np.mean(np.exp(lam * centred @ across))
    assert mgf_across > math.exp(lam**2 * noise.sigma**2 / 2) * 1.1


@pytest.mark.slow
@pytest.mark.parametrize("noise_kind", ["gaussian", "uniform"])
def test_q_tube_covers_under_a_state_feedback_at_detectable_deltas(load_config, noise_kind):
    """20 000 error paths under a nonlinear feedback of X (shared input): every tube choice
    is consistent at δ = 0.3, 0.1, 0.03 by its Clopper-Pearson interval."""
    system = SYSTEM

    def policy(states, t):  # smooth, keeps ‖ũ - kq‖ <= 0.8 (solvable), depends on X
        return system.gain * states[:, :2] + 0.8 * np.stack(
            [np.sin(3 * states[:, 2] + t), np.cos(2 * states[:, 0])], axis=-1) / math.sqrt(2)

    for bound in ("liu", "kohler", "kohler_union"):
        cfg = load_config("system=unicycle_lookahead", f"noise={noise_kind}", f"bound={bound}")
        model = build_model(cfg)
        errors = error_norms(system, model.noise, np.array(cfg.system.x0), cfg.T, 20_000,
                             np.random.default_rng(1), policy)
        for delta in CHECK_DELTAS:
            tube = build_model(load_config("system=unicycle_lookahead", f"noise={noise_kind}",
                                           f"bound={bound}", f"delta={delta}")).tube
            check = check_coverage(errors, tube)
            assert check.verdict == "consistent", check


def test_the_check_flags_a_q_tube_without_the_look_ahead_terms(load_config):
    """The same paths against a tube that is too small (60% of the empirical 0.9-quantile
    envelope): flagged violated, so the check above could fail."""
    cfg = load_config("system=unicycle_lookahead", "delta=0.1")
    model = build_model(cfg)
    errors = error_norms(SYSTEM, model.noise, np.array(cfg.system.x0), cfg.T, 5000,
                         np.random.default_rng(2))
    too_small = type(model.tube)("too_small", 0.6 * np.quantile(errors, 0.9, axis=0),
                                 trajectory_level=True, guaranteed=False, delta=0.1)
    assert check_coverage(errors, too_small).verdict == "violated"


def test_the_tube_adds_the_bias_drift_and_the_body_margin(load_config):
    model = build_model(load_config("system=unicycle_lookahead", "delta=1e-3"))
    exact = model.system.error_model(model.noise.sigma)
    assert model.L == pytest.approx(0.96) and exact.n == 2
    assert exact.sigma == pytest.approx(model.noise.sigma * math.sqrt(1 + 0.2**2))
    assert model.tube.coordinates == (0, 1) and model.tube.margin == pytest.approx(0.2)
    assert model.erosion.max_reach == pytest.approx(model.tube.max_radius + 0.2)
    # the prototype's figure: 2 (ℓ + max r_q) = 0.934 at δ = 1e-3
    assert 2 * model.erosion.max_reach == pytest.approx(0.934, abs=2e-3)


def test_the_look_ahead_system_rejects_a_sampled_or_given_lipschitz_constant(load_config):
    for choice in ("lipschitz=estimated", "lipschitz=0.5"):
        with pytest.raises(ParameterError, match="lipschitz"):
            build_model(load_config("system=unicycle_lookahead", choice))
    with pytest.raises(ParameterError, match="bound"):
        build_model(load_config("system=unicycle_lookahead", "bound=liu_metric"))


@pytest.mark.parametrize(("key", "value"), [("gain", 20.0), ("lookahead", 0.0),
                                            ("max_turn", 2.0), ("sides", 3)])
def test_bad_parameters_are_named(key, value):
    with pytest.raises(ParameterError, match=f"system.{key}"):
        build("unicycle_lookahead", **{key: value})


def _noise_free(load_config, *overrides):
    from pipeline.tasks.closed_loop import run_closed_loop
    cfg = load_config("scenario=unicycle_lookahead_gap", "sim.noise=false", *overrides)
    return run_closed_loop(cfg, {})


@pytest.mark.slow
def test_the_gap_fits_our_tube_at_1e5_and_not_the_per_time_bound_at_002(load_config):
    """The paper's claim on a system whose L is exact: d_min = 1.04, our tube feasible at
    every step at δ = 1e-5, the per-time bound without a plan at δ = 0.02."""
    ours = _noise_free(load_config, "delta=1e-5")
    measured = ours.summary.measured
    assert measured.feasible_every_step and measured.fallback_count == 0
    assert 2 * ours.erosion.max_reach < 1.04 < 2 * _noise_free(
        load_config, "bound=kohler", "delta=0.02").erosion.max_reach
    kohler = _noise_free(load_config, "bound=kohler", "delta=0.02").summary.measured
    assert not kohler.feasible_every_step and kohler.no_plan_count > 0
    # every applied step kept the inversion exact and the body clear of the true obstacles
    assert measured.exactness_max_residual < 1e-12 and measured.min_clearance_actual > 0
    # and its solvability rows strictly, as the Monte Carlo judges them: the first plan binds
    # them at t = 0, where the actual state is the nominal one (a plan kept only within the
    # check's tolerance exceeded them by 3e-10 in every trajectory)
    assert measured.path_safety_rate == 1.0 and measured.path_max_excess <= 0.0


def test_path_constraints_are_the_same_program_on_both_backends(load_config):
    """The first step (phase 1 and the SCP, the solvability rows active at the start) from
    the hand-laid Clarabel program and from the CVXPY reference."""
    from pipeline.assemble import build_controller_factory
    plans = []
    for backend in ("direct", "cvxpy"):
        cfg = load_config("scenario=unicycle_lookahead_gap", "delta=1e-3",
                          f"mpc.backend={backend}")
        controller = build_controller_factory(cfg, build_model(cfg))()
        x0 = cfg.scenario.start
        plans.append(controller.step(x0, x0, 0))
    direct, reference = plans
    assert direct.status == reference.status == "solved"
    np.testing.assert_allclose(direct.plan_u, reference.plan_u, atol=5e-3)
    assert direct.objective == pytest.approx(reference.objective, rel=1e-4)
    # the rows bind: the plan uses the speed the look-ahead point is allowed
    speeds = np.linalg.norm(direct.plan_u - 0.4 * direct.plan_x[:-1, :2], axis=1)
    polygon = UnicycleLookahead().speed_limit * math.cos(math.pi / 16)
    assert speeds.max() > 0.9 * polygon
