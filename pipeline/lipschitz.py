"""Sampled Lipschitz estimates of ``f`` in x: ``max ‖∂f/∂x‖₂`` and the spectral radius.

A sampled maximum is a *lower* bound on the supremum of ``‖∂f/∂x‖₂`` over the region, not a
certified Lipschitz constant (THEORY section 6). The spectral radius of the Jacobian is what the
paper's values (0.96, 0.9985) match; it is not a Lipschitz constant in the Euclidean norm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from pipeline.errors import ParameterError
from pipeline.systems import System

__all__ = ["QUANTILES", "LipschitzEstimate", "estimate", "resolve", "visited_ratios"]

QUANTILES = (0.5, 0.9, 0.99, 0.999)


@dataclass(frozen=True)
class LipschitzEstimate:
    """What sampling ``∂f/∂x`` over a state box and the input box found.

    Attributes
    ----------
    system : str
    max_norm : float
        Largest sampled ``‖∂f/∂x‖₂``: a lower bound on the Lipschitz constant over the region.
    norm_quantiles : dict[str, float]
        Quantiles of the sampled norms, keyed ``"q50"``, ``"q90"``, ...
    max_spectral_radius, median_spectral_radius : float
        Of the sampled Jacobians.
    n_states, n_inputs_per_state : int
        Sample sizes: states (random plus the box's vertices) times inputs (the input box's
        vertices plus one random input each).
    region_low, region_high : list[float]
        The state box.
    seed : int
    """

    system: str
    max_norm: float
    norm_quantiles: dict[str, float]
    max_spectral_radius: float
    median_spectral_radius: float
    n_states: int
    n_inputs_per_state: int
    region_low: list[float]
    region_high: list[float]
    seed: int

    def as_dict(self) -> dict:
        """Plain dictionary (for tables and JSON)."""
        return asdict(self)


def estimate(
    system: System,
    low: Sequence[float],
    high: Sequence[float],
    *,
    n_samples: int = 20_000,
    seed: int = 0,
) -> LipschitzEstimate:
    """Sample ``‖∂f/∂x‖₂`` and ``ρ(∂f/∂x)`` over ``[low, high]`` and all inputs in U.

    Each state (``n_samples`` uniform ones plus the ``2**n`` vertices of the box) is paired
    with every vertex of U and with one uniform input. For a Jacobian affine in u (both paper
    systems), the norm is convex in u, so the vertices already give the max over all of U.

    Parameters
    ----------
    system : System
    low, high : sequence of float
        The state box, ``n`` entries each, ``low <= high``.
    n_samples : int
        Number of random states.
    seed : int
        Seed of the sampler.

    Returns
    -------
    LipschitzEstimate
    """
    lo = np.asarray(low, dtype=float)
    hi = np.asarray(high, dtype=float)
    if lo.shape != (system.n,) or hi.shape != (system.n,) or np.any(lo > hi):
        raise ParameterError("lipschitz.region", {"low": list(low), "high": list(high)},
                             f"low <= high with {system.n} entries each")
    rng = np.random.default_rng(seed)
    grid = np.meshgrid(*zip(lo, hi, strict=True), indexing="ij")
    corners = np.stack(grid, axis=-1).reshape(-1, system.n)
    states = np.concatenate([rng.uniform(lo, hi, (n_samples, system.n)), corners])
    vertices = system.input_vertices()
    random_u = rng.uniform(system.u_low, system.u_high, (states.shape[0], 1, system.p))
    inputs = np.concatenate([np.broadcast_to(vertices, (states.shape[0], *vertices.shape)),
                             random_u], axis=1)
    jac = system.jac_x(states[:, None, :], inputs)
    norms = np.linalg.norm(jac, ord=2, axis=(-2, -1)).ravel()
    radii = np.abs(np.linalg.eigvals(jac)).max(axis=-1).ravel()
    return LipschitzEstimate(
        system=system.name,
        max_norm=float(norms.max()),
        norm_quantiles={f"q{q * 100:g}": float(np.quantile(norms, q)) for q in QUANTILES},
        max_spectral_radius=float(radii.max()),
        median_spectral_radius=float(np.median(radii)),
        n_states=int(states.shape[0]),
        n_inputs_per_state=int(inputs.shape[1]),
        region_low=lo.tolist(),
        region_high=hi.tolist(),
        seed=seed,
    )


def resolve(choice: str | float, system: System, estimate_fn=None) -> tuple[float, str]:
    """Return ``(L, source)`` for the config's ``lipschitz`` choice.

    Parameters
    ----------
    choice : {"paper", "estimated"} or float
        ``paper``: the constant the paper states (for a linear system, the exact ``‖A‖₂``);
        ``estimated``: the sampled ``max ‖∂f/∂x‖₂`` from ``estimate_fn()``; a number: used as
        given.
    system : System
    estimate_fn : callable, optional
        Zero-argument function returning a :class:`LipschitzEstimate` (only for "estimated").
    """
    if isinstance(choice, str):
        if choice == "paper":
            if system.paper_lipschitz is not None:
                return float(system.paper_lipschitz), "paper"
            if hasattr(system, "A"):
                return float(np.linalg.norm(system.A, 2)), "exact (‖A‖₂)"
            raise ParameterError("lipschitz", choice, f"'estimated' or a number ({system.name} "
                                 "has no paper value)")
        if choice == "estimated":
            if estimate_fn is None:
                raise ParameterError("lipschitz.region", None, "a state box to sample over")
            return estimate_fn().max_norm, "estimated (sampled max ‖∂f/∂x‖₂)"
        raise ParameterError("lipschitz", choice, "'paper', 'estimated', 'certified' or a "
                             "number >= 0 ('certified' is resolved by the bound)")
    if isinstance(choice, bool) or not isinstance(choice, int | float) or choice < 0:
        raise ParameterError("lipschitz", choice, "'paper', 'estimated' or a number >= 0")
    return float(choice), "given"


def visited_ratios(system, X: np.ndarray, x: np.ndarray, u: np.ndarray,
                   weight: np.ndarray | None = None,
                   coordinates: tuple[int, ...] | None = None) -> np.ndarray:
    """One-step ratios ``‖f(X_t, u_t) - f(x_t, u_t)‖ / ‖X_t - x_t‖`` along a closed loop.

    The tube assumes ``‖f(X, u) - f(x, u)‖ <= L ‖X - x‖`` wherever the two trajectories go;
    a sampled estimate is only a lower bound on the supremum, so the runs check the pairs
    the closed loop actually visited. Steps with ``X_t = x_t`` (up to 1e-12) say nothing
    and are left out.

    Parameters
    ----------
    system : System
    X, x : (T + 1, n) arrays
        Actual and nominal states (shared inputs).
    u : (T, p) array
    weight : (n, n) array, optional
        Measure in ``‖e‖_W = sqrt(eᵀ W e)`` (a contraction metric's norm, whose L_M the
        tube uses); default Euclidean.
    coordinates : tuple of int, optional
        Measure only these coordinates (the tube of an exact error model bounds them).

    Returns
    -------
    (K,) array of the defined ratios, K <= T.
    """
    def norm(e: np.ndarray) -> np.ndarray:
        if coordinates is not None:
            e = e[..., list(coordinates)]
        if weight is None:
            return np.linalg.norm(e, axis=-1)
        return np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", e, weight, e), 0.0))

    before = norm(system.difference(X[:-1], x[:-1]))
    after = norm(system.difference(system.step(X[:-1], u), system.step(x[:-1], u)))
    defined = before > 1e-12
    return after[defined] / before[defined]

