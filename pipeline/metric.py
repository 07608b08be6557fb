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

For a system, :func:`fit_metrics` samples ``∂f/∂x`` over a state box and the vertices of U,
fits one metric per cap κ on cond(M), and re-checks each on an independent, larger sample
(the L_M reported and used is the larger of the two maxima). :func:`select_metric` then keeps
the κ whose tube erodes the positions least: a larger κ may buy a smaller L_M but pays
``sqrt(λ_max(M))`` in σ_M. Fitting takes seconds per κ, so the fits are cached on disk
under a key of the inputs and of the code they depend on (this module and the systems).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import cvxpy as cp
import numpy as np

from pipeline import tubes
from pipeline.erosion import Erosion, erosion_of
from pipeline.errors import ParameterError, check_range
from pipeline.provenance import code_version
from pipeline.systems import System

__all__ = ["METRIC_FIELDS", "Metric", "MetricCache", "MetricSettings", "checked",
           "contraction_metric", "fit_metrics",
           "metric_tube", "position_support", "sample_jacobians", "select_metric"]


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
        Number of Jacobians L was computed on.
    euclidean_L : float
        ``max_i ‖Jᵢ‖₂`` over the same Jacobians, for comparison.
    max_condition : float
        The cap κ the metric was fitted under.
    fit_samples : int
        Number of Jacobians the SDP was fitted on (0: L was computed on the fitting sample
        only, ``samples`` of them).
    """

    M: np.ndarray
    L: float
    condition: float
    samples: int
    euclidean_L: float
    max_condition: float = np.inf
    fit_samples: int = 0

    def weighted_norm(self, e: np.ndarray) -> np.ndarray:
        """``sqrt(eᵀ M e)`` for errors (..., n)."""
        e = np.asarray(e, dtype=float)
        return np.sqrt(np.einsum("...i,ij,...j->...", e, self.M, e))


def _contractions(M: np.ndarray, jacobians: np.ndarray) -> np.ndarray:
    """``‖M^{1/2} Jᵢ M^{-1/2}‖₂`` of each Jacobian, (N,)."""
    w, v = np.linalg.eigh(M)
    root = (v * np.sqrt(w)) @ v.T
    inverse_root = (v / np.sqrt(w)) @ v.T
    return np.linalg.norm(root @ jacobians @ inverse_root, ord=2, axis=(-2, -1))


def _contraction(M: np.ndarray, jacobians: np.ndarray) -> float:
    return float(_contractions(M, jacobians).max())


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
            with warnings.catch_warnings():
                # an inaccurate solution counts as infeasible below: CVXPY's warning says
                # nothing the bisection does not handle
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                problem.solve(solver=cp.CLARABEL)
            ok = problem.status == cp.OPTIMAL
        except cp.error.SolverError:
            ok = False
        except BaseException as error:  # Clarabel's Rust panics are not Exceptions
            # pyo3's PanicException (an eigen-decomposition failure inside Clarabel) derives
            # from BaseException; at this λ it means "no answer", as a SolverError does
            if type(error).__name__ != "PanicException":
                raise
            ok = False
        if ok and M.value is not None:
            high, best = mid, 0.5 * (M.value + M.value.T)
        else:
            low = mid
    w = np.linalg.eigvalsh(best)
    best = best / w.min()  # λ_min = 1 (the solver's M may sit a hair below its bound)
    return Metric(M=best, L=_contraction(best, J), condition=float(w.max() / w.min()),
                  samples=J.shape[0], euclidean_L=euclidean, max_condition=float(max_condition))


def checked(metric: Metric, jacobians: np.ndarray) -> Metric:
    """``metric`` with L (and the Euclidean value) re-computed on independent Jacobians.

    The result reports the larger of the fitting and the checking maxima, over both samples.
    """
    J = np.asarray(jacobians, dtype=float)
    euclidean = float(np.linalg.norm(J, ord=2, axis=(-2, -1)).max())
    return dataclasses.replace(
        metric, L=max(metric.L, _contraction(metric.M, J)),
        euclidean_L=max(metric.euclidean_L, euclidean),
        fit_samples=metric.samples, samples=metric.samples + J.shape[0])


@dataclass(frozen=True)
class MetricSettings:
    """How :func:`fit_metrics` samples and fits (config group ``bound.metric``)."""

    #: Random states the SDP is fitted on (each with every vertex of U).
    states: int = 200
    #: Independent random states L_M is re-checked on (each with every vertex of U).
    check_states: int = 20_000
    #: Caps κ on cond(M) to fit under; :func:`select_metric` keeps the best one.
    conditions: tuple[float, ...] = (3.0, 10.0, 100.0, 1000.0)
    #: Bisection tolerance on L.
    tol: float = 1e-3
    #: Refits after moving the worst-contracting checking Jacobians into the fitting set
    #: (the worst Jacobians are rare; a fit on a random sample alone misses them).
    rounds: int = 2
    #: Jacobians moved per refit.
    added: int = 100
    #: Directory of the on-disk cache of fits (None: no cache; see :class:`MetricCache`).
    cache: str | None = "results/cache/metrics"


class MetricCache(Protocol):
    """Where fitted metrics are kept between runs (:mod:`pipeline.sinks.metric_cache`)."""

    def load(self, key: str) -> list[Metric] | None:
        """The metrics stored under ``key``, or None."""

    def store(self, key: str, metrics: list[Metric]) -> None:
        """Keep ``metrics`` under ``key`` (atomically)."""


def sample_jacobians(system: System, low: Sequence[float], high: Sequence[float],
                     states: int, seed: int) -> np.ndarray:
    """``∂f/∂x`` at ``states`` uniform states in ``[low, high]`` times every vertex of U.

    For a Jacobian affine in u (both paper systems) the LMI ``JᵀMJ ⪯ L²M`` is convex in u,
    so the vertices stand for all of U at each sampled state. Returns (states · 2^p, n, n).
    """
    lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    if lo.shape != (system.n,) or hi.shape != (system.n,) or np.any(lo > hi):
        raise ParameterError("system.lipschitz_region", {"low": list(low), "high": list(high)},
                             f"low <= high with {system.n} entries each")
    X = np.random.default_rng(seed).uniform(lo, hi, (states, system.n))
    V = system.input_vertices()
    return system.jac_x(np.repeat(X, len(V), axis=0), np.tile(V, (states, 1)))


def fit_metrics(system: System, low: Sequence[float], high: Sequence[float],
                settings: MetricSettings, seed: int, cache: MetricCache | None = None,
                cache_key: dict | None = None,
                fit_jacobians: np.ndarray | None = None) -> list[Metric]:
    """One checked metric per κ in ``settings.conditions`` over the box and all of U.

    Parameters
    ----------
    system : System
    low, high : the state box (the system's ``lipschitz_region``)
    settings : MetricSettings
    seed : int
        Seeds the fitting sample (``seed``) and the checking sample (``seed + 1``).
    cache : MetricCache, optional
        Where fits are stored and re-used for the same key and code version.
    cache_key : dict, optional
        What identifies the system beyond its name (its config); needed to use ``cache``.
    fit_jacobians : (N, n, n) array, optional
        The Jacobians to fit on instead of ``settings.states`` random states: where the
        supremum is known to be attained (a certifying system's vertices), a few dozen of
        them fit better than thousands of random ones.
    """
    key = None
    if cache is not None and cache_key is not None:
        key = hashlib.sha256(json.dumps(
            {"system": system.name, "key": cache_key, "low": list(low), "high": list(high),
             "settings": dataclasses.asdict(settings), "seed": seed,
             "fit": None if fit_jacobians is None else hashlib.sha256(
                 np.ascontiguousarray(fit_jacobians).tobytes()).hexdigest(),
             "code": code_version("metric.py", "systems")},
            sort_keys=True, default=str).encode()).hexdigest()[:16]
        stored = cache.load(key)
        if stored is not None:
            return stored
    fit = (sample_jacobians(system, low, high, settings.states, seed)
           if fit_jacobians is None else np.asarray(fit_jacobians, dtype=float))
    check = sample_jacobians(system, low, high, settings.check_states, seed + 1)
    metrics = [_fit_and_check(fit, check, kappa, settings) for kappa in settings.conditions]
    if key is not None and cache is not None:
        cache.store(key, metrics)
    return metrics


def _fit_and_check(fit: np.ndarray, check: np.ndarray, kappa: float,
                   settings: MetricSettings) -> Metric:
    """Fit under κ, then refit with the worst checking Jacobians added, ``rounds`` times."""
    initial = fit.shape[0]
    metric = contraction_metric(fit, max_condition=kappa, tol=settings.tol)
    for _ in range(settings.rounds):
        ratios = _contractions(metric.M, check)
        if ratios.max() <= metric.L:
            break
        fit = np.concatenate([fit, check[np.argsort(ratios)[-settings.added:]]])
        metric = contraction_metric(fit, max_condition=kappa, tol=settings.tol)
    # L over every sample; the checking Jacobians moved into the fit are counted once
    return dataclasses.replace(checked(metric, check), samples=initial + check.shape[0],
                               fit_samples=fit.shape[0])


#: The scalar fields of :class:`Metric` besides M (what a cache stores).
METRIC_FIELDS = ("L", "condition", "samples", "euclidean_L", "max_condition", "fit_samples")


def select_metric(candidates: Sequence[Metric],
                  tube_of: Callable[[Metric], tubes.Tube]) -> tuple[Metric, tubes.Tube]:
    """The candidate whose tube has the smallest position reach ``max_t r_t sqrt(λ_max(P))``.

    ``P = (M⁻¹)_pp`` (positions first two coordinates): the deepest erosion the obstacles
    see. Ties keep the earlier (smaller κ) candidate.
    """
    best = None
    for metric in candidates:
        tube = tube_of(metric)
        reach = erosion_of(tube).max_reach
        if best is None or reach < best[0]:
            best = (reach, metric, tube)
    if best is None:
        raise ParameterError("bound.metric.conditions", [], "at least one κ >= 1")
    return best[1], best[2]


def metric_tube(metric: Metric, sigma: float, n: int, T: int, delta: float,
                **options) -> tubes.Tube:
    """The ``liu`` tube of ``z = M^{1/2} e``: radii in the metric norm ``sqrt(eᵀ M e)``.

    ``options`` are ``liu``'s (``eps``, ``dt``). The tube carries ``weight = M`` and the
    metric's statistics in its params.
    """
    sigma_metric = sigma * float(np.sqrt(np.linalg.eigvalsh(metric.M).max()))
    tube = tubes.compute("liu", L=metric.L, sigma=sigma_metric, n=n, T=T, delta=delta,
                         **options)
    params = {**tube.params, "sigma": sigma, "sigma_metric": sigma_metric, "L_M": metric.L,
              "condition": metric.condition, "max_condition": metric.max_condition,
              "metric_samples": metric.samples, "metric_fit_samples": metric.fit_samples,
              "euclidean_L": metric.euclidean_L}
    return dataclasses.replace(tube, name="liu_metric", weight=metric.M, params=params)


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
    shadow = Erosion(np.zeros(1), metric.M, position)
    return float(radius) * shadow.support(np.atleast_2d(np.asarray(directions, dtype=float)))

