"""How far the tube reaches in the plane: the erosion of the safe set at each time.

A tube ``{e : ‖e‖_W <= r_t}`` with ``‖e‖_W = sqrt(eᵀ W e)`` (W = I: the Euclidean ball of the
scalar bounds; W = M: the ellipsoid of a contraction metric, :mod:`pipeline.metric`) reaches
the position coordinates through its shadow, the ellipse ``r_t E`` with
``E = {d : dᵀ P⁻¹ d <= 1}``, ``P = (W⁻¹)_pp``. Keeping the nominal position outside every
obstacle ``S ⊕ r_t E`` keeps the true position outside S whenever the error is in the tube.

Both operations the MPC needs are exact for every convex obstacle:

- the supporting half-space with normal n: ``n·p >= h_S(n) + r_t h_E(n)``, since support
  functions add under the Minkowski sum (``h_E(n) = sqrt(nᵀ P n)``);
- the signed distance of p to ``S ⊕ r_t E``. For a disc (the paper's obstacles) it is the
  distance to the ellipse ``c + r_t E`` minus the disc's radius; for other shapes it is
  ``max_{‖n‖=1} n·p - h_S(n) - r_t h_E(n)``, maximised over the angle (a coarse grid, then
  golden-section refinement). Any n gives a lower bound on that maximum, so an imperfect
  search can only under-report clearance: the check stays on the safe side.

With W = I everything reduces to the Euclidean inflation of :mod:`pipeline.geometry`, and
this module calls it directly (the same numbers as before ellipsoidal tubes existed).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.geometry import (
    Circle,
    Ellipse,
    Obstacle,
    halfspaces,
    min_clearance,
    stack_halfspaces,
)

__all__ = ["Erosion", "as_erosion", "erosion_of"]

_GRID = 256          # angles of the coarse search over normals (non-disc obstacles)
_GOLDEN_STEPS = 40   # golden-section steps refining it: bracket shrinks by 0.618^40 ~ 4e-9
_SHADOW_SAMPLES = 128  # start grid of the nearest-point search on the unit shadow
_CANDIDATES = 4      # grid maxima refined (several faces compete for points inside)
_INVERSE_PHI = (np.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True, eq=False)  # arrays inside: compare by identity
class Erosion:
    """A tube's radii, the norm they are measured in, and its shadow on the positions.

    Parameters
    ----------
    radii : (T + 1,) array
        ``r_0..r_T`` in the norm ``‖e‖_W``.
    weight : (n, n) array or None
        W, symmetric positive definite; None for the Euclidean norm.
    position : tuple of two ints
        Indices of the planar position in the state.
    coordinates : tuple of int or None
        The state coordinates whose error the radii bound (None: all of them).
    margin : float
        Added to every radius where obstacles are inflated (a body at a fixed distance
        from the tracked point); Euclidean tubes only.
    region : (low, high) arrays or None
        The state box where the tube's L holds (±inf: unbounded), None: everywhere.
    row_depths : callable or None
        ``rows (R, n) -> (T + 1, R)``: the depths of the path constraints' rows when the
        bound guarantees them, all together, more tightly than the radii's support
        (:attr:`pipeline.tubes.Tube.row_depths`); None: ``r_t · row_support``.
    """

    radii: np.ndarray
    weight: np.ndarray | None = None
    position: tuple[int, int] = (0, 1)
    coordinates: tuple[int, ...] | None = None
    margin: float = 0.0
    region: tuple[np.ndarray, np.ndarray] | None = None
    row_depths: Callable[[np.ndarray], np.ndarray] | None = None
    #: P = (W⁻¹)_pp, the shape of the unit shadow (I for the Euclidean norm).
    shadow: np.ndarray = field(init=False, repr=False)
    #: The unit shadow E as an ellipse at the origin (None for the Euclidean norm).
    _unit_shadow: Ellipse | None = field(init=False, repr=False)

    def __post_init__(self) -> None:
        radii = np.asarray(self.radii, dtype=float)
        object.__setattr__(self, "radii", radii)
        if self.margin and self.weight is not None:
            raise ValueError("a margin is only defined for a Euclidean tube")
        if self.coordinates is not None and not set(self.position) <= set(self.coordinates):
            raise ValueError(f"the tube bounds coordinates {self.coordinates}, not the "
                             f"position {self.position}")
        if self.weight is None:
            object.__setattr__(self, "shadow", np.eye(2))
            object.__setattr__(self, "_unit_shadow", None)
            return
        weight = np.asarray(self.weight, dtype=float)
        object.__setattr__(self, "weight", weight)
        idx = list(self.position)
        shadow = np.linalg.inv(weight)[np.ix_(idx, idx)]
        shadow = 0.5 * (shadow + shadow.T)
        values, vectors = np.linalg.eigh(shadow)
        object.__setattr__(self, "shadow", shadow)
        # the shadow is a moderate ellipse: a coarser start grid than an obstacle's will do
        # (Newton then converges; the brute-force tests hold it to 2e-5)
        object.__setattr__(self, "_unit_shadow", Ellipse(
            [0.0, 0.0], np.sqrt(values), float(np.arctan2(vectors[1, 0], vectors[0, 0])),
            samples=_SHADOW_SAMPLES))

    # --- norms ---------------------------------------------------------------------------

    def error_norm(self, errors: np.ndarray) -> np.ndarray:
        """``‖e‖_W`` of state errors (..., n) (their tracked coordinates), what the radii bound."""
        e = np.asarray(errors, dtype=float)
        if self.coordinates is not None:
            e = e[..., list(self.coordinates)]
        if self.weight is None:
            return np.linalg.norm(e, axis=-1)
        return np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", e, self.weight, e), 0.0))

    def position_norm(self, errors: np.ndarray) -> np.ndarray:
        """The shadow's gauge ``sqrt(dᵀ P⁻¹ d)`` of position errors (..., 2).

        ``‖e‖_W <= r`` implies ``position_norm(e_p) <= r``: the position part of a covered
        error lies in the shadow.
        """
        d = np.asarray(errors, dtype=float)
        if self.weight is None:
            return np.linalg.norm(d, axis=-1)
        gauge = np.linalg.inv(self.shadow)
        return np.sqrt(np.maximum(np.einsum("...i,ij,...j->...", d, gauge, d), 0.0))

    @property
    def reach(self) -> np.ndarray:
        """Radius of the smallest disc around the shadow at each time, ``r_t sqrt(λ_max(P))``
        (plus the margin)."""
        return self.radii * float(np.sqrt(np.linalg.eigvalsh(self.shadow).max())) + self.margin

    def row_support(self, rows: np.ndarray) -> np.ndarray:
        """``max a·e`` over the unit tube for each row a of ``rows`` (R, n).

        A constraint ``a·X <= b`` holds for every actual state in the tube of radius r when
        the nominal keeps ``a·x <= b - r · row_support(a)``.

        Raises
        ------
        ValueError
            If a row weighs a coordinate the tube does not bound.
        """
        rows = np.atleast_2d(np.asarray(rows, dtype=float))
        if self.coordinates is not None:
            untracked = np.setdiff1d(np.arange(rows.shape[1]), self.coordinates)
            if np.any(rows[:, untracked] != 0):
                raise ValueError(f"a constraint weighs state coordinates {untracked.tolist()}, "
                                 "which the tube does not bound")
            rows = rows[:, list(self.coordinates)]
        if self.weight is None:
            return np.linalg.norm(rows, axis=1)
        inverse = np.linalg.inv(self.weight)
        return np.sqrt(np.einsum("ri,ij,rj->r", rows, inverse, rows))

    @property
    def max_reach(self) -> float:
        """The deepest erosion in any direction at any time (terminal-set checks use it)."""
        return float(np.max(self.reach))

    def support(self, directions: np.ndarray) -> np.ndarray:
        """``h_E(n) = sqrt(nᵀ P n)`` of the unit shadow for directions (..., 2)."""
        d = np.asarray(directions, dtype=float)
        return np.sqrt(np.einsum("...i,ij,...j->...", d, self.shadow, d))

    def region_rows(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The region's finite faces as rows ``G x <= g`` (``±e_i``), or None without one."""
        if self.region is None:
            return None
        low, high = (np.asarray(side, dtype=float) for side in self.region)
        n = low.size
        rows, bounds = [], []
        for i in range(n):
            if np.isfinite(high[i]):
                rows.append(np.eye(n)[i])
                bounds.append(high[i])
            if np.isfinite(low[i]):
                rows.append(-np.eye(n)[i])
                bounds.append(-low[i])
        return np.array(rows).reshape(-1, n), np.array(bounds)

    def region_excess(self, states: np.ndarray) -> np.ndarray:
        """How far each state (..., n) lies outside the region (<= 0: inside); NaN without one."""
        states = np.asarray(states, dtype=float)
        if self.region is None:
            return np.full(states.shape[:-1], np.nan)
        low, high = self.region
        with np.errstate(invalid="ignore"):
            return np.max(np.maximum(states - high, low - states), axis=-1)

    def tighten(self, rows: np.ndarray, bounds: np.ndarray) -> np.ndarray:
        """``bounds - r_t · row_support(rows)`` at every t, (T + 1, R): what the nominal must
        keep so that ``rows · X <= bounds`` holds for the actual state in the tube.

        With :attr:`row_depths` the rows are guaranteed all together by their own depths
        (every row of the path constraints must be passed in one call: their count is what
        the probability is split over)."""
        if self.row_depths is not None:
            depths = np.asarray(self.row_depths(np.atleast_2d(rows)), dtype=float)
            return np.asarray(bounds, dtype=float)[None, :] - depths
        support = self.row_support(rows)
        return np.asarray(bounds, dtype=float)[None, :] - self.radii[:, None] * support[None, :]

    # --- the two operations of the MPC -------------------------------------------------------

    def halfspaces(self, obstacles: Sequence[Obstacle], points: np.ndarray,
                   times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Supporting half-spaces of every eroded obstacle at every reference point.

        Parameters
        ----------
        obstacles : sequence of Obstacle
        points : (K, 2) array
            Reference positions (the previous SCP iterate of the nominal prediction).
        times : (K,) int array
            The time of each point (its shadow is ``r_t E``).

        Returns
        -------
        normals : (K, J, 2) array
        offsets : (K, J) array
            ``normals[k, j]·p >= offsets[k, j]`` keeps p outside obstacle j ⊕ ``r_t E``.
        """
        radii = self.radii[np.asarray(times)] + self.margin
        if self._unit_shadow is None:
            return halfspaces(obstacles, points, radii)
        points = np.atleast_2d(points)
        return stack_halfspaces([self._nearest(o, points, radii)[1:] for o in obstacles])

    def clearance(self, obstacles: Sequence[Obstacle], points: np.ndarray,
                  times: np.ndarray) -> np.ndarray:
        """Smallest signed distance of each point to the eroded obstacles (negative: inside).

        Parameters are those of :meth:`halfspaces`; returns (K,), ``inf`` without obstacles.
        """
        points = np.atleast_2d(points)
        if not obstacles:
            return np.full(points.shape[0], np.inf)
        radii = self.radii[np.asarray(times)] + self.margin
        if self._unit_shadow is None:
            return min_clearance(obstacles, points, radii)
        return np.min([self._nearest(o, points, radii)[0] for o in obstacles], axis=0)

    def inflated_boundary(self, obstacle: Obstacle, radius: float, num: int = 128) -> np.ndarray:
        """Closed polyline of ``S ⊕ radius·E`` (support points add; the margin added to a
        Euclidean radius), (num + 1, 2), for plots."""
        if self._unit_shadow is None:
            return obstacle.boundary(radius + self.margin, num)
        return obstacle.support(_circle(num)) + radius * self.unit_shadow_outline(num)

    def unit_shadow_outline(self, num: int = 96) -> np.ndarray:
        """Closed polyline of the unit shadow E (the unit circle when Euclidean), (num + 1, 2)."""
        directions = _circle(num)
        if self._unit_shadow is None:
            return directions
        return self._unit_shadow.support(directions)

    # --- exact geometry of S ⊕ r E -----------------------------------------------------------

    def _nearest(self, obstacle: Obstacle, points: np.ndarray,
                 radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(signed distance, outward normal, half-space offset) of points to ``S ⊕ r E``."""
        if isinstance(obstacle, Circle):
            return self._nearest_disc(obstacle, points, radii)
        return self._nearest_by_support(obstacle, points, radii)

    def _nearest_disc(self, disc: Circle, points: np.ndarray,
                      radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Disc ⊕ r E = (c + r E) ⊕ B(R): distance to the ellipse c + r E, minus R.

        Scaling by r maps c + r E onto E, so one unit ellipse serves every time.
        """
        shadow = self._unit_shadow
        assert shadow is not None  # set for an ellipse-metric erosion
        r = np.broadcast_to(np.asarray(radii, dtype=float), points.shape[:1])
        scale = np.where(r > 0, r, 1.0)[:, None]
        local = (points - disc.center) / scale
        q, normal = shadow.nearest_boundary(local)
        inside = np.sum((local @ shadow.rotation / shadow.axes) ** 2, axis=-1) < 1.0
        distance = scale[:, 0] * np.linalg.norm(local - q, axis=-1)
        signed = np.where(inside, -distance, distance) - disc.radius
        offset = np.einsum("ki,ki->k", normal, disc.center + scale * q) + disc.radius
        # r = 0 (only at t = 0, where the error is zero surely): the disc itself
        bare = r <= 0
        if np.any(bare):
            plain_normal, plain_offset = disc.tangent_halfspace(points[bare])
            signed = np.where(bare, disc.signed_distance(points), signed)
            normal[bare], offset[bare] = plain_normal, plain_offset
        return signed, normal, offset

    def _nearest_by_support(self, obstacle: Obstacle, points: np.ndarray,
                            radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``max_θ g(θ)``, ``g = n(θ)·p - h_S(n) - r h_E(n)``: grid, then golden section."""
        r = np.broadcast_to(np.asarray(radii, dtype=float), points.shape[:1])

        def gap(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            n = np.stack([np.cos(theta), np.sin(theta)], axis=-1)            # (K, G, 2)
            flat = n.reshape(-1, 2)
            h_s = np.einsum("ki,ki->k", flat, obstacle.support(flat)).reshape(theta.shape)
            offset = h_s + r[:, None] * self.support(n)
            return np.einsum("kgi,ki->kg", n, points) - offset, n, offset

        grid = np.linspace(-np.pi, np.pi, _GRID, endpoint=False)
        values, _, _ = gap(np.broadcast_to(grid, (points.shape[0], _GRID)))
        # inside S ⊕ r E every face gives a local maximum (its depth); refine the best few
        local = (values >= np.roll(values, 1, axis=1)) & (values >= np.roll(values, -1, axis=1))
        ranked = np.argsort(np.where(local, values, -np.inf), axis=1)[:, -_CANDIDATES:]
        best = grid[ranked]                                                 # (K, C)
        low, high = best - 2 * np.pi / _GRID, best + 2 * np.pi / _GRID
        for _ in range(_GOLDEN_STEPS):  # maximise within each bracket around a grid maximum
            a = high - _INVERSE_PHI * (high - low)
            b = low + _INVERSE_PHI * (high - low)
            left = gap(a)[0] > gap(b)[0]
            high = np.where(left, b, high)
            low = np.where(left, low, a)
        # the grid points themselves stay candidates: the result is never below the grid's
        values, normals, offsets = gap(np.concatenate([best, 0.5 * (low + high)], axis=1))
        pick = np.argmax(values, axis=1)
        rows = np.arange(points.shape[0])
        return values[rows, pick], normals[rows, pick], offsets[rows, pick]


def _circle(num: int) -> np.ndarray:
    """``num + 1`` unit directions around the circle, closed (first = last)."""
    angles = np.linspace(0.0, 2.0 * np.pi, num + 1)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def erosion_of(tube) -> Erosion:
    """A :class:`~pipeline.tubes.Tube`'s erosion: its radii in its norm (Euclidean or M's)."""
    return Erosion(tube.radii, tube.weight, coordinates=tube.coordinates, margin=tube.margin,
                   region=tube.region, row_depths=tube.row_depths)


def as_erosion(value: Erosion | np.ndarray) -> Erosion:
    """``value`` itself, or an array of radii as Euclidean balls."""
    return value if isinstance(value, Erosion) else Erosion(np.asarray(value, dtype=float))
