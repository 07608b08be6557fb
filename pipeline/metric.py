"""Contraction metrics: a weighted norm in which sampled Jacobians contract (THEORY section 6).

The paper's L < 1 is not a Euclidean Lipschitz constant of its systems: ``‖∂f/∂x‖₂ >= 1``.
A matrix ``M ≻ 0`` with ``‖M^{1/2} J M^{-1/2}‖₂ <= L_M < 1`` for the Jacobians J met makes the
error ``z = M^{1/2} e`` contract with ``L_M``; the tube theory then applies to z with
sub-Gaussian parameter ``σ_M² = λ_max(M) σ²`` (``‖M^{1/2} w‖ <= sqrt(λ_max(M)) ‖w‖``), and the
tube in e is the ellipsoid ``{e : eᵀ M e <= r_{M,t}²}``.

:func:`contraction_metric` finds M by bisection on L over the LMIs ``Jᵢᵀ M Jᵢ ⪯ L² M``,
``I ⪯ M ⪯ κ I`` (an SDP in CVXPY, one compiled DPP problem re-solved per bisection step),
then reports ``L_M`` computed exactly from the numeric M on every sample: a statement about
those samples (a lower bound on the supremum over the region), not a certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from pipeline import tubes
from pipeline.errors import ParameterError, check_range

__all__ = ["Metric", "contraction_metric", "metric_tube", "position_support"]


@dataclass(frozen=True)
class Metric:
    """A contraction metric and what it was checked on.

    Attributes
    ----------
    M : (n, n) array
        Symmetric positive definite, scaled so that ``λ_min(M) >= 1``.
    L : float
        ``max_i ‖M^{1/2} Jᵢ M^{-1/2}‖₂`` over the samples, computed from M (not the SDP's
        bisection bound).
    condition : float
        ``cond(M)`` (capped by the ``max_condition`` asked for).
    samples : int
        Number of Jacobians the metric was checked on.
    euclidean_L : float
        ``max_i ‖Jᵢ‖₂`` for comparison.
    """

    M: np.ndarray
    L: float
    condition: float
    samples: int
    euclidean_L: float

    def weighted_norm(self, e: np.ndarray) -> np.ndarray:
        """``sqrt(eᵀ M e)`` for errors (..., n)."""
        e = np.asarray(e, dtype=float)
        return np.sqrt(np.einsum("...i,ij,...j->...", e, self.M, e))


def _contraction(M: np.ndarray, jacobians: np.ndarray) -> float:
    w, v = np.linalg.eigh(M)
    root = (v * np.sqrt(w)) @ v.T
    inverse_root = (v / np.sqrt(w)) @ v.T
    return float(max(np.linalg.norm(root @ J @ inverse_root, 2) for J in jacobians))


def contraction_metric(jacobians: np.ndarray, max_condition: float = 1e4,
                       tol: float = 1e-4) -> Metric:
    """The metric with the smallest contraction factor over the sampled Jacobians.

    Parameters
    ----------
    jacobians : (N, n, n) array
        Sampled ``∂f/∂x`` (e.g. over a state box and the input vertices).
    max_condition : float
        Cap κ on cond(M): without it the SDP can trade contraction for an ill-conditioned
        metric whose σ_M = sqrt(λ_max) σ is useless.
    tol : float
        Bisection tolerance on L.
    """
    J = np.asarray(jacobians, dtype=float)
    if J.ndim != 3 or J.shape[1] != J.shape[2] or J.shape[0] < 1 or not np.all(np.isfinite(J)):
        raise ParameterError("jacobians", list(J.shape), "a finite (N, n, n) array, N >= 1")
    check_range("max_condition", max_condition, low=1.0)
    n = J.shape[1]
    M = cp.Variable((n, n), symmetric=True)
    L2 = cp.Parameter(nonneg=True)
    constraints = [M >> np.eye(n), M << max_condition * np.eye(n)]
    constraints += [L2 * M - Ji.T @ M @ Ji >> 0 for Ji in J]
    problem = cp.Problem(cp.Minimize(0), constraints)
    euclidean = float(max(np.linalg.norm(Ji, 2) for Ji in J))
    low = float(max(np.max(np.abs(np.linalg.eigvals(Ji))) for Ji in J))  # no metric beats ρ
    high, best = euclidean, np.eye(n)  # M = I achieves the Euclidean value
    while high - low > tol:
        mid = 0.5 * (low + high)
        L2.value = mid**2
        try:
            problem.solve(solver=cp.CLARABEL)
            ok = problem.status == cp.OPTIMAL
        except cp.error.SolverError:
            ok = False
        if ok:
            high, best = mid, 0.5 * (M.value + M.value.T)
        else:
            low = mid
    w = np.linalg.eigvalsh(best)
    best = best / w.min()  # λ_min = 1 (the solver's M may sit a hair below its bound)
    return Metric(M=best, L=_contraction(best, J), condition=float(w.max() / w.min()),
                  samples=J.shape[0], euclidean_L=euclidean)


def metric_tube(metric: Metric, sigma: float, n: int, T: int, delta: float) -> tubes.Tube:
    """The ``liu`` tube of ``z = M^{1/2} e``: radii in the metric norm ``sqrt(eᵀ M e)``."""
    sigma_metric = sigma * float(np.sqrt(np.linalg.eigvalsh(metric.M).max()))
    return tubes.compute("liu", L=metric.L, sigma=sigma_metric, n=n, T=T, delta=delta)


def position_support(metric: Metric, radius: float, directions: np.ndarray,
                     position: tuple[int, int] = (0, 1)) -> np.ndarray:
    """Support function of the tube's position shadow: how far to inflate along each direction.

    The ellipsoid ``{e : eᵀ M e <= r²}`` projects onto the position coordinates as the ellipse
    with shape matrix ``r² P``, ``P = (M⁻¹)_pp``, whose support function is
    ``h(d) = r sqrt(dᵀ P d)``. Inflating an obstacle's tangent half-space with normal d by
    ``h(d)`` is exact for the Minkowski sum with the shadow, and never more than the enclosing
    ball's ``r sqrt(λ_max(P))``.

    Parameters
    ----------
    metric : Metric
    radius : float
        The tube radius in the metric norm.
    directions : (K, 2) array
        Unit directions.
    position : indices of the position coordinates.
    """
    idx = list(position)
    P = np.linalg.inv(metric.M)[np.ix_(idx, idx)]
    d = np.atleast_2d(np.asarray(directions, dtype=float))
    return float(radius) * np.sqrt(np.einsum("ki,ij,kj->k", d, P, d))

