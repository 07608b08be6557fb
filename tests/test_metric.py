"""Contraction metrics: a non-normal system contracts in M, and the metric tube covers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import significantly_above

from pipeline import tubes
from pipeline.errors import ParameterError
from pipeline.metric import contraction_metric, metric_tube

# ‖A‖₂ ≈ 1.65 > 1 but spectral radius 0.5: no Euclidean contraction, a metric one
A = np.array([[0.5, 1.5], [0.0, 0.5]])


def test_a_nonnormal_matrix_contracts_in_the_metric_but_not_in_the_euclidean_norm():
    metric = contraction_metric(A[None])
    assert metric.euclidean_L > 1.6
    assert 0.5 <= metric.L < 0.8  # never below the spectral radius
    assert metric.condition <= 1e4 * (1 + 1e-6) and metric.samples == 1
    e = np.random.default_rng(0).normal(size=(1000, 2))
    # the reported L is what M achieves on the sample: ‖A e‖_M <= L ‖e‖_M
    assert np.all(metric.weighted_norm(e @ A.T) <= metric.L * metric.weighted_norm(e) + 1e-9)


def test_the_metric_tube_covers_at_one_minus_delta_and_beats_the_euclidean_one():
    sigma, T, delta, trials = 0.1, 30, 0.05, 20000
    metric = contraction_metric(A[None])
    tube = metric_tube(metric, sigma=sigma, n=2, T=T, delta=delta)
    rng = np.random.default_rng(1)
    e = np.zeros((trials, 2))
    inside = np.ones(trials, dtype=bool)
    for t in range(1, T + 1):
        e = e @ A.T + sigma * rng.standard_normal((trials, 2))
        inside &= metric.weighted_norm(e) <= tube.radii[t]
    assert not significantly_above(int((~inside).sum()), trials, delta)
    # the same check flags the tube shrunk by half: the test can fail
    e = np.zeros((trials, 2))
    inside = np.ones(trials, dtype=bool)
    for t in range(1, T + 1):
        e = e @ A.T + sigma * rng.standard_normal((trials, 2))
        inside &= metric.weighted_norm(e) <= 0.5 * tube.radii[t]
    assert significantly_above(int((~inside).sum()), trials, delta)
    # λ_min(M) = 1, so the ellipsoid lies in the ball of the same radius; the Euclidean tube
    # (L = ‖A‖₂ >= 1 branch) is many times wider
    euclidean = tubes.compute("liu", L=metric.euclidean_L, sigma=sigma, n=2, T=T, delta=delta)
    assert euclidean.radii[-1] > 10 * tube.radii[-1]


def test_malformed_jacobians_are_rejected_by_name():
    with pytest.raises(ParameterError, match="jacobians"):
        contraction_metric(np.ones((3, 2)))


def test_position_support_matches_brute_force_sampling_and_is_inside_the_ball():
    from pipeline.metric import position_support

    metric = contraction_metric(np.array([[0.5, 1.0, 0.2], [0.0, 0.6, 0.3], [0.1, 0.0, 0.4]])[None])
    radius = 0.7
    rng = np.random.default_rng(2)
    s = rng.standard_normal((400_000, 3))
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    w, v = np.linalg.eigh(metric.M)
    surface = radius * s @ ((v / np.sqrt(w)) @ v.T)  # eᵀ M e = r² for every sample
    np.testing.assert_allclose(metric.weighted_norm(surface[:5]), radius)
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    directions = np.stack([np.cos(angles), np.sin(angles)], -1)
    support = position_support(metric, radius, directions)
    sampled = (surface[:, :2] @ directions.T).max(axis=0)
    assert np.all(sampled <= support + 1e-12)
    np.testing.assert_allclose(sampled, support, rtol=2e-3)
    # tighter than the ball that encloses the ellipsoid (λ_min(M) = 1: radius r)
    assert np.all(support <= radius * (1 + 1e-9)) and support.min() < 0.9 * radius
