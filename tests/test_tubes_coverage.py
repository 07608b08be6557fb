"""Monte Carlo coverage of the bounds on linear error dynamics e+ = A e + w.

For a linear system the error obeys e+ = A e + w exactly, whatever the inputs, so the
fraction of simulated trajectories that leave the tube estimates the bound's true failure
probability. A bound fails these tests when its failures are significantly above δ
(one-sided binomial test at level 1e-4, seeded so the outcome is deterministic).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import nonnormal_matrix, orthogonal_matrix, significantly_above

from pipeline import tubes
from pipeline.noise import GaussianNoise, UniformNoise
from pipeline.sim.rollout import error_norms
from pipeline.systems import Linear

N_TRAJECTORIES = 20_000
T = 30
DELTAS = (0.1, 0.05)


@functools.cache
def simulated_norms(kind: str, n: int, L: float, noise_kind: str, seed: int = 0) -> np.ndarray:
    """‖e_t‖ for N trajectories of e+ = A e + w, via the pipeline's own simulator."""
    A = (nonnormal_matrix if kind == "nonnormal" else orthogonal_matrix)(n, L, seed)
    assert np.linalg.norm(A, 2) == pytest.approx(L, rel=1e-12)
    if kind == "nonnormal":
        assert np.linalg.norm(A @ A.T - A.T @ A) > 1e-2 * L**2
    noise = GaussianNoise(n, 0.04) if noise_kind == "gaussian" else UniformNoise(n, 0.2)
    system = Linear(A, np.zeros((n, 1)))
    rng = np.random.default_rng(hash((kind, n, L, noise_kind, seed)) % 2**32)
    return error_norms(system, noise, np.zeros(n), T, N_TRAJECTORIES, rng), noise.sigma


CASES = [
    (kind, n, L, noise_kind)
    for kind in ("nonnormal", "orthogonal")
    for n in (2, 3, 6)
    for L in (0.5, 0.9, 0.96, 1.0, 1.05)
    for noise_kind in ("gaussian", "uniform")
]


@pytest.mark.parametrize(("kind", "n", "L", "noise_kind"), CASES)
def test_trajectory_level_bounds_cover(kind, n, L, noise_kind):
    norms, sigma = simulated_norms(kind, n, L, noise_kind)
    for delta in DELTAS:
        for name, options in (("liu", {}), ("liu", {"dt": 4}), ("kohler_union", {})):
            if options and L >= 1:
                continue
            tube = tubes.compute(name, L=L, sigma=sigma, n=n, T=T, delta=delta, **options)
            failures = int(np.sum(np.any(norms > tube.radii, axis=1)))
            assert not significantly_above(failures, N_TRAJECTORIES, delta), (
                f"{name}{options} under-covers: {failures}/{N_TRAJECTORIES} left the tube "
                f"at delta={delta}")


@pytest.mark.parametrize(("kind", "n", "L", "noise_kind"), CASES)
def test_per_time_bound_covers_each_instant(kind, n, L, noise_kind):
    norms, sigma = simulated_norms(kind, n, L, noise_kind)
    for delta in DELTAS:
        tube = tubes.compute("kohler", L=L, sigma=sigma, n=n, T=T, delta=delta)
        failures_per_t = np.sum(norms > tube.radii, axis=0)
        for t, failures in enumerate(failures_per_t):
            assert not significantly_above(int(failures), N_TRAJECTORIES, delta), (
                f"kohler under-covers at t={t}: {failures}/{N_TRAJECTORIES}")


def test_coverage_check_catches_a_tube_that_is_too_tight():
    """The same check fails for a tube shrunk below the truth: these tests can fail."""
    norms, sigma = simulated_norms("orthogonal", 3, 1.0, "gaussian")
    delta = 0.05
    fresh, _ = simulated_norms("orthogonal", 3, 1.0, "gaussian", seed=1)
    truth = tubes.compute("empirical", L=1.0, sigma=sigma, n=3, T=T, delta=delta, errors=fresh)
    too_tight = 0.9 * truth.radii
    failures = int(np.sum(np.any(norms > too_tight, axis=1)))
    assert significantly_above(failures, N_TRAJECTORIES, delta)
    # and the empirical tube itself is calibrated on independent samples
    failures = int(np.sum(np.any(norms > truth.radii, axis=1)))
    assert 0.7 * delta < failures / N_TRAJECTORIES < 1.3 * delta


def test_liu_is_tighter_than_the_union_bound_and_not_absurdly_loose():
    norms, sigma = simulated_norms("orthogonal", 3, 0.96, "gaussian")
    delta = 0.05
    truth = tubes.compute("empirical", L=0.96, sigma=sigma, n=3, T=T, delta=delta, errors=norms)
    liu = tubes.compute("liu", L=0.96, sigma=sigma, n=3, T=T, delta=delta)
    union = tubes.compute("kohler_union", L=0.96, sigma=sigma, n=3, T=T, delta=delta)
    assert truth.max_radius < liu.max_radius < union.max_radius
    assert liu.max_radius < 2.5 * truth.max_radius
