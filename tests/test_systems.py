"""Dynamics, Jacobians (against finite differences), angle wrapping and noise models."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.errors import ParameterError
from pipeline.noise import GaussianNoise, UniformNoise
from pipeline.noise import build as build_noise
from pipeline.systems import Linear, PlanarQuadrotor, Unicycle, build, wrap_angle


def finite_difference(system, x, u, wrt: str, h: float = 1e-6) -> np.ndarray:
    """Central differences of f, taking differences in the state's chart."""
    base = x if wrt == "x" else u
    columns = []
    for i in range(base.shape[-1]):
        step = np.zeros_like(base)
        step[..., i] = h
        if wrt == "x":
            plus, minus = system.step(x + step, u), system.step(x - step, u)
        else:
            plus, minus = system.step(x, u + step), system.step(x, u - step)
        columns.append(system.difference(plus, minus) / (2 * h))
    return np.stack(columns, axis=-1)


def assert_jacobians_match(system, x, u, rtol: float, atol: float) -> None:
    np.testing.assert_allclose(system.jac_x(x, u), finite_difference(system, x, u, "x"),
                               rtol=rtol, atol=atol)
    np.testing.assert_allclose(system.jac_u(x, u), finite_difference(system, x, u, "u"),
                               rtol=rtol, atol=atol)


def unicycle_states(rng: np.random.Generator, count: int, system: Unicycle) -> np.ndarray:
    """Random states away from the goal and from the jump of α at ±π."""
    states = []
    while len(states) < count:
        x = rng.uniform([-3, -3, -np.pi], [3, 4, np.pi])
        _, _, e, _, _, alpha = system._polar(x)
        if e > 0.2 and abs(alpha) < np.pi - 0.05:
            states.append(x)
    return np.array(states)


def test_unicycle_jacobians_match_finite_differences():
    system = Unicycle()
    rng = np.random.default_rng(1)
    x = unicycle_states(rng, 300, system)
    u = rng.uniform(-2, 2, (300, 2))
    assert_jacobians_match(system, x, u, rtol=1e-5, atol=1e-6)


def test_unicycle_jacobian_near_alpha_zero_uses_the_series_correctly():
    system = Unicycle()
    # heading straight at the goal: α = 0 exactly, and α tiny on either side
    for offset in (0.0, 1e-7, -3e-5, 2e-4):
        x = np.array([1.0, 2.0, math.atan2(-2.0, -1.0) - offset])
        u = np.array([0.3, -0.1])
        np.testing.assert_allclose(system.jac_x(x, u), finite_difference(system, x, u, "x",
                                                                          h=1e-7),
                                   rtol=1e-5, atol=1e-6)


def test_unicycle_stabiliser_at_goal_is_finite_and_still():
    system = Unicycle()
    x = np.zeros(3)
    np.testing.assert_allclose(system.step(x, np.zeros(2)), x)
    assert np.all(np.isfinite(system.jac_x(x, np.zeros(2))))


def test_unicycle_stabiliser_approaches_the_goal():
    system = Unicycle()
    x = np.array([2.2, 3.6, math.pi / 3])
    start = np.hypot(*x[:2])
    for _ in range(300):
        x = system.step(x, np.zeros(2))
    assert np.hypot(*x[:2]) < 0.05 * start


def test_quadrotor_jacobians_match_finite_differences():
    system = PlanarQuadrotor(lqr_q=[2.25, 2.25, 1, 1, 1, 1])
    rng = np.random.default_rng(2)
    x = rng.uniform([-3, -3, -0.6, -2, -2, -2], [3, 3, 0.6, 2, 2, 2], (200, 6))
    u = rng.uniform(-3, 3, (200, 2))
    assert_jacobians_match(system, x, u, rtol=1e-6, atol=1e-9)


def test_quadrotor_hovers_at_goal_and_lqr_mode_matches_paper():
    goal = [0.5, 1.0, 0, 0, 0, 0]
    system = PlanarQuadrotor(lqr_q=[2.25, 2.25, 1, 1, 1, 1], goal=goal)
    np.testing.assert_allclose(system.step(np.array(goal), np.zeros(2)), goal, atol=1e-12)
    jac = system.jac_x(np.array(goal), np.zeros(2))
    slowest = np.abs(np.linalg.eigvals(jac)).max()
    assert slowest == pytest.approx(0.9985, abs=1e-4)


def test_linear_system_and_batching():
    A = [[0.9, 0.2], [0.0, 0.8]]
    system = Linear(A, [[0.0], [1.0]])
    rng = np.random.default_rng(3)
    x, u = rng.standard_normal((5, 7, 2)), rng.standard_normal((5, 7, 1))
    out = system.step(x, u)
    assert out.shape == (5, 7, 2)
    np.testing.assert_allclose(out[2, 3], np.array(A) @ x[2, 3] + np.array([0, 1]) * u[2, 3, 0])
    np.testing.assert_allclose(system.jac_x(x, u)[4, 6], A)
    for s in (Unicycle(), PlanarQuadrotor()):
        xs = rng.uniform(-1, 1, (4, s.n)) + 0.5
        us = rng.uniform(-1, 1, (4, s.p))
        batch = s.step(xs, us)
        for i in range(4):
            np.testing.assert_allclose(batch[i], s.step(xs[i], us[i]))


def test_input_vertices():
    vertices = Unicycle(u_max=2.0).input_vertices()
    assert vertices.shape == (4, 2)
    assert {tuple(v) for v in vertices} == {(-2, -2), (-2, 2), (2, -2), (2, 2)}


