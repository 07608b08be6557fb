"""A certified upper bound on the contraction ``sup ‖S ∂f/∂x S⁻¹‖₂`` over a box of states and U.

With ``S = M^½`` this is the L_M of a contraction metric M; with S = I it is the Euclidean
Lipschitz constant L (THEORY section 13). The supremum runs over ``x`` in a state box and
``u`` in the input box, jointly a box ``Z`` in the coordinates ``z = (x, u)``.

How it is bounded
-----------------
- **Coordinates the Jacobian ignores** (symbolically: ``∂f/∂x`` does not depend on them, as
  the quadrotor's on its position) drop out; they may be unbounded.
- **Vertex coordinates**: where ``∂f/∂x`` is affine in a coordinate for the others fixed,
  ``z_i ↦ ‖S J S⁻¹‖₂`` is convex (a norm of an affine map), so over an interval its maximum
  is at an end. Convex in each such coordinate separately, the norm attains its maximum over
  their box at one of its vertices: all ``2^k`` are enumerated.
- **Branched coordinates** (the rest): branch and bound on sub-boxes. On a sub-box (at one
  vertex of the others) the interval enclosure :func:`pipeline.certify.intervals.enclose`
  gives ``J_mid - R <= J <= J_mid + R`` elementwise. Split ``R = R_exact + R_rest``, with
  ``R_exact`` the (at most :data:`MAX_EXACT_ENTRIES`) entries that weigh most in S's
  coordinates. Then for any invertible S, ``‖S J S⁻¹‖₂ <= max_v ‖S J_v S⁻¹‖₂ +
  ‖ |S| R_rest |S⁻¹| ‖₂``: the triangle inequality splits the two parts; the first is convex
  in the exact entries, so largest at a vertex ``J_v`` of their box (every sign pattern of
  ``J_mid ± R_exact``); the second holds because ``|S E S⁻¹| <= |S| |E| |S⁻¹|`` and the 2-norm
  is monotone on nonnegative matrices. Exact entries matter most in an ill-conditioned
  metric, where ``|S|`` and ``|S⁻¹|`` spread every entry's radius. The sub-box whose bound is
  bisected along its widest coordinate (relative to the box), until every sub-box's bound is
  within ``tol`` of the largest value seen at a point (the sub-boxes' centres) or the budget
  of sub-boxes is spent.
- **Floating point**: the enclosures are rounded outward (:mod:`pipeline.certify.intervals`).
  The two matrix norms are computed in floating point (a product and an SVD, backward stable
  with errors of order ``n ε cond(S)`` relative to ``‖ |S| (|J_mid| + R) |S⁻¹| ‖₂``); each
  bound adds ``1e-12 cond(S)`` times that norm, more than a thousand times those errors.

- **Pieces**: where J is only piecewise smooth (saturation, ``abs``, ``fmin``: their
  derivatives are comparisons), a sub-box on a switch is bounded piece by piece
  (:func:`pipeline.certify.intervals.enclose_pieces`), the largest piece's bound taken.
  Each piece's enclosure shrinks to its one-sided limit, so the bound converges to the
  supremum of ‖S J S⁻¹‖ over the points where f is differentiable, which for a continuous
  f is its Lipschitz constant (the supremum over a convex region of the norm of the
  derivative, which exists almost everywhere; on a switch Clarke's generalised Jacobian is
  the convex hull of the pieces' limits, and a norm is largest at an extreme point).

- **Second order** (``second_order``, for f built of smooth operations only): on a sub-box
  with centre c and half-widths r, the integral form of the mean value theorem along the
  segment from c gives ``J(z) = J(c) + Σ_k G_k^mid (z_k − c_k) + E``, where ``G_k = ∂J/∂z_k``
  is enclosed on the sub-box as ``G_k^mid ± G_k^rad`` and ``|E| <= Σ_k G_k^rad r_k``
  entrywise. The first two terms are affine in z, so their norm is largest at a vertex of
  the sub-box: the (at most :data:`SECOND_ORDER_VERTICES`) coordinates of largest
  ``‖S G_k^mid S⁻¹‖ r_k`` are enumerated at their ends, the others' ``|G_k^mid| r_k`` join E,
  as do J(c)'s own enclosure radius and the rounding of the vertex matrices. So
  ``‖S J S⁻¹‖₂ <= max_v ‖S J_v S⁻¹‖₂ + ‖ |S| E |S⁻¹| ‖₂``, whose excess over the supremum
  shrinks like the sub-box's width squared (the natural enclosure's like its width). It
  holds where J is continuously differentiable on the sub-box: f of smooth operations, and
  no domain hazard flagged in G's enclosure there (a sub-box with one keeps the first-order
  bound). The smaller of the two bounds is taken, and the sub-box is bisected along the
  coordinate of largest ``‖S G_k^mid S⁻¹‖ r_k`` (where the first-order bound splits along
  the widest).

The bound is a Lipschitz constant of f only where f is continuous and defined:
:mod:`pipeline.certify.continuity` proves that on the region the tube will carry (the box,
with the states the Jacobian ignores freed only where f stays continuous without them
bounded) and the certificate refuses, naming the expression, where it cannot.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from pipeline.certify.continuity import carried_region, findings
from pipeline.certify.intervals import enclose, enclose_pieces
from pipeline.systems.tape import SMOOTH_OPERATIONS, JacobianTapes, Tape

__all__ = ["Certificate", "CertificateError", "certify"]

#: at most this many vertices are enumerated; further affine coordinates are branched
MAX_VERTICES = 256
#: at most this many entries of a sub-box's interval Jacobian are taken at their ends
MAX_EXACT_ENTRIES = 6
#: and only as many as keep one batch near this many matrix entries in its vertex matrices
_VERTEX_MATRICES = 2**22
#: relative allowance for the floating-point matrix norms, times cond(S)
_NORM_ALLOWANCE = 1e-12
#: the second-order bound enumerates at most 2 ** this many vertices of a sub-box
SECOND_ORDER_VERTICES = 8
#: (sub-box, vertex) items whose vertex matrices are formed at once
_SECOND_ORDER_CHUNK = 32


class CertificateError(ValueError):
    """The box cannot be certified (an unbounded coordinate, a possible jump, no bound)."""


@dataclass(frozen=True)
class Certificate:
    """A certified bound on ``sup_{Z} ‖S ∂f/∂x S⁻¹‖₂`` and how it was obtained.

    Attributes
    ----------
    L : float
        The certified upper bound (the largest sub-box bound).
    sampled : float
        The largest value at a point: a lower bound on the supremum.
    boxes : int
        Sub-boxes evaluated.
    vertices : int
        Vertices enumerated per sub-box.
    seconds : float
    converged : bool
        Whether ``L - sampled <= tol`` (else the budget was spent first).
    tol : float
    branched, at_vertices : tuple[str, ...]
        The coordinates bisected and those enumerated at their ends.
    worst_states, worst_inputs : arrays (K, n), (K, p)
        Where the bound is largest: the (sub-box, vertex) pairs with the largest bounds, at
        the sub-boxes' centres (what a metric is fitted on).
    worst_members : array (K, k, k)
        For the same pairs, the matrix of each one's interval Jacobian where the bound peaks
        (a vertex in its most weighty entries): what a metric must contract for the
        certificate to come down, the cuts of :func:`pipeline.certify.synthesis`.
    worst_low, worst_high : arrays (K, n + p)
        The same pairs' sub-boxes in (x, u).
    region_low, region_high : arrays (n,)
        The state box the bound holds on as a Lipschitz bound: the given box, with the
        states the Jacobian ignores freed (±inf) where f is continuous without them bounded
        (:func:`pipeline.certify.continuity.carried_region`).
    """

    L: float
    sampled: float
    boxes: int
    vertices: int
    seconds: float
    converged: bool
    tol: float
    branched: tuple[str, ...]
    at_vertices: tuple[str, ...]
    worst_states: np.ndarray
    worst_inputs: np.ndarray
    region_low: np.ndarray
    region_high: np.ndarray
    worst_members: np.ndarray
    worst_low: np.ndarray
    worst_high: np.ndarray

    @property
    def gap(self) -> float:
        """``L - sampled``: how far the certificate may be above the supremum."""
        return self.L - self.sampled

    def summary(self) -> str:
        """One line: the bound, the sampled value, the work."""
        state = "converged" if self.converged else f"budget spent, gap {self.gap:.3g}"
        return (f"certified {self.L:.9g} (sampled {self.sampled:.9g}; {self.boxes} sub-boxes × "
                f"{self.vertices} vertices, {self.seconds:.1f} s, {state})")


#: Finite box ends beyond this are refused: widths and midpoints of the box must not overflow.
_LARGEST_END = 1e100


def _norms(matrices: np.ndarray) -> np.ndarray:
    """Spectral norms of a batch of matrices (..., k, k); ``inf`` where an entry is not finite.

    A product ``|S| R |S⁻¹|`` can overflow (a wide interval in a badly conditioned metric):
    its norm is then unbounded, which the certificate reports, never an SVD error.
    """
    matrices = np.asarray(matrices, dtype=float)
    finite = np.isfinite(matrices).all(axis=(-2, -1))
    if finite.all():
        return np.linalg.norm(matrices, ord=2, axis=(-2, -1))
    norms = np.full(finite.shape, np.inf)
    norms[finite] = np.linalg.norm(matrices[finite], ord=2, axis=(-2, -1))
    return norms


def _factor(S: np.ndarray | None, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    if S is None:
        return np.eye(n), np.eye(n), 1.0
    S = np.asarray(S, dtype=float)
    if S.shape != (n, n) or not np.isfinite(S).all():
        raise CertificateError(f"the metric factor S must be a finite {n} x {n} matrix (one "
                               f"row per bounded state), got shape {S.shape}"
                               + ("" if np.isfinite(S).all() else " with non-finite entries"))
    cond = float(np.linalg.cond(S))
    if not np.isfinite(cond) or cond > 1e12:
        raise CertificateError(f"the metric factor S is singular or nearly so (condition "
                               f"number {cond:.3g}, at most 1e12 allowed)")
    return S, np.linalg.inv(S), cond


def _check_box(low: np.ndarray, high: np.ndarray, n: int, p: int) -> None:
    """Refuse a box of the wrong size, with NaN ends or with an end above the other."""
    if low.shape != (n + p,) or high.shape != (n + p,):
        raise CertificateError(f"the box needs {n} state and {p} input bounds at each end, "
                               f"got {low.size} and {high.size}")
    if np.isnan(low).any() or np.isnan(high).any():
        raise CertificateError("the box has NaN bounds")
    huge = np.flatnonzero((np.abs(low) > _LARGEST_END) & np.isfinite(low)
                          | (np.abs(high) > _LARGEST_END) & np.isfinite(high))
    if huge.size:
        raise CertificateError(f"the box's finite ends must be at most {_LARGEST_END:.0e} in "
                               f"magnitude (write ±inf for an unbounded coordinate): "
                               f"coordinate {int(huge[0])} is [{low[huge[0]]:.6g}, "
                               f"{high[huge[0]]:.6g}]")
    reversed_ = np.flatnonzero(low > high)
    if reversed_.size:
        i = int(reversed_[0])
        where = f"state {i}" if i < n else f"input {i - n}"
        raise CertificateError(f"the box's low end is above its high end at {where} "
                               f"({low[i]:.6g} > {high[i]:.6g})")


class _Problem:
    """The coordinates' roles and the batched bound of a set of sub-boxes."""

    def __init__(self, tapes: JacobianTapes, low: np.ndarray, high: np.ndarray,
                 rows: np.ndarray, S: np.ndarray, S_inv: np.ndarray, cond: float,
                 curvature: Tape | None = None) -> None:
        self.tapes = tapes
        self.curvature = curvature
        self.rows = rows
        self.S, self.S_inv = S, S_inv
        self.abs_S, self.abs_S_inv = np.abs(S), np.abs(S_inv)
        self.allowance = _NORM_ALLOWANCE * max(cond, 1.0)
        kinds = tapes.dependence
        for i, kind in enumerate(kinds):
            if kind != "none" and not (np.isfinite(low[i]) and np.isfinite(high[i])):
                raise CertificateError(
                    f"{tapes.names[i]} is unbounded in the box, and ∂f/∂x depends on it: "
                    "bound it (the certificate needs every coordinate the Jacobian depends "
                    "on inside a finite box)")
        affine = [i for i, k in enumerate(kinds) if k == "affine" and low[i] < high[i]]
        general = [i for i, k in enumerate(kinds) if k == "general" and low[i] < high[i]]
        # past MAX_VERTICES, the widest affine coordinates are branched instead
        keep = int(np.log2(MAX_VERTICES))
        affine.sort(key=lambda i: high[i] - low[i])
        general += affine[keep:]
        self.affine, self.general = affine[:keep], sorted(general)
        # coordinates the Jacobian ignores (or fixed by the box): one value each
        finite_low, finite_high = np.isfinite(low), np.isfinite(high)
        self.base = np.where(finite_low & finite_high, (np.where(finite_low, low, 0.0)
                                                        + np.where(finite_high, high, 0.0)) / 2,
                             np.where(finite_low, low, np.where(finite_high, high, 0.0)))
        for i, kind in enumerate(kinds):
            if kind != "none":
                self.base[i] = low[i]
        corners = list(itertools.product(*[(low[i], high[i]) for i in self.affine]))
        self.vertices = np.array(corners, dtype=float).reshape(len(corners), len(self.affine))
        self.low, self.high = low, high

    def _inputs(self, box_lo: np.ndarray, box_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K·V, n + p) interval inputs: each sub-box at each vertex."""
        count, vertices = box_lo.shape[0], self.vertices.shape[0]
        lo = np.tile(self.base, (count * vertices, 1))
        hi = lo.copy()
        lo[:, self.general] = np.repeat(box_lo, vertices, axis=0)
        hi[:, self.general] = np.repeat(box_hi, vertices, axis=0)
        lo[:, self.affine] = np.tile(self.vertices, (count, 1))
        hi[:, self.affine] = lo[:, self.affine]
        return lo, hi

    def _matrices(self, flat: np.ndarray) -> np.ndarray:
        n = self.tapes.jacobian.shape_out[0]
        # column-major entries -> (…, n, n), then the principal block the bound is about
        matrices = flat.reshape(-1, n, n).transpose(0, 2, 1)
        return matrices[:, self.rows][:, :, self.rows]

    def bounds(self, box_lo: np.ndarray, box_hi: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Upper bound per sub-box and vertex (K, V), the largest value at the centres, and
        (with the second-order bound) the coordinate to bisect each sub-box along, as an
        index into the branched coordinates."""
        count, vertices = box_lo.shape[0], self.vertices.shape[0]
        lo, hi = self._inputs(box_lo, box_hi)
        upper, sampled = self._first_order(box_lo, box_hi, lo, hi)
        if self.curvature is None:
            return upper, sampled, None
        second, influence = self._second_order(lo, hi)
        upper = np.minimum(upper, second.reshape(count, vertices))
        if not self.general:  # nothing is bisected
            return upper, sampled, None
        axis = influence[:, self.general].reshape(count, vertices, -1).max(axis=1)
        # where no slope is known (a hazard), the widest coordinate, as the first order does
        width = np.maximum(self.high[self.general] - self.low[self.general],
                           np.finfo(float).tiny)
        widest = np.argmax((box_hi - box_lo) / width, axis=1)
        return upper, sampled, np.where(axis.max(axis=1) > 0, np.argmax(axis, axis=1), widest)

    def _second_order(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The second-order bound per item (module docstring), and each coordinate's
        first-order influence ``‖S G_k^mid S⁻¹‖₂ r_k`` per item."""
        assert self.curvature is not None
        coordinates = lo.shape[1]
        n = self.tapes.jacobian.shape_out[0]
        eps = np.finfo(float).eps
        centre = np.clip((lo + hi) / 2, lo, hi)
        reach = np.nextafter(np.maximum(hi - centre, centre - lo), np.inf)
        c_lo, c_hi, _ = enclose(self.tapes.jacobian, centre, centre)
        g_lo, g_hi, hazards = enclose(self.curvature, lo, hi)
        usable = np.ones(lo.shape[0], dtype=bool)
        for flagged in hazards.values():
            usable &= ~flagged
        with np.errstate(invalid="ignore", over="ignore"):
            c_lo, c_hi = self._matrices(c_lo), self._matrices(c_hi)
            j_c = (c_lo + c_hi) / 2
            j_rad = np.nextafter(np.maximum(c_hi - j_c, j_c - c_lo), np.inf)
            # (items, coordinates, n, n): G_k column-major in each column of the tape's output
            g_lo = g_lo.reshape(-1, coordinates, n, n).transpose(0, 1, 3, 2)
            g_hi = g_hi.reshape(-1, coordinates, n, n).transpose(0, 1, 3, 2)
            g_lo = g_lo[:, :, self.rows][:, :, :, self.rows]
            g_hi = g_hi[:, :, self.rows][:, :, :, self.rows]
            g_mid = (g_lo + g_hi) / 2
            g_rad = np.nextafter(np.maximum(g_hi - g_mid, g_mid - g_lo), np.inf)
            usable &= (np.isfinite(j_c).all(axis=(1, 2)) & np.isfinite(g_mid).all(axis=(1, 2, 3))
                       & np.isfinite(g_rad).all(axis=(1, 2, 3)))
        items = lo.shape[0]
        bound = np.full(items, np.inf)
        influence = np.zeros((items, coordinates))
        active = np.flatnonzero(usable)
        if active.size == 0:
            return bound, influence
        j_c, j_rad = j_c[active], j_rad[active]
        g_mid, g_rad, r = g_mid[active], g_rad[active], reach[active]
        influence[active] = _norms(self.S @ g_mid @ self.S_inv) * r
        top_count = min(SECOND_ORDER_VERTICES, coordinates)
        top = np.argsort(-influence[active], axis=1)[:, :top_count]
        taken = np.zeros((active.size, coordinates), dtype=bool)
        np.put_along_axis(taken, top, True, axis=1)
        # the remainder: J(c)'s radius, the slopes' radii, the slopes not enumerated
        scaled = np.abs(g_mid) * r[:, :, None, None]
        error = (j_rad + np.einsum("ikab,ik->iab", g_rad, r)
                 + np.einsum("ikab,ik->iab", scaled, ~taken))
        steps = np.take_along_axis(g_mid * r[:, :, None, None], top[:, :, None, None], axis=1)
        # forming J_v = J(c) + Σ ± steps rounds each entry by at most (top + 1) ε of the sum
        # of the magnitudes added; the remainder's own sum by (coordinates + 2) ε
        error = error + (top_count + 2) * eps * (np.abs(j_c) + np.abs(steps).sum(axis=1))
        error = np.nextafter(error * (1.0 + (coordinates + 3) * eps), np.inf)
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=top_count)))
        peak = np.empty(active.size)
        for start in range(0, active.size, _SECOND_ORDER_CHUNK):
            part = slice(start, start + _SECOND_ORDER_CHUNK)
            matrices = j_c[part, None] + np.einsum("vm,imab->ivab", signs, steps[part])
            peak[start:start + matrices.shape[0]] = _norms(
                self.S @ matrices @ self.S_inv).max(axis=1)
        rest = _norms(self.abs_S @ error @ self.abs_S_inv)
        scale = _norms(self.abs_S @ (np.abs(j_c) + np.abs(steps).sum(axis=1) + error)
                       @ self.abs_S_inv)
        bound[active] = peak + rest + self.allowance * scale
        bound = np.where(np.isfinite(bound), bound, np.inf)
        return bound, influence

    def _first_order(self, box_lo: np.ndarray, box_hi: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The interval-enclosure bound per sub-box and vertex, and the centres' values."""
        count, vertices = box_lo.shape[0], self.vertices.shape[0]
        j_lo, j_hi, owner = enclose_pieces(self.tapes.jacobian, lo, hi)
        j_lo, j_hi = self._matrices(j_lo), self._matrices(j_hi)
        with np.errstate(invalid="ignore", over="ignore"):
            mid = (j_lo + j_hi) / 2
            radius = np.nextafter(np.maximum(j_hi - mid, mid - j_lo), np.inf)
        # an enclosure with an infinite end bounds nothing: that sub-box's bound is +inf
        finite = np.isfinite(mid).all(axis=(-2, -1)) & np.isfinite(radius).all(axis=(-2, -1))
        mid[~finite], radius[~finite] = 0.0, 0.0
        scale = _norms(self.abs_S @ (np.abs(mid) + radius) @ self.abs_S_inv)
        piece_upper = self._interval_norm(mid, radius)[0] + self.allowance * scale
        piece_upper = np.where(finite & np.isfinite(piece_upper), piece_upper, np.inf)
        # the largest piece per (sub-box, vertex); one with no piece left (cannot happen:
        # the pieces cover the box) would bound nothing, so +inf
        upper = np.full(count * vertices, -np.inf)
        np.maximum.at(upper, owner, piece_upper)
        upper = np.where(upper == -np.inf, np.inf, upper).reshape(count, vertices)
        # the value at the sub-box's centre (a point of the box): a lower bound
        c_lo, c_hi = self._inputs((box_lo + box_hi) / 2, (box_lo + box_hi) / 2)
        p_lo, p_hi, _ = enclose(self.tapes.jacobian, c_lo, c_hi)
        with np.errstate(invalid="ignore", over="ignore"):
            point = self._matrices((p_lo + p_hi) / 2)
        defined = np.isfinite(point).all(axis=(-2, -1))
        point[~defined] = 0.0
        sampled = np.where(defined, _norms(self.S @ point @ self.S_inv),
                           -np.inf).reshape(count, vertices)
        return upper, sampled.max(axis=1)

    def _interval_norm(self, mid: np.ndarray, radius: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """An upper bound on ``max ‖S J S⁻¹‖₂`` over each interval matrix ``|J - mid| <= radius``,
        and a member of each where the exact part is largest.

        The entries whose radius weighs most in S's coordinates (``r_ij ‖S e_i‖ ‖e_jᵀ S⁻¹‖``)
        are taken at their ends, exactly: the norm is convex in them, so over their box it is
        largest at one of its vertices. The rest enter through the norm-bound term
        ``‖ |S| R_rest |S⁻¹| ‖₂`` (the triangle inequality splits the two). The smaller of
        this and the plain norm bound is returned, with the vertex (the others at ``mid``)
        where the first part peaks: the matrix a metric fit must contract next.
        """
        count, k = mid.shape[0], mid.shape[-1]
        centre = self.S @ mid @ self.S_inv
        norm_bound = _norms(centre) + _norms(self.abs_S @ radius @ self.abs_S_inv)
        # as many exact entries as keep the batch's vertex matrices near _VERTEX_MATRICES
        exact = int(min(MAX_EXACT_ENTRIES, k * k,
                        np.floor(np.log2(max(_VERTEX_MATRICES / max(count * k * k, 1), 1.0)))))
        if exact == 0:
            return norm_bound, mid
        weight = (radius * np.linalg.norm(self.S, axis=0)[:, None]
                  * np.linalg.norm(self.S_inv, axis=1)[None, :]).reshape(count, k * k)
        top = np.argpartition(-weight, exact - 1, axis=1)[:, :exact]
        rows, cols = np.divmod(top, k)
        top_radius = np.take_along_axis(radius.reshape(count, k * k), top, axis=1)
        # S (r e_i e_jᵀ) S⁻¹ = r (S e_i)(e_jᵀ S⁻¹): one rank-one matrix per exact entry
        steps = (top_radius[:, :, None, None] * self.S.T[rows][:, :, :, None]
                 * self.S_inv[cols][:, :, None, :])
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=exact)))
        vertex_norms = _norms(centre[:, None] + np.einsum("vm,cmab->cvab", signs, steps))
        rest = radius.reshape(count, k * k).copy()
        np.put_along_axis(rest, top, 0.0, axis=1)
        rest_term = _norms(self.abs_S @ rest.reshape(count, k, k) @ self.abs_S_inv)
        peak = signs[vertex_norms.argmax(axis=1)]
        member = mid.reshape(count, k * k).copy()
        np.put_along_axis(member, top, np.take_along_axis(member, top, axis=1)
                          + peak * top_radius, axis=1)
        # both are bounds; splitting R can cost more than the vertices gain (rarely)
        return (np.minimum(vertex_norms.max(axis=1) + rest_term, norm_bound),
                member.reshape(count, k, k))

    def members(self, box_lo: np.ndarray, box_hi: np.ndarray, vertex: np.ndarray
                ) -> np.ndarray:
        """For each sub-box at its vertex index, the member of its enclosure (its largest
        piece's) where the bound's exact part peaks: (K, k, k)."""
        count = box_lo.shape[0]
        lo = np.tile(self.base, (count, 1))
        lo[:, self.general] = box_lo
        lo[:, self.affine] = self.vertices[vertex]
        hi = lo.copy()
        hi[:, self.general] = box_hi
        j_lo, j_hi, owner = enclose_pieces(self.tapes.jacobian, lo, hi)
        j_lo, j_hi = self._matrices(j_lo), self._matrices(j_hi)
        with np.errstate(invalid="ignore", over="ignore"):
            mid = (j_lo + j_hi) / 2
            radius = np.maximum(j_hi - mid, mid - j_lo)
        finite = np.isfinite(mid).all(axis=(-2, -1)) & np.isfinite(radius).all(axis=(-2, -1))
        mid[~finite], radius[~finite] = 0.0, 0.0
        upper, member = self._interval_norm(mid, radius)
        upper = np.where(finite, upper, -np.inf)
        best = np.full(count, -np.inf)
        np.maximum.at(best, owner, upper)
        chosen = np.zeros(count, dtype=int)
        for piece in np.flatnonzero(upper == best[owner]):  # the largest piece per sub-box
            chosen[owner[piece]] = piece
        return member[chosen]

    def describe_unbounded(self, box_lo: np.ndarray, box_hi: np.ndarray, boxes: int) -> str:
        """Which entry of ∂f/∂x has no finite enclosure on a sub-box, and the sub-box."""
        lo, hi = self._inputs(box_lo[None, :], box_hi[None, :])
        j_lo, j_hi, _ = enclose_pieces(self.tapes.jacobian, lo, hi)
        broken = ~(np.isfinite(self._matrices(j_lo)) & np.isfinite(self._matrices(j_hi)))
        names = self.tapes.names
        entries = sorted({(int(i), int(j)) for _, i, j in zip(*np.nonzero(broken), strict=True)})
        states = [names[int(row)] for row in self.rows]
        described = ", ".join(f"∂{states[i]}⁺/∂{states[j]}" for i, j in entries[:4])
        where = ", ".join(f"{names[c]} in [{box_lo[k]:.6g}, {box_hi[k]:.6g}]"
                          for k, c in enumerate(self.general))
        if not entries:  # every entry finite: the product with S and S⁻¹ overflowed
            return (f"the bound overflows on part of the box after {boxes} sub-boxes: ∂f/∂x "
                    f"reaches {np.max(np.abs([j_lo, j_hi])):.3g} on the sub-box "
                    f"{where or 'the whole box'}, too large for floats in the metric's "
                    f"coordinates: shrink the box there")
        return (f"∂f/∂x has no finite enclosure on part of the box after {boxes} sub-boxes: "
                f"{described} on the sub-box {where or 'the whole box'} (a "
                "division by an interval holding 0, a pole or a domain error there, e.g. "
                "atan2 or a polar angle at the goal): shrink the box away from it")

    def point(self, centre: np.ndarray, vertex: np.ndarray) -> np.ndarray:
        z = self.base.copy()
        z[self.general] = centre
        z[self.affine] = vertex
        return z


