"""The peers' reachable sets (prs, prs_union): exact covariances, coverage at the level they
claim, refused or unguaranteed where their assumptions fail."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import prs
from pipeline.assemble import build_model
from pipeline.errors import ParameterError
from pipeline.sim.statistics import clopper_pearson

A = np.array([[1.0, 0.1], [0.35462 - 1.3058, 0.85 - 0.9451]])  # ampyc's A + BK
W = 5e-4 * np.eye(2)


def simulated_errors(T: int, samples: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = np.zeros((samples, T + 1, 2))
    for t in range(T):
        e[:, t + 1] = e[:, t] @ A.T + rng.normal(0.0, np.sqrt(5e-4), (samples, 2))
    return e


def test_the_covariances_are_the_errors_covariances():
    e = simulated_errors(10, 200_000)
    sigma = prs.covariances(A, W, 10)
    for t in (1, 5, 10):
        assert np.allclose(np.cov(e[:, t].T), sigma[t], rtol=0.0, atol=0.02 * sigma[t].max())
    stationary = prs.stationary_covariance(A, W)
    assert np.allclose(A @ stationary @ A.T + W, stationary)
    # Σ_∞⁻¹ makes A a contraction: ‖Σ_∞^{-½} A Σ_∞^{½}‖ <= 1
    w, v = np.linalg.eigh(stationary)
    root = (v * np.sqrt(w)) @ v.T
    assert np.linalg.norm(np.linalg.inv(root) @ A @ root, ord=2) <= 1.0


@pytest.mark.parametrize("union", [False, True])
def test_the_sets_hold_at_the_level_they_claim(union):
    T, delta, samples = 40, 0.05, 40_000
    tube = prs.prs_tube(A, W, T, delta, union=union, exact=True)
    e = simulated_errors(T, samples, seed=1)
    norms = np.sqrt(np.einsum("bti,ij,btj->bt", e, tube.weight, e))
    inside = norms <= tube.radii + 1e-12
    if union:
        count = int(inside.all(axis=1).sum())
    else:
        count = int(inside.sum(axis=0)[1:].min())  # the worst single t
    low, high = clopper_pearson(count, samples)
    assert high >= 1.0 - delta
    # and not loose: the per-time set is nearly exact at stationarity
    if not union:
        assert low <= 1.0 - delta + 0.01


def test_an_unstable_error_is_refused():
    with pytest.raises(ParameterError, match="spectral radius"):
        prs.prs_tube(np.array([[1.01]]), np.eye(1), 10, 0.1, union=True, exact=True)


def test_prs_is_guaranteed_only_for_linear_gaussian_systems(load_config):
    linear = build_model(load_config("system=ampyc_segway", "bound=prs_union"))
    assert linear.tube.guaranteed and linear.tube.trajectory_level
    assert linear.tube.weight is not None and linear.L <= 1.0
    uniform = build_model(load_config("system=ampyc_segway", "bound=prs", "noise=uniform"))
    assert not uniform.tube.guaranteed and not uniform.tube.trajectory_level
    nonlinear = build_model(load_config("system=drag_hovercraft", "bound=prs_union"))
    assert not nonlinear.tube.guaranteed
    assert "not affine" in nonlinear.lipschitz_source


def test_noise_variance_takes_a_covariance_matrix(load_config):
    """noise.variance as a matrix reaches the noise model and the reachable sets; a bad one
    is refused in one line naming the field."""
    model = build_model(load_config("system=ampyc_segway", "bound=prs_union",
                                    "noise.variance=[[5e-4,1e-4],[1e-4,5e-4]]"))
    assert np.allclose(model.noise.cov, [[5e-4, 1e-4], [1e-4, 5e-4]])
    assert model.noise.sigma == pytest.approx(np.sqrt(6e-4))
    isotropic = build_model(load_config("system=ampyc_segway", "bound=prs_union"))
    assert model.tube.max_radius != isotropic.tube.max_radius
    for bad in ("[[5e-4,1e-4],[1e-4]]", "[[1,2],[3,4]]", "[[1,0],[0,-1]]"):
        with pytest.raises(ParameterError, match=r"^noise\.variance") as error:
            build_model(load_config("system=ampyc_segway", f"noise.variance={bad}"))
        assert "\n" not in str(error.value)