@given(st.floats(-50, 50))
def test_wrap_angle_lands_in_half_open_interval(angle):
    wrapped = float(wrap_angle(angle))
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


def test_wrap_angle_edges():
    np.testing.assert_allclose(wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.0])),
                               [np.pi, np.pi, np.pi, 0.0])


def test_unicycle_heading_is_wrapped_after_every_step():
    system = Unicycle()
    x = np.array([1.0, 1.0, 3.1])
    for _ in range(50):
        x = system.step(x, np.array([0.0, 2.0]))
        assert -math.pi < x[2] <= math.pi


def test_noise_models_report_sigma_and_sample_it():
    rng = np.random.default_rng(4)
    cov = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = GaussianNoise(2, cov)
    assert g.sigma == pytest.approx(math.sqrt(np.linalg.eigvalsh(cov).max()))
    samples = g.sample(rng, 200_000)
    np.testing.assert_allclose(np.cov(samples.T), cov, rtol=0.02, atol=0.01)
    u = UniformNoise(3, [0.1, 0.3, 0.2])
    assert u.sigma == pytest.approx(0.3)
    samples = u.sample(rng, (1000, 50))
    assert samples.shape == (1000, 50, 3)
    assert np.all(np.abs(samples) <= [0.1, 0.3, 0.2])
    np.testing.assert_allclose(samples.reshape(-1, 3).var(axis=0), np.array([0.1, 0.3, 0.2])**2
                               / 3, rtol=0.02)


@given(st.lists(st.floats(0.01, 2.0), min_size=1, max_size=4), st.floats(-20, 20),
       st.integers(0, 2**31))
def test_uniform_noise_is_sub_gaussian_with_reported_sigma(widths, lam, seed):
    """Exact MGF of <l, w> for independent U[-a_i, a_i]: prod sinh(λ l_i a_i)/(λ l_i a_i)."""
    noise = UniformNoise(len(widths), widths)
    direction = np.random.default_rng(seed).standard_normal(len(widths))
    direction /= np.linalg.norm(direction)
    z = lam * direction * np.asarray(widths)
    az = np.abs(z)
    safe = np.where(az < 1e-8, 1.0, az)
    log_mgf = np.sum(np.where(az < 1e-8, az**2 / 6, np.log(np.sinh(safe) / safe)))
    assert log_mgf <= lam**2 * noise.sigma**2 / 2 + 1e-9


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: build("nope"), "system"),
        (lambda: build("unicycle", speed=3), "system.speed"),
        (lambda: build("unicycle", gamma=-1.0), "system.gamma"),
        (lambda: build("linear", B=[[1.0]]), "system.A"),
        (lambda: build("linear", A=[], B=[[1.0]]), "system.A"),
        (lambda: build("quadrotor", lqr_r=[1.0]), "system.lqr_r"),
        (lambda: build_noise("gaussian", 3, variance=0.0), "noise.variance"),
        (lambda: build_noise("gaussian", 3, variance=-2e-4), "noise.variance"),
        (lambda: build_noise("uniform", 3, half_width=-1.0), "noise.half_width"),
        (lambda: build_noise("laplace", 3, variance=1.0), "noise.kind"),
    ],
)
def test_bad_system_and_noise_parameters(call, field):
    with pytest.raises(ParameterError) as info:
        call()
    assert info.value.field == field


@pytest.mark.parametrize("name", ["unicycle", "quadrotor", "unicycle_lookahead"])
def test_fast_rollout_equals_the_generic_one(name):
    from pipeline.systems.base import System

    system = build(name)
    rng = np.random.default_rng(4)
    x0 = rng.normal(size=(3, system.n)) * 2.0
    u = rng.uniform(system.u_low, system.u_high, size=(25, system.p))  # headings wrap
    fast = system.rollout(x0, u)
    np.testing.assert_allclose(fast, System.rollout(system, x0, u), rtol=0, atol=1e-12)
    if name == "unicycle_lookahead":  # both of its branches were taken
        exact = system._turn(fast[:-1], np.broadcast_to(u[:, None], (25, 3, 2)))[4]
        assert exact.any() and not exact.all()


def test_compiled_quadrotor_linearisation_equals_the_numpy_jacobians():
    from pipeline.systems.base import System

    system = build("quadrotor")
    rng = np.random.default_rng(8)
    for _ in range(30):
        x0 = rng.uniform(-2.0, 2.0, (2, 6))
        u = rng.uniform(system.u_low, system.u_high, (15, 2))
        rollouts = system.rollout(x0, u)
        for kernel, reference in zip(system.linearise(rollouts, u),
                                     System.linearise(system, rollouts, u), strict=True):
            np.testing.assert_allclose(kernel, reference, rtol=0, atol=1e-12)


def test_compiled_unicycle_linearisation_equals_the_numpy_jacobians():
    from pipeline.systems.base import System

    system = Unicycle()
    rng = np.random.default_rng(7)
    for trial in range(50):
        x0 = rng.uniform([-3, -3, -4], [3, 3, 4], (2, 3))
        if trial == 0:
            x0[0, :2] = 0.0  # at the goal, where the gradients are defined as zero
        u = rng.uniform(-2, 2, (15, 2))
        rollouts = system.rollout(x0, u)
        for kernel, reference in zip(system.linearise(rollouts, u),
                                     System.linearise(system, rollouts, u), strict=True):
            np.testing.assert_allclose(kernel, reference, rtol=0, atol=1e-12)
