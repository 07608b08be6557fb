"""Probabilistic tube bounds: radius curves r_0..r_T with P(‖X_t - x_t‖ <= r_t) >= 1 - δ.

Every bound is a pure function of (L, σ, n, T, δ) plus options, registered by name, returning a
:class:`Tube`. The formulas are those of ``THEORY.md`` sections 2-4:

- ``liu``: Liu, Jafarpour & Chen (2025), Thm 5, trajectory-level (all t <= T at once);
- ``kohler``: Markov's inequality on the second-moment recursion, per time instant only;
- ``kohler_union``: the same spent as δ/T per step (union bound), trajectory-level;
- ``empirical``: the (1-δ) sample quantile of simulated errors, a ground truth, not a guarantee.

Here σ is the sub-Gaussian parameter (``E exp(λ<l,w>) <= exp(λ²σ²/2)``), not σ².
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import ParameterError, check_range

__all__ = [
    "Tube",
    "available",
    "compute",
    "empirical",
    "formula",
    "geometric_sum",
    "kohler",
    "kohler_union",
    "liu",
    "liu_G",
    "liu_optimal_G",
    "needs_samples",
    "register",
    "with_bias",
]


@dataclass(frozen=True)
class Tube:
    """A radius curve around the nominal trajectory.

    Attributes
    ----------
    name : str
        Registered name of the bound that produced it.
    radii : numpy.ndarray
        Radii ``r_0..r_T``, shape ``(T + 1,)``.
    trajectory_level : bool
        True if ``P(‖e_t‖ <= r_t for all t <= T) >= 1 - δ``; False if the bound only holds
        at each time instant separately.
    guaranteed : bool
        True for an analytic bound; False for a statistical estimate (``empirical``).
    delta : float
        The probability level δ.
    params : Mapping[str, Any]
        Inputs and chosen options (e.g. the optimised ``eps`` and ``dt``), for provenance.
    weight : numpy.ndarray or None
        W of the norm ``sqrt(eᵀ W e)`` the radii bound (a contraction metric,
        :mod:`pipeline.metric`); None: the Euclidean norm.
    coordinates : tuple of int or None
        The state coordinates whose error the radii bound (None: the whole state).
    margin : float
        Added to the radii where obstacles are inflated (the body's distance from the
        tracked point; :class:`~pipeline.systems.ErrorModel`).
    region : (low, high) arrays or None
        The state box where the tube's L holds (±inf: unbounded); the MPC keeps the
        nominal inside it, shrunk by the tube. None: everywhere.
    row_depths : callable or None
        Depths of the linear path constraints' rows taken together, ``rows (R, n) -> (T + 1,
        R)``, for a bound that guarantees those rows more tightly than its radii do (the
        union over rows of ``prs_union``'s ``rows: true``); None: the radii's support.
    """

    name: str
    radii: np.ndarray
    trajectory_level: bool
    guaranteed: bool
    delta: float
    params: Mapping[str, Any] = field(default_factory=dict)
    weight: np.ndarray | None = None
    coordinates: tuple[int, ...] | None = None
    margin: float = 0.0
    region: tuple[np.ndarray, np.ndarray] | None = None
    row_depths: Callable[[np.ndarray], np.ndarray] | None = None

    @property
    def T(self) -> int:
        """Horizon, so that ``radii`` has ``T + 1`` entries."""
        return int(self.radii.shape[0]) - 1

    @property
    def max_radius(self) -> float:
        """Largest radius over the horizon (the erosion depth a path must afford)."""
        return float(np.max(self.radii))


BoundFunction = Callable[..., Tube]
_REGISTRY: dict[str, BoundFunction] = {}
_COMMON = ("L", "sigma", "n", "T", "delta")


def register(name: str) -> Callable[[BoundFunction], BoundFunction]:
    """Register a bound function under ``name`` so configs can pick it."""

    def decorator(function: BoundFunction) -> BoundFunction:
        if name in _REGISTRY:
            raise ValueError(f"bound {name!r} is already registered")
        _REGISTRY[name] = function
        return function

    return decorator


def available() -> tuple[str, ...]:
    """Names of the registered bounds."""
    return tuple(sorted(_REGISTRY))


def needs_samples(name: str) -> bool:
    """Whether the formula ``name`` is an estimate from simulated errors (takes ``errors``)."""
    return "errors" in inspect.signature(formula(name)).parameters


def formula(name: str) -> BoundFunction:
    """The function registered as ``name`` (its keyword options are its signature)."""
    if name not in _REGISTRY:
        raise ParameterError("bound", name, f"one of {', '.join(available())}")
    return _REGISTRY[name]


def compute(
    name: str, *, L: float, sigma: float, n: int, T: int, delta: float, **options: Any
) -> Tube:
    """Compute the tube of the bound ``name``.

    Parameters
    ----------
    name : str
        A registered bound (see :func:`available`).
    L : float
        Lipschitz constant of ``f`` in x, ``L >= 0``.
    sigma : float
        Sub-Gaussian parameter σ of the noise (not σ²), ``σ > 0``.
    n : int
        State dimension, ``n >= 1``.
    T : int
        Horizon, ``T >= 1``; the tube has ``T + 1`` radii.
    delta : float
        Failure probability, ``0 < δ < 1``.
    **options
        Bound-specific options (e.g. ``eps``, ``dt`` for ``liu``). Unknown options are
        rejected.

    Returns
    -------
    Tube

    Raises
    ------
    ParameterError
        For an unknown bound, an unknown option or any value out of range.
    """
    if name not in _REGISTRY:
        raise ParameterError("bound", name, f"one of {', '.join(available())}")
    function = _REGISTRY[name]
    accepted = set(inspect.signature(function).parameters) - set(_COMMON)
    for key in options:
        if key not in accepted:
            allowed = ", ".join(sorted(accepted)) or "no options"
            raise ParameterError(f"bound option {key!r} of {name}", options[key], allowed)
    L = check_range("L", L, low=0.0)
    sigma = check_range("sigma", sigma, low=0.0, low_open=True)
    n = check_range("n", n, low=1, integer=True)
    T = check_range("T", T, low=1, integer=True)
    delta = check_range("delta", delta, low=0.0, high=1.0, low_open=True, high_open=True)
    tube = function(L=L, sigma=sigma, n=n, T=T, delta=delta, **options)
    if tube.guaranteed and not np.all(np.isfinite(tube.radii)):
        # an infinite radius bounds nothing: the row is shown, never as a guarantee
        tube = dataclasses.replace(tube, guaranteed=False,
                                   params={**tube.params, "not_finite": True})
    return tube


def with_bias(tube: Tube, *, L: float, bias: float, coordinates: tuple[int, ...],
              margin: float) -> Tube:
    """``tube`` of the centred noise plus the drift of a bounded conditional mean.

    With ``e⁺ = L e + ν̄ + μ``, ``‖μ‖ <= bias``, the error is the centred part (which ``tube``
    bounds) plus ``Σ_s L^(t-1-s) μ_s``, of norm at most ``bias (1 - L^t)/(1 - L)``: adding it
    keeps the guarantee (trajectory-level or per time, as ``tube``'s).
    """
    drift = bias * geometric_sum(L, np.arange(tube.radii.shape[0]))
    params = {**tube.params, "bias_per_step": float(bias), "margin": float(margin)}
    return dataclasses.replace(tube, radii=tube.radii + drift, params=params,
                               coordinates=tuple(coordinates), margin=float(margin))


# --- shared math -----------------------------------------------------------------------------


def geometric_sum(q: float, k: np.ndarray | int) -> np.ndarray:
    """Return ``sum_{j=0}^{k-1} q**j`` elementwise for integer counts ``k >= 0``.

    Equals ``(1 - q**k) / (1 - q)`` but is stable near ``q = 1`` (where it tends to ``k``)
    and handles ``q = 0`` and ``q = inf`` (from L = 0) exactly.
    """
    k = np.asarray(k, dtype=float)
    if q == 1.0:
        return k.copy()
    if q == 0.0:
        return np.where(k >= 1, 1.0, 0.0)
    if math.isinf(q):
        return np.where(k >= 2, np.inf, k)
    log_q = math.log(q)
    with np.errstate(over="ignore"):
        return np.expm1(k * log_q) / math.expm1(log_q)


def liu_G(n: int, log_term: np.ndarray | float, eps: np.ndarray | float) -> np.ndarray:
    """``G(ℓ) = ε1 n + ε2 ℓ`` with ``ε1 = -log(1-ε²)/ε²`` and ``ε2 = 2/ε²`` (broadcasts)."""
    eps_sq = np.square(np.asarray(eps, dtype=float))
    G: np.ndarray = (-np.log1p(-eps_sq) * n + 2.0 * np.asarray(log_term, dtype=float)) / eps_sq
    return G


def liu_optimal_G(n: int, log_term: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Minimise ``G(ℓ)`` over ``ε ∈ (0, 1)``; vectorised over ``ℓ > 0``.

    With ``s = ε²`` and ``y = -log(1 - s)``, ``G = (n y + 2ℓ) / s`` and the stationarity
    condition is ``e^y - 1 - y = 2ℓ / n``, whose left side is increasing on ``y > 0``, so the
    minimiser is unique. We bisect on ``y`` to machine precision: the optimum depends only on
    (n, ℓ), never on data, so optimising it keeps the guarantee.

    Returns
    -------
    G, eps : numpy.ndarray
        The minimal ``G`` and the minimising ``ε`` for each ``ℓ``.
    """
    ell = np.asarray(log_term, dtype=float)
    c = 2.0 * ell / n
    # e^y - 1 - y >= y²/2 and >= e^y / 2 - 1 give a bracket [0, hi] with φ(hi) >= c.
    lo = np.zeros_like(c)
    hi = np.sqrt(2.0 * c) + np.log(2.0 * c + 2.0) + 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        too_small = np.expm1(mid) - mid < c
        lo = np.where(too_small, mid, lo)
        hi = np.where(too_small, hi, mid)
    y = 0.5 * (lo + hi)
    s = -np.expm1(-y)
    return (n * y + 2.0 * ell) / s, np.sqrt(s)


def _second_moment(L: float, sigma: float, n: int, T: int) -> np.ndarray:
    """``E_t = n σ² (1 - L^{2t}) / (1 - L²)`` bounds ``E‖e_t‖²`` (Liu et al. 2024, Prop. 2)."""
    return n * sigma**2 * geometric_sum(L * L, np.arange(T + 1))


# --- the bounds ------------------------------------------------------------------------------


@register("liu")
def liu(
    *,
    L: float,
    sigma: float,
    n: int,
    T: int,
    delta: float,
    eps: float | None = None,
    dt: int | None = None,
) -> Tube:
    """The tight trajectory-level tube of Liu, Jafarpour & Chen (2025, Thm 5).

    Parameters
    ----------
    L, sigma, n, T, delta
        See :func:`compute`.
    eps : float, optional
        ``ε ∈ (0, 1)``. Default: the ``ε`` minimising ``G`` (computed in closed form).
    dt : int, optional
        Window length ``Δt ∈ 1..T`` (only used when ``L < 1``), with ``ceil(T/Δt)`` windows.
        Default: the single ``Δt`` that minimises ``max_t r_t = r_T``.

    Notes
    -----
    ``r_0 = 0`` always: ``X_0 = x_0`` so ``e_0 = 0`` surely, and the ``t = 0`` event costs
    no probability. The ``L >= 1`` formula is used only for ``L >= 1``; for ``L < 1`` it
    under-covers at small t.
    """
    if eps is not None:
        eps = check_range("eps", eps, low=0.0, high=1.0, low_open=True, high_open=True)
    if dt is not None:
        dt = check_range("dt", dt, low=1, high=T, integer=True)
    t = np.arange(T + 1)

    def G_of(log_term: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if eps is None:
            return liu_optimal_G(n, log_term)
        return liu_G(n, log_term, eps), np.full(np.shape(log_term), eps)

    if L < 1.0:
        growth = np.sqrt(geometric_sum(L * L, t))
        candidates = np.arange(1, T + 1) if dt is None else np.array([dt])
        inv_sq = (1.0 / L) * (1.0 / L) if L > 0.0 else math.inf  # `**` would raise on overflow
        window = np.sqrt(geometric_sum(inv_sq, candidates - 1))
        n_windows = np.ceil(T / candidates)
        log_term = np.log(2.0 * n_windows / delta)
        G, eps_used = G_of(log_term)
        r_T = sigma * (growth[-1] + window) * np.sqrt(G)
        best = int(np.argmin(r_T))  # ties -> smallest Δt
        radii = sigma * (growth + window[best]) * math.sqrt(G[best])
        chosen_dt = int(candidates[best])
        chosen_eps = float(eps_used[best])
        branch = "L<1"
    else:
        log_term = np.array([math.log(1.0 / delta)])
        G, eps_used = G_of(log_term)
        spread = float(geometric_sum(L**-2, T))
        radii = np.exp(t * math.log(L)) * sigma * math.sqrt(spread * float(G[0]))
        chosen_dt = None
        chosen_eps = float(eps_used[0])
        branch = "L>=1"
    radii = np.asarray(radii, dtype=float)
    radii[0] = 0.0
    params = {"L": L, "sigma": sigma, "n": n, "T": T, "eps": chosen_eps, "dt": chosen_dt,
              "branch": branch}
    return Tube("liu", radii, trajectory_level=True, guaranteed=True, delta=delta, params=params)


@register("kohler")
def kohler(*, L: float, sigma: float, n: int, T: int, delta: float) -> Tube:
    """Per-time bound ``r_t = sqrt(E_t / δ)`` (Markov on the second moment).

    Only ``P(‖e_t‖ <= r_t) >= 1 - δ`` at each single t: this is the Köhler-style erosion
    the paper compares against, not a trajectory-level guarantee.
    """
    radii = np.sqrt(_second_moment(L, sigma, n, T) / delta)
    params = {"L": L, "sigma": sigma, "n": n, "T": T}
    return Tube("kohler", radii, trajectory_level=False, guaranteed=True, delta=delta,
                params=params)


@register("kohler_union")
def kohler_union(*, L: float, sigma: float, n: int, T: int, delta: float) -> Tube:
    """Per-time bound at level δ/T at each of t = 1..T: trajectory-level by the union bound."""
    radii = np.sqrt(_second_moment(L, sigma, n, T) * T / delta)
    params = {"L": L, "sigma": sigma, "n": n, "T": T}
    return Tube("kohler_union", radii, trajectory_level=True, guaranteed=True, delta=delta,
                params=params)


@register("empirical")
def empirical(
    *,
    L: float,
    sigma: float,
    n: int,
    T: int,
    delta: float,
    errors: np.ndarray | None = None,
    shape: str | np.ndarray = "rms",
) -> Tube:
    """The tightest tube of a given shape that the sampled errors stay in w.p. 1 - δ.

    Parameters
    ----------
    L, sigma, n, T, delta
        See :func:`compute`; ``L``, ``sigma`` and ``n`` only enter through the ``liu`` shape.
    errors : numpy.ndarray
        Error samples ``X_t - x_t`` from simulated pairs with shared inputs: shape
        ``(N, T + 1, n)``, or their norms, shape ``(N, T + 1)``.
    shape : {"rms", "liu", "constant"} or numpy.ndarray
        The curve ``s_t`` that is scaled: the samples' root-mean-square ``‖e_t‖`` (default: a
        shape from the data alone, so the estimate does not inherit a wrong L), the ``liu``
        radius curve, a constant, or a positive array of shape ``(T + 1,)`` (``s_0`` is
        ignored: ``e_0 = 0``).

    Returns
    -------
    Tube
        ``radii = q s_t`` with q the (1-δ) sample quantile (taken upward, the conservative
        order statistic) of ``max_{t>=1} ‖e_t‖ / s_t``. ``guaranteed`` is False: it is an
        estimate for one system and policy, used to show how conservative the bounds are.

    Raises
    ------
    ParameterError
        If ``errors`` is missing, has the wrong shape, or has fewer than ``1/δ`` samples (the
        quantile would then just be the sample maximum and say nothing about δ).
    """
    if errors is None:
        raise ParameterError("errors", None, "an array of error samples of shape (N, T+1[, n])")
    errors = np.asarray(errors, dtype=float)
    norms = np.linalg.norm(errors, axis=-1) if errors.ndim == 3 else errors
    if norms.ndim != 2 or norms.shape[1] != T + 1:
        raise ParameterError("errors", f"array of shape {errors.shape}",
                             f"shape (N, {T + 1}) or (N, {T + 1}, n)")
    n_samples = norms.shape[0]
    if n_samples * delta < 1.0:
        raise ParameterError("errors", f"{n_samples} samples",
                             f"at least 1/delta = {math.ceil(1 / delta)} samples for delta = "
                             f"{delta:g}")
    if isinstance(shape, str):
        if shape == "rms":
            curve = np.sqrt(np.mean(norms**2, axis=0))
            if np.any(curve[1:] <= 0):
                raise ParameterError("errors", "samples with zero error at some t > 0",
                                     "noisy samples (or another shape)")
        elif shape == "liu":
            curve = liu(L=L, sigma=sigma, n=n, T=T, delta=delta).radii
        elif shape == "constant":
            curve = np.ones(T + 1)
        else:
            raise ParameterError("shape", shape,
                                 "'rms', 'liu', 'constant' or an array of shape (T+1,)")
        shape_name = shape
    else:
        curve = np.asarray(shape, dtype=float)
        if curve.shape != (T + 1,) or np.any(curve[1:] <= 0):
            raise ParameterError("shape", f"array of shape {curve.shape}",
                                 f"a positive array of shape ({T + 1},)")
        shape_name = "custom"
    ratios = np.max(norms[:, 1:] / curve[1:], axis=1)
    scale = float(np.quantile(ratios, 1.0 - delta, method="higher"))
    radii = scale * curve
    radii[0] = 0.0
    params = {"L": L, "sigma": sigma, "n": n, "T": T, "shape": shape_name,
              "n_samples": n_samples, "scale": scale}
    return Tube("empirical", radii, trajectory_level=True, guaranteed=False, delta=delta,
                params=params)
