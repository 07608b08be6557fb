"""Probabilistic reachable sets of a linear Gaussian error: the peers' tubes (prs, prs_union).

For ``e_{t+1} = A e_t + w_t`` with ``w_t ~ N(0, W)`` i.i.d. and ``e_0 = 0`` (the error of a
linear system whose nominal twin is driven by the same inputs), ``e_t ~ N(0, Σ_t)`` exactly,
``Σ_{t+1} = A Σ_t Aᵀ + W``, and ``e_tᵀ Σ_t⁻¹ e_t`` is χ² with n degrees of freedom. So

- ``prs`` (per time, the sets stochastic MPC codes such as ETH's ampyc propagate):
  ``P(e_tᵀ Σ_t⁻¹ e_t <= χ²_n(1 - δ)) = 1 - δ`` at each t separately;
- ``prs_union`` (the whole trajectory): the same at level ``1 - δ/T`` for each of
  t = 1..T, so by a union bound all of them hold at once with probability ``>= 1 - δ``.

Both are exact for linear dynamics with Gaussian noise only; for anything else (a
linearisation, another noise) they are not a guarantee, and :class:`PRSBound` says so.

``prs_union`` with ``rows: true`` also guarantees the linear path constraints ``G x <= g``
(the state box) row by row: ``a·e_t ~ N(0, aᵀ Σ_t a)``, so with R rows of G and
``z = Φ⁻¹(1 - δ/(R T))`` the event ``a·e_t <= z sqrt(aᵀ Σ_t a)`` fails for some row and some
t = 1..T with probability at most ``R T δ/(R T) = δ`` (:class:`RowUnion`). That is tighter than
the ellipsoid's ``sqrt(χ²_n(1 - δ/T)) sqrt(aᵀ Σ_∞ a)`` (one scalar quantile per row against
a χ² one per time), and it covers those rows only: a run with obstacles, which need the
whole ellipsoid, is refused in the config.

The MPC erodes with one ellipsoid shape per tube (:class:`~pipeline.erosion.Erosion`), so
the time-varying ellipsoids are enclosed in the stationary covariance's shape: with
``Σ_∞ = A Σ_∞ Aᵀ + W`` and ``Σ_t ⪯ Σ_∞``, ``{e : eᵀ Σ_t⁻¹ e <= c}`` lies in
``{e : eᵀ Σ_∞⁻¹ e <= c λ_max(Σ_∞^{-½} Σ_t Σ_∞^{-½})}``, the same as the exact set at
stationarity (where a tightening is largest) and wider before it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.stats import chi2, norm

from pipeline import tubes
from pipeline.errors import ParameterError

__all__ = ["RowUnion", "covariances", "prs_radii", "prs_tube", "stationary_covariance"]


def covariances(A: np.ndarray, W: np.ndarray, T: int) -> np.ndarray:
    """``Σ_0 = 0, Σ_{t+1} = A Σ_t Aᵀ + W``: the error covariances, shape ``(T + 1, n, n)``."""
    n = A.shape[0]
    sigma = np.zeros((T + 1, n, n))
    for t in range(T):
        sigma[t + 1] = A @ sigma[t] @ A.T + W
    return sigma


def stationary_covariance(A: np.ndarray, W: np.ndarray, name: str = "prs") -> np.ndarray:
    """``Σ_∞ = A Σ_∞ Aᵀ + W`` (A Schur stable).

    Raises
    ------
    ParameterError
        ``bound``: A is not Schur stable (no stationary error, no reachable set).
    """
    radius = float(np.max(np.abs(np.linalg.eigvals(A))))
    if radius >= 1.0:
        raise ParameterError("bound", name, f"a stabilised linear(ised) error: the "
                             f"closed-loop Jacobian's spectral radius is {radius:.4g} >= 1")
    stationary: np.ndarray = solve_discrete_lyapunov(A, W)
    return 0.5 * (stationary + stationary.T)


def prs_radii(A: np.ndarray, W: np.ndarray, T: int, level: float, name: str = "prs"
              ) -> tuple[np.ndarray, np.ndarray]:
    """Radii ``r_t`` in the norm ``sqrt(eᵀ Σ_∞⁻¹ e)`` of sets holding each ``e_t`` with
    probability ``level``, and the weight ``Σ_∞⁻¹`` (module docstring)."""
    stationary = stationary_covariance(A, W, name)
    values, vectors = np.linalg.eigh(stationary)
    inverse_root = (vectors / np.sqrt(values)) @ vectors.T
    threshold = float(chi2.ppf(level, A.shape[0]))
    spread = np.array([np.linalg.eigvalsh(inverse_root @ s @ inverse_root).max()
                       for s in covariances(A, W, T)])
    return np.sqrt(threshold * np.clip(spread, 0.0, None)), np.linalg.inv(stationary)


@dataclass(frozen=True, eq=False)  # arrays inside
class RowUnion:
    """Depths of linear constraint rows that hold for all rows and all t at once.

    Parameters
    ----------
    A : (n, n) array
        The error's dynamics, ``e_{t+1} = A e_t + w_t``, ``e_0 = 0``.
    W : (n, n) array
        The noise covariance (positive semi-definite).
    T : int
    delta : float
        The probability that some row at some t = 1..T is exceeded, at most; in (0, 1).

    The variance of ``a·e_t`` is ``Σ_{k<t} ‖Rᵀ (Aᵀ)^k a‖²`` (``W = R Rᵀ``), summed from the
    propagated row rather than read off ``Σ_t``: a sum of squares, so a non-normal A whose
    ``Σ_t`` has huge entries cannot cancel a small variance away (``aᵀ Σ_t a`` in floating
    point can, to zero). Rows are scaled to unit length first (the depth scales with
    ``|a|``), so that a tiny row cannot underflow. The sum is still floating point: on an
    adversarial A with entries 1.5e5 it is within 1e-6 relative of an 80-digit value
    (``tests/test_prs.py``).
    """

    A: np.ndarray
    W: np.ndarray
    T: int
    delta: float

    def __post_init__(self) -> None:
        if not 0.0 < self.delta < 1.0:
            raise ParameterError("delta", self.delta, "in (0, 1)")
        if int(self.T) < 1:
            raise ParameterError("T", self.T, "an integer >= 1")

    def multiplier(self, count: int) -> float:
        """``z = Φ⁻¹(1 - δ/(count T))``: the standard deviations each of ``count`` rows gets."""
        return float(norm.isf(self.delta / (count * self.T)))

    def standard_deviations(self, rows: np.ndarray) -> np.ndarray:
        """``sqrt(Var(a·e_t))`` for each unit row a of ``rows`` (R, n) and t = 0..T."""
        values, vectors = np.linalg.eigh(0.5 * (self.W + self.W.T))
        root = vectors * np.sqrt(np.clip(values, 0.0, None))          # W = root rootᵀ
        propagated = np.array(rows, dtype=float)                      # (Aᵀ)^k a, as rows
        variance = np.zeros((self.T + 1, rows.shape[0]))
        for t in range(1, self.T + 1):
            variance[t] = variance[t - 1] + np.sum((propagated @ root) ** 2, axis=1)
            propagated = propagated @ self.A
        return np.sqrt(variance)

    def depths(self, rows: np.ndarray) -> np.ndarray:
        """``z sqrt(Var(a·e_t))`` for each row a of ``rows`` (R, n) and t = 0..T, (T + 1, R).

        Rows that weigh no state (input rows) are not exceeded by the error and take no
        share of δ; every other row of the constraints must be in ``rows`` (their count
        splits δ).

        Raises
        ------
        ParameterError
            ``rows`` is not a finite (R, n) array.
        """
        rows = np.atleast_2d(np.asarray(rows, dtype=float))
        n = self.A.shape[0]
        if rows.ndim != 2 or rows.shape[1] != n or not np.all(np.isfinite(rows)):
            raise ParameterError("rows", list(rows.shape), f"a finite (R, {n}) array")
        scale = np.max(np.abs(rows), axis=1)
        weighs = scale > 0.0
        count = int(weighs.sum())
        depths = np.zeros((self.T + 1, rows.shape[0]))
        if count == 0:
            return depths
        unit = rows[weighs] / scale[weighs, None]
        length = np.linalg.norm(unit, axis=1)
        unit = unit / length[:, None]
        depths[:, weighs] = (self.multiplier(count) * self.standard_deviations(unit)
                             * (scale[weighs] * length)[None, :])
        return depths


def prs_tube(A: np.ndarray, W: np.ndarray, T: int, delta: float, *, union: bool,
             exact: bool, rows: bool = False) -> tubes.Tube:
    """The ``prs`` (per time) or ``prs_union`` (all t) tube.

    Parameters
    ----------
    A : (n, n) array
        The error's dynamics (the closed loop's Jacobian).
    W : (n, n) array
        The noise covariance.
    T : int
    delta : float
    union : bool
        All t at once (level ``1 - δ/T`` per step) rather than each t.
    exact : bool
        Whether the error really is linear and Gaussian (then the tube is guaranteed).
    rows : bool
        Also the path constraints' rows by a union over rows and t (:class:`RowUnion`);
        ``union`` only.
    """
    if rows and not union:
        raise ParameterError("bound.rows", True, "false for prs (per time); rows: true is "
                             "a union over rows and t, prs_union's")
    level = 1.0 - delta / T if union else 1.0 - delta
    name = "prs_union" if union else "prs"
    radii, weight = prs_radii(A, W, T, level, name)
    row_union = RowUnion(np.asarray(A, dtype=float), np.asarray(W, dtype=float), T,
                         delta) if rows else None
    return tubes.Tube(name=name, radii=radii, trajectory_level=union, guaranteed=exact,
                      delta=delta, weight=weight,
                      params={"level": level, "chi2": float(chi2.ppf(level, A.shape[0])),
                              "linear_gaussian": exact, **({"rows": True} if rows else {})},
                      row_depths=None if row_union is None else row_union.depths)
