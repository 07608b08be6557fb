"""The quadrotor's metric certified on a box, and the MPC that keeps the nominal inside it."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.assemble import build_controller_factory, build_model
from pipeline.errors import ParameterError
from pipeline.mpc.scp import path_constraints
from pipeline.systems import build

LOW = [None, None, -0.3, -1.3, -1.3, -1.2]
HIGH = [None, None, 0.3, 1.3, 1.3, 1.2]


def _quadrotor(load_config):
    cfg = load_config("system=quadrotor")
    return build("quadrotor", **cfg.system.params)


def _contractions(M, J):
    w, v = np.linalg.eigh(M)
    root, inverse = (v * np.sqrt(w)) @ v.T, (v / np.sqrt(w)) @ v.T
    return np.linalg.norm(root @ J @ inverse, ord=2, axis=(-2, -1))


@pytest.mark.slow
@pytest.mark.parametrize("spacing", [1e-3, 0.05])
def test_the_certificate_bounds_every_state_of_the_box(load_config, spacing):
    """100 000 random states of the box (any position, any input): none contracts by more
    than the certificate, even on a coarse grid, where the grid maximum alone is exceeded."""
    system = _quadrotor(load_config)
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6))
    M = A @ A.T + 6 * np.eye(6)
    certificate = system.certify_contraction(M, LOW, HIGH, spacing)
    states = rng.uniform([-3, -3, -0.3, -1.3, -1.3, -1.2], [3, 3, 0.3, 1.3, 1.3, 1.2],
                         (100_000, 6))
    inputs = rng.uniform(-3, 3, (100_000, 2))
    sampled = _contractions(M, system.jac_x(states, inputs)).max()
    assert sampled <= certificate["L"]
    assert certificate["L"] - certificate["grid_max"] == pytest.approx(certificate["margin"])
    # the margin's claim itself: along θ, at every (v, θ̇) vertex, no value exceeds the
    # nearest grid point's by more than the margin
    grid = np.linspace(-0.3, 0.3, int(np.ceil(0.6 / spacing)) + 1)
    thetas = np.linspace(-0.3, 0.3, 6001)
    nearest = grid[np.argmin(np.abs(thetas[:, None] - grid[None, :]), axis=1)]
    for corner in np.array(np.meshgrid([-1.3, 1.3], [-1.3, 1.3], [-1.2, 1.2])).T.reshape(-1, 3):
        fine, coarse = np.zeros((thetas.size, 6)), np.zeros((thetas.size, 6))
        fine[:, 2], coarse[:, 2] = thetas, nearest
        fine[:, 3:] = coarse[:, 3:] = corner
        rise = (_contractions(M, system.jac_x(fine, np.zeros(2)))
                - _contractions(M, system.jac_x(coarse, np.zeros(2))))
        assert rise.max() <= certificate["margin"]


def test_an_unbounded_angle_or_velocity_cannot_be_certified(load_config):
    system = _quadrotor(load_config)
    with pytest.raises(ParameterError, match=r"bound\.box"):
        system.certify_contraction(np.eye(6), [None] * 6, HIGH, 1e-3)


@pytest.mark.slow
def test_the_certified_scenario_keeps_the_nominal_in_the_shrunk_box(load_config):
    cfg = load_config("scenario=quadrotor_certified", "T=300")
    model = build_model(cfg)
    assert model.tube.params["certified"] and model.tube.region is not None
    assert model.L == pytest.approx(model.tube.params["certificate_grid_max"]
                                    + model.tube.params["certificate_margin"])
    path = path_constraints(model.system, model.erosion)
    bounds = model.erosion.tighten(path.G, path.g)
    controller = build_controller_factory(cfg, model)()
    X = x = cfg.scenario.start
    for t in range(40):
        step = controller.step(X, x, t)
        assert step.status == "solved"
        rows = step.plan_x[:-1] @ path.G.T
        assert np.all(rows <= bounds[t:t + step.horizon] + 1e-6)
        x = model.system.step(x, step.u)
        X = x


@pytest.mark.slow
def test_region_rows_are_the_same_on_the_dense_and_the_sparse_backends(load_config):
    plans = []
    for backend in ("daqp", "direct"):
        cfg = load_config("scenario=quadrotor_certified", "T=300", f"mpc.backend={backend}")
        controller = build_controller_factory(cfg, build_model(cfg))()
        plans.append(controller.step(cfg.scenario.start, cfg.scenario.start, 0))
    assert plans[0].status == plans[1].status == "solved"
    # Clarabel's interior point stops within its gap tolerance of DAQP's active-set optimum
    np.testing.assert_allclose(plans[0].plan_u, plans[1].plan_u, atol=1e-3)
    assert plans[0].objective == pytest.approx(plans[1].objective, rel=1e-5)


@pytest.mark.slow
def test_the_metric_is_fitted_on_the_certificates_vertices(load_config):
    """Where the supremum is attained: every fitted candidate contracts on those vertices as
    the fit said, and it certifies L_M below 1.00018 on the scenario's box (1.000163; the fit
    on 200 random states of the box, κ = 100, same tolerance, certified 1.000190 there)."""
    from pipeline.metric import MetricSettings, fit_metrics
    cfg = load_config("scenario=quadrotor_certified", "T=300")
    system = _quadrotor(load_config)
    box = cfg.bound.options["box"]
    states, step = system.certificate_states(box["low"], box["high"], 0.1)
    assert states.shape == (7 * 8, 6) and step == pytest.approx(0.1)
    vertices = system.jac_x(states, np.zeros(2))
    settings = MetricSettings(states=1, check_states=50, conditions=(100.0,), tol=1e-5,
                              rounds=0, cache=None)
    low = [0.0 if v is None else v for v in box["low"]]
    high = [0.0 if v is None else v for v in box["high"]]
    (metric,) = fit_metrics(system, low, high, settings, seed=0, fit_jacobians=vertices)
    assert metric.fit_samples == vertices.shape[0]  # rounds = 0: fitted on exactly those
    assert _contractions(metric.M, vertices).max() <= metric.L + 1e-12
    certificate = system.certify_contraction(metric.M, box["low"], box["high"], 1e-3)
    assert certificate["L"] < 1.00018
    # at the paper's T = 2000 the least-eroding candidate is that one (at T = 300 a smaller
    # cond(M) with a larger L_M erodes less)
    model = build_model(load_config("scenario=quadrotor_certified"))
    assert model.L < 1.00018 and model.metric.max_condition == 100.0