def certify(
    tapes: JacobianTapes,
    low: ArrayLike,
    high: ArrayLike,
    u_low: ArrayLike,
    u_high: ArrayLike,
    *,
    factor: np.ndarray | None = None,
    rows: Sequence[int] | None = None,
    tol: float = 1e-4,
    budget: int = 20_000,
    batch: int = 256,
    worst: int = 200,
    curvature: Tape | None = None,
) -> Certificate:
    """Certify ``sup ‖S ∂f/∂x S⁻¹‖₂`` over the state box ``[low, high]`` and ``[u_low, u_high]``.

    Parameters
    ----------
    tapes : JacobianTapes
        The system's ``f`` and ``∂f/∂x`` (a declared system's ``jacobian_tapes()``).
    low, high : sequences of n floats
        The state box; ``±inf`` where unbounded (allowed only where ∂f/∂x does not depend on
        the coordinate).
    u_low, u_high : sequences of p floats
        The input box U.
    factor : (k, k) array, optional
        S (``M^½`` for a metric M); the identity when omitted.
    rows : sequence of int, optional
        The states whose principal block of ∂f/∂x is bounded (all when omitted).
    tol : float
        Stop when every sub-box's bound is within ``tol`` of the largest sampled value.
    budget : int
        At most this many sub-boxes are evaluated.
    batch : int
        Sub-boxes bisected per round (one vectorised evaluation).
    worst : int
        How many of the worst (sub-box, vertex) pairs :attr:`Certificate.worst_states`
        holds.
    curvature : Tape, optional
        ``∂ vec(∂f/∂x) / ∂(x, u)``, for the second-order bound (module docstring); only for
        an f built of :data:`pipeline.systems.tape.SMOOTH_OPERATIONS`.

    Returns
    -------
    Certificate

    Raises
    ------
    CertificateError
        A coordinate the Jacobian depends on is unbounded; f may jump or be undefined on
        the region (naming the expression); or the Jacobian has no finite enclosure on the
        box.
    """
    start = time.perf_counter()
    n = tapes.jacobian.shape_out[0]
    box_low = np.concatenate([np.asarray(low, dtype=float), np.asarray(u_low, dtype=float)])
    box_high = np.concatenate([np.asarray(high, dtype=float), np.asarray(u_high, dtype=float)])
    _check_box(box_low, box_high, n, tapes.jacobian.n_in - n)
    row_index = np.arange(n) if rows is None else np.asarray(rows, dtype=int)
    if row_index.size == 0 or row_index.min() < 0 or row_index.max() >= n:
        raise CertificateError(f"rows must be state indices in [0, {n - 1}], got "
                               f"{row_index.tolist()}")
    S, S_inv, cond = _factor(factor, row_index.size)
    # f continuous and defined on the region the tube carries, first: else nothing to bound
    region_low, region_high = carried_region(tapes, box_low, box_high, n)
    broken = findings(tapes.successor, region_low, region_high)
    if broken:
        raise CertificateError(
            "f may jump or be undefined there, so no bound on its Jacobian bounds its "
            "Lipschitz constant: " + "; ".join(f.describe(tapes) for f in broken)
            + " (keep the box off the switch, e.g. an angle off ±π; write saturation as "
            "clip, fmin or fmax rather than a condition)")
    if curvature is not None:
        rough = sorted({i.op for i in tapes.successor.instructions} - SMOOTH_OPERATIONS)
        if rough:
            raise CertificateError(
                f"the second-order bound needs f built of smooth operations; it uses "
                f"{', '.join(rough)}, whose derivatives jump")
    problem = _Problem(tapes, box_low, box_high, row_index, S, S_inv, cond, curvature)
    general = problem.general
    width = np.maximum(box_high[general] - box_low[general], np.finfo(float).tiny)
    leaves_lo, leaves_hi = box_low[general][None, :], box_high[general][None, :]
    pairs, sampled, hints = problem.bounds(leaves_lo, leaves_hi)
    upper = pairs.max(axis=1)
    boxes = 1
    best = float(sampled.max())
    while general:
        open_ = np.flatnonzero(upper > best + tol)
        if open_.size == 0 or boxes + 2 > budget:
            break
        take = min(batch, open_.size, (budget - boxes) // 2)
        chosen = open_[np.argsort(upper[open_])[::-1][:take]]
        lo, hi = leaves_lo[chosen], leaves_hi[chosen]
        axis = (np.argmax((hi - lo) / width, axis=1) if hints is None else hints[chosen])
        middle = (lo[np.arange(take), axis] + hi[np.arange(take), axis]) / 2
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[np.arange(take), axis] = middle
        right_lo[np.arange(take), axis] = middle
        child_lo, child_hi = np.concatenate([lo, right_lo]), np.concatenate([left_hi, hi])
        child_pairs, child_sampled, child_hints = problem.bounds(child_lo, child_hi)
        boxes += child_lo.shape[0]
        keep = np.ones(leaves_lo.shape[0], dtype=bool)
        keep[chosen] = False
        leaves_lo = np.concatenate([leaves_lo[keep], child_lo])
        leaves_hi = np.concatenate([leaves_hi[keep], child_hi])
        pairs = np.concatenate([pairs[keep], child_pairs])
        if hints is not None and child_hints is not None:
            hints = np.concatenate([hints[keep], child_hints])
        upper = pairs.max(axis=1)
        best = max(best, float(child_sampled.max()))
    bound = float(upper.max())
    if not np.isfinite(bound):
        unbounded = int(np.flatnonzero(~np.isfinite(upper))[0])
        raise CertificateError(problem.describe_unbounded(
            leaves_lo[unbounded], leaves_hi[unbounded], boxes))
    if bound < best:
        # an enclosure below a value at one of its points: an interval extension is wrong
        raise CertificateError(f"internal error: a sub-box's bound {bound!r} lies below the "
                               f"value {best!r} at one of its points")
    # the (sub-box, vertex) pairs with the largest bounds, at the sub-boxes' centres
    order = np.argsort(pairs, axis=None)[::-1][:worst]
    leaf, vertex = np.unravel_index(order, pairs.shape)
    centres = (leaves_lo[leaf] + leaves_hi[leaf]) / 2
    points = np.array([problem.point(c, problem.vertices[v])
                       for c, v in zip(centres, vertex, strict=True)])
    p = box_low.size - n
    members = problem.members(leaves_lo[leaf], leaves_hi[leaf], vertex)
    worst_low, worst_high = (np.array([problem.point(c, problem.vertices[v]) for c, v in
                                       zip(side[leaf], vertex, strict=True)])
                             for side in (leaves_lo, leaves_hi))
    return Certificate(
        L=bound, sampled=best, boxes=boxes, vertices=problem.vertices.shape[0],
        seconds=time.perf_counter() - start, converged=bound - best <= tol, tol=tol,
        branched=tuple(tapes.names[i] for i in general),
        at_vertices=tuple(tapes.names[i] for i in problem.affine),
        worst_states=points[:, :n].reshape(-1, n), worst_inputs=points[:, n:].reshape(-1, p),
        region_low=region_low[:n], region_high=region_high[:n], worst_members=members,
        worst_low=worst_low, worst_high=worst_high)
