"""Certified metric synthesis (pipeline/synthesis.py): a system that expands in the Euclidean
norm (the cart-pole under its LQR, certified L = 2.27) gets a metric whose certified L_M is
below 1, a finite tube from the YAML alone, and a certificate above every sampled value."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import certify, synthesis
from pipeline.assemble import build_model, build_system, region_warnings
from pipeline.shaped import symmetric_root

#: a small budget: the rounds on 1000 sub-boxes, the chosen metric on 5000
FAST = ("bound.budget=5000", "bound.metric.conditions=[100]", "bound.metric.cache=null",
        "bound.refits=2", "bound.metric.tol=1e-3")
BOX = ([-1.2, -0.6, -0.15, -0.6], [0.2, 0.6, 0.15, 0.6])


pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cartpole_model():
    from pipeline import config
    from pipeline.compose import compose_raw

    cfg = config.parse(compose_raw("system=cartpole", "bound=liu_certified", *FAST))
    return cfg, build_model(cfg)


def test_the_cartpole_gets_a_certified_metric_and_a_finite_tube(cartpole_model):
    model = cartpole_model[1]
    assert model.tube.guaranteed and model.tube.params["certified"]
    assert model.L < 1.0, model.lipschitz_source  # Euclidean: 2.27 (expands)
    assert np.all(np.isfinite(model.tube.radii)) and model.tube.radii[-1] < 1.0
    assert "certified on the box" in model.lipschitz_source


def test_the_certified_value_is_above_every_finite_difference_sample(cartpole_model):
    """Never the symbolic Jacobian the certificate encloses: central differences of f."""
    model = cartpole_model[1]
    system, S = model.system, symmetric_root(model.metric.M)
    S_inv = np.linalg.inv(S)
    rng = np.random.default_rng(3)
    low, high = np.array(BOX[0]), np.array(BOX[1])
    states = rng.uniform(low, high, (2000, 4))
    inputs = rng.uniform(system.u_low, system.u_high, (2000, 1))
    h = 1e-6
    columns = [(system.step(states + h * e, inputs) - system.step(states - h * e, inputs))
               / (2 * h) for e in np.eye(4)]
    J = np.stack(columns, axis=-1)
    sampled = np.linalg.norm(S @ J @ S_inv, ord=2, axis=(-2, -1)).max()
    assert model.L >= sampled - 1e-6, (model.L, sampled)
    assert model.L - sampled < 0.02  # and close to it: the certificate is tight


def test_cuts_bring_the_certificate_down_to_the_fit(load_config):
    """The first fit (on points) certifies above 1; cutting with the certificate's own worst
    members brings it to within 10 tol of the fit."""
    cfg = load_config("system=cartpole")
    system = build_system(cfg.system)
    settings = certify.CertificateSettings(tol=1e-4, budget=1000)
    euclidean = certify.certify_system(system, *BOX, field="box", settings=settings)
    start = np.concatenate([euclidean.worst_members,
                            system.jac_x(euclidean.worst_states, euclidean.worst_inputs)])
    result = synthesis.certified_metric(system, *BOX, start[::2], kappa=1000.0,
                                        settings=settings, field="box", rounds=2,
                                        fit_tol=1e-3)
    first, last = result.rounds[0], result.rounds[-1]
    assert first.certified > 1.0 > last.certified, result.rounds
    assert result.metric.L == min(r.certified for r in result.rounds)
    assert all(r.certified >= r.fitted - 1e-9 for r in result.rounds)


def test_a_region_that_leaves_out_the_goal_or_x0_is_named(load_config):
    cfg = load_config("system=cartpole", "system.lipschitz_region.low=[-0.5,-0.6,0.01,-0.6]")
    lines = region_warnings(build_system(cfg.system), cfg.system)
    assert len(lines) == 2, lines
    assert "leaves out x0 (x = -1 outside [-0.5, 0.2])" in lines[0]
    assert "leaves out the goal (theta = 0 outside [0.01, 0.15])" in lines[1]
    assert region_warnings(build_system(load_config("system=cartpole").system),
                           load_config("system=cartpole").system) == []
