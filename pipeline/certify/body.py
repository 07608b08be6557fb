"""A certified bound on how far a declared body moves when the state moves inside the tube.

A declared ``body`` is a point ``p(x)`` of the plane (a pole's tip, an arm's end effector),
not two of the states. The tube bounds the state error, ``‖X - x‖_W <= r``. Along the segment
from x to X (inside the certificate's box B, which is convex),

    p(X) - p(x) = ∫₀¹ ∂p/∂x(x + s e) ds · e,   e = X - x,

so with ``V = W^{-1/2}`` (``e = V v``, ``‖v‖₂ = ‖e‖_W``)

    ‖p(X) - p(x)‖₂ <= κ ‖e‖_W,   κ = sup_{ξ ∈ B} ‖∂p/∂x(ξ) V‖₂.

:func:`body_gain` proves an upper bound on κ: ∂p/∂x is enclosed on a grid of sub-boxes of B
(:mod:`~pipeline.certify.intervals`, rounded outward), and on each sub-box with centre C and
radius R (entrywise) every member ``C + Δ`` has ``‖(C + Δ) V‖₂ <= ‖C V‖₂ + ‖R |V|‖₂``
(``|ΔV| <= R |V|`` entrywise, and the spectral norm of a matrix is at most that of any
entrywise larger non-negative matrix). The MPC then keeps the nominal body clear of every
obstacle inflated by ``κ r_t`` (:mod:`pipeline.mpc.body`): the actual body is clear whenever
the error is in the tube.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from pipeline.certify.continuity import findings
from pipeline.certify.contraction import CertificateError
from pipeline.certify.intervals import enclose, enclose_pieces
from pipeline.systems.tape import JacobianTapes, dependence

__all__ = ["BodyGain", "body_gain"]

#: relative allowance for the rounding of the two spectral norms of each sub-box
_NORM_ALLOWANCE = 1e-9


@dataclass(frozen=True)
class BodyGain:
    """The certified gain of a body map on a box.

    Attributes
    ----------
    gain : float
        κ: ``‖p(X) - p(x)‖₂ <= κ ‖X - x‖_W`` for X and x in the box.
    sampled : float
        The largest ``‖∂p/∂x V‖₂`` at the sub-boxes' centres (κ is at least this).
    boxes : int
        Sub-boxes evaluated.
    columns : tuple of int
        The states the body depends on (the columns of ∂p/∂x that are not 0).
    """

    gain: float
    sampled: float
    boxes: int
    columns: tuple[int, ...]


def _grid(low: np.ndarray, high: np.ndarray, split: list[int], budget: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """A grid of sub-boxes of ``[low, high]``, cut along ``split`` into at most ``budget``."""
    per = max(1, int(np.floor(budget ** (1.0 / len(split))))) if split else 1
    edges = [np.linspace(low[i], high[i], per + 1) for i in split]
    cells = list(product(range(per), repeat=len(split)))
    lo = np.tile(low, (len(cells), 1))
    hi = np.tile(high, (len(cells), 1))
    for row, cell in enumerate(cells):
        for axis, (i, k) in enumerate(zip(split, cell, strict=True)):
            lo[row, i], hi[row, i] = edges[axis][k], edges[axis][k + 1]
    return lo, hi


def body_gain(tapes: JacobianTapes, low: np.ndarray, high: np.ndarray,
              root_inverse: np.ndarray | None = None, *, budget: int = 4096) -> BodyGain:
    """Certify ``κ >= sup_{ξ ∈ [low, high]} ‖∂p/∂x(ξ) V‖₂`` (module docstring).

    Parameters
    ----------
    tapes : JacobianTapes
        The body ``p(x)`` and ``∂p/∂x`` (a declared system's ``body_tapes()``).
    low, high : (n,) arrays
        The box (±inf where unbounded: allowed only where ∂p/∂x does not depend on it).
    root_inverse : (n, n) array, optional
        ``V = W^{-1/2}`` of the tube's norm (the identity for the Euclidean norm).
    budget : int
        At most this many sub-boxes.

    Returns
    -------
    BodyGain

    Raises
    ------
    CertificateError
        The body may jump or be undefined on the box, ∂p/∂x depends on an unbounded
        coordinate, or it has no finite enclosure (naming the coordinate or sub-box).
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    n = low.size
    V = np.eye(n) if root_inverse is None else np.asarray(root_inverse, dtype=float)
    broken = findings(tapes.successor, low, high)
    if broken:
        raise CertificateError("the body may jump or be undefined on the box, so no bound "
                               "on its Jacobian bounds how far it moves: "
                               + "; ".join(f.describe(tapes) for f in broken))
    columns = tuple(i for i, kind in enumerate(dependence(tapes.successor)) if kind != "none")
    split = [i for i, kind in enumerate(tapes.dependence) if kind != "none"]
    for i in split:
        if not (np.isfinite(low[i]) and np.isfinite(high[i])):
            raise CertificateError(f"{tapes.names[i]} is unbounded in the box, and the body's "
                                   f"Jacobian depends on it: bound it (system."
                                   f"lipschitz_region)")
    lo, hi = _grid(low, high, split, budget)
    j_lo, j_hi, owner = enclose_pieces(tapes.jacobian, lo, hi)
    # column-major (2, n) entries -> (pieces, 2, n)
    j_lo = j_lo.reshape(-1, n, 2).transpose(0, 2, 1)
    j_hi = j_hi.reshape(-1, n, 2).transpose(0, 2, 1)
    with np.errstate(invalid="ignore", over="ignore"):
        centre = (j_lo + j_hi) / 2
        radius = np.nextafter(np.maximum(j_hi - centre, centre - j_lo), np.inf)
    finite = np.isfinite(centre).all(axis=(1, 2)) & np.isfinite(radius).all(axis=(1, 2))
    if not finite.all():
        box = int(owner[np.flatnonzero(~finite)[0]])
        where = ", ".join(f"{tapes.names[i]} in [{lo[box, i]:.6g}, {hi[box, i]:.6g}]"
                          for i in split)
        raise CertificateError(f"the body's Jacobian has no finite enclosure on the sub-box "
                               f"{where or 'the whole box'}: shrink the box away from it")
    bounds = (np.linalg.norm(centre @ V, ord=2, axis=(1, 2))
              + np.linalg.norm(radius @ np.abs(V), ord=2, axis=(1, 2)))
    gain = float(bounds.max()) * (1.0 + _NORM_ALLOWANCE)
    with np.errstate(invalid="ignore"):
        middle = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2,
                          np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi, 0.0)))
    middle_lo, _, _ = enclose(tapes.jacobian, middle, middle)
    at_centres = middle_lo.reshape(-1, n, 2).transpose(0, 2, 1)
    sampled = float(np.linalg.norm(at_centres @ V, ord=2, axis=(1, 2)).max())
    return BodyGain(gain=gain, sampled=sampled, boxes=lo.shape[0], columns=columns)
