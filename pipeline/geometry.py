"""Convex planar obstacles: signed distance, nearest point, inflation, tangent half-spaces.

Every obstacle ``S`` is convex, so for a point ``p`` with nearest point ``q`` on the boundary
and outward normal ``n`` there, ``S ⊂ {s : n·(s - q) <= 0}``. Hence the half-space
``{p : n·p >= n·q + r}`` lies entirely outside the inflated obstacle ``S ⊕ B(r)`` (every point
of it is at distance >= r from S) and touches it at ``q + r n``: the exact supporting
half-space used by the convex restriction of the MPC (THEORY section 7).

Obstacles are plain config data::

    {kind: circle, center: [1.0, 2.0], radius: 0.5}
    {kind: ellipse, center: [0.0, 1.0], axes: [0.8, 0.3], angle: 0.3}
    {kind: polygon, vertices: [[0, 0], [1, 0], [0, 1]]}
    {kind: polygon, A: [[1, 0], [-1, 0], [0, 1], [0, -1]], b: [1, 1, 1, 1]}
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import Any

import numba
import numpy as np

from pipeline.errors import ParameterError, check_range, check_vector

__all__ = ["Circle", "Ellipse", "Obstacle", "Polygon", "from_config", "halfspaces",
           "min_clearance", "stack_halfspaces"]


def _points(points: np.ndarray) -> np.ndarray:
    return np.atleast_2d(np.asarray(points, dtype=float))


def _unit(vectors: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.where(norms > 1e-12, vectors / np.maximum(norms, 1e-300), fallback)


class Obstacle(ABC):
    """A closed convex set in the plane (an unsafe region)."""

    kind: str

    @abstractmethod
    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance to the set for points outside, minus the depth for points inside; (N,)."""

    @abstractmethod
    def nearest_boundary(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest boundary point ``q`` and the outward unit normal there, both (N, 2)."""

    @abstractmethod
    def support(self, directions: np.ndarray) -> np.ndarray:
        """Support points ``argmax_{s in S} u·s`` for unit directions u, (N, 2)."""

    @abstractmethod
    def to_config(self) -> dict[str, Any]:
        """The plain-data form this obstacle was (or could be) given in."""

    def clearance(self, points: np.ndarray, r: float | np.ndarray = 0.0) -> np.ndarray:
        """Signed distance to the obstacle inflated by ``r`` (negative: inside), (N,)."""
        return self.signed_distance(points) - np.asarray(r, dtype=float)

    def tangent_halfspace(self, points: np.ndarray,
                          r: float | np.ndarray = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Supporting half-spaces ``{p : normal·p >= offset}`` of ``S ⊕ B(r)``.

        Taken at the nearest boundary point of each reference point; each half-space lies
        outside the inflated obstacle (exactly, for every shape).

        Returns
        -------
        normals : (N, 2) array
        offsets : (N,) array
        """
        q, normal = self.nearest_boundary(points)
        return normal, np.einsum("ij,ij->i", normal, q) + np.asarray(r, dtype=float)

    def boundary(self, r: float = 0.0, num: int = 128) -> np.ndarray:
        """Closed polyline of the boundary of ``S ⊕ B(r)``, shape (num + 1, 2), for plots."""
        angles = np.linspace(0.0, 2.0 * np.pi, num + 1)
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        return self.support(directions) + r * directions


class Circle(Obstacle):
    """Disc ``{p : ‖p - center‖ <= radius}``."""

    kind = "circle"

    def __init__(self, center: Sequence[float], radius: float, *, field: str = "obstacle"):
        self.center = check_vector(f"{field}.center", center, 2)
        self.radius = check_range(f"{field}.radius", radius, low=0.0, low_open=True)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        return np.linalg.norm(_points(points) - self.center, axis=-1) - self.radius

    def nearest_boundary(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        normal = _unit(_points(points) - self.center, np.array([1.0, 0.0]))
        return self.center + self.radius * normal, normal

    def support(self, directions: np.ndarray) -> np.ndarray:
        return self.center + self.radius * _points(directions)

    def to_config(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": self.center.tolist(), "radius": self.radius}


class Ellipse(Obstacle):
    """Rotated ellipse with semi-axes ``axes = (a, b)`` turned by ``angle`` (radians)."""

    kind = "ellipse"

    def __init__(self, center: Sequence[float], axes: Sequence[float], angle: float = 0.0, *,
                 field: str = "obstacle", samples: int = 720):
        #: coarse search over the boundary parameter before Newton refinement
        self.samples = samples
        self.center = check_vector(f"{field}.center", center, 2)
        semi_axes = check_vector(f"{field}.axes", axes, 2)
        if np.any(semi_axes <= 0):
            raise ParameterError(f"{field}.axes", semi_axes.tolist(), "two positive semi-axes")
        self.axes = semi_axes
        self.angle = check_range(f"{field}.angle", angle)
        c, s = np.cos(self.angle), np.sin(self.angle)
        self.rotation = np.array([[c, -s], [s, c]])
        #: the coarse search's parameters and boundary points, computed once
        self._grid = np.linspace(-np.pi, np.pi, self.samples, endpoint=False)
        self._grid_points = (semi_axes[0] * np.cos(self._grid), semi_axes[1] * np.sin(self._grid))

    def _local(self, points: np.ndarray) -> np.ndarray:
        return (_points(points) - self.center) @ self.rotation

    def _nearest_local(self, y: np.ndarray) -> np.ndarray:
        """Nearest boundary parameter θ (x = (a cos θ, b sin θ)) for local points y.

        A compiled kernel of :meth:`_nearest_local_reference`'s maths (tested equal): the
        metric tube's elliptic shadow asks this of every near continuation point, at every
        step of a certified quadrotor's task (40% of its step, measured)."""
        a, b = self.axes
        return _ellipse_nearest_parameter(np.ascontiguousarray(y, dtype=float), float(a),
                                          float(b), self._grid, *self._grid_points)

    def _nearest_local_reference(self, y: np.ndarray) -> np.ndarray:
        """:meth:`_nearest_local` in numpy: a grid search over the parameter, then Newton."""
        a, b = self.axes
        grid = self._grid
        px, py = self._grid_points
        d2 = (y[:, :1] - px) ** 2 + (y[:, 1:] - py) ** 2
        theta = grid[np.argmin(d2, axis=1)]
        for _ in range(30):  # Newton on g(θ) = (x(θ) - y)·x'(θ)
            c, s = np.cos(theta), np.sin(theta)
            g = (a * c - y[:, 0]) * (-a * s) + (b * s - y[:, 1]) * (b * c)
            dg = (a * s) ** 2 + (b * c) ** 2 + (a * c - y[:, 0]) * (-a * c) + (
                b * s - y[:, 1]) * (-b * s)
            step = np.clip(np.where(np.abs(dg) > 1e-14, g / np.where(dg == 0, 1.0, dg), 0.0),
                           -0.1, 0.1)
            theta = theta - step
            if np.max(np.abs(step), initial=0.0) < 1e-13:  # converged (quadratically)
                break
        return theta

    def nearest_boundary(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b = self.axes
        theta = self._nearest_local(self._local(points))
        q_local = np.stack([a * np.cos(theta), b * np.sin(theta)], axis=-1)
        n_local = _unit(q_local / self.axes**2, np.array([1.0, 0.0]))
        return self.center + q_local @ self.rotation.T, n_local @ self.rotation.T

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        points = _points(points)
        q, _ = self.nearest_boundary(points)
        distance = np.linalg.norm(points - q, axis=-1)
        inside = np.sum((self._local(points) / self.axes) ** 2, axis=-1) < 1.0
        return np.where(inside, -distance, distance)

    def support(self, directions: np.ndarray) -> np.ndarray:
        local = _points(directions) @ self.rotation
        scaled = local * self.axes**2 / np.linalg.norm(local * self.axes, axis=-1,
                                                       keepdims=True)
        return self.center + scaled @ self.rotation.T

    def to_config(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": self.center.tolist(), "axes": self.axes.tolist(),
                "angle": self.angle}


class Polygon(Obstacle):
    """Convex polygon from its vertices (either orientation; stored counter-clockwise)."""

    kind = "polygon"

    def __init__(self, vertices: Sequence[Sequence[float]], *, field: str = "obstacle"):
        v = np.asarray(vertices, dtype=float) if _is_matrix(vertices) else None
        if v is None or v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(
                np.isfinite(v)):
            raise ParameterError(f"{field}.vertices", vertices, "3 or more [x, y] points")
        edges = np.roll(v, -1, axis=0) - v
        following = np.roll(edges, -1, axis=0)
        cross = edges[:, 0] * following[:, 1] - edges[:, 1] * following[:, 0]
        dot = np.einsum("ij,ij->i", edges, following)
        lengths = np.linalg.norm(edges, axis=1)
        if np.any(lengths < 1e-12) or np.any(np.abs(cross) < 1e-12 * lengths.max() ** 2):
            raise ParameterError(f"{field}.vertices", v.tolist(),
                                 "a non-degenerate polygon (no repeated or collinear vertices)")
        # convex iff every turn has the same sign and they add up to one full turn (a
        # self-intersecting star turns the same way but twice or more)
        turning = np.sum(np.arctan2(cross, dot))
        if not (np.all(cross > 0) or np.all(cross < 0)) or abs(abs(turning) - 2 * np.pi) > 1e-6:
            raise ParameterError(f"{field}.vertices", v.tolist(),
                                 "the vertices of a convex polygon, in order")
        if cross[0] < 0:
            v = v[::-1]
        self.vertices = v
        edges = np.roll(v, -1, axis=0) - v
        self._edges = edges
        self.normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(
            edges, axis=1, keepdims=True)
        self.offsets = np.einsum("ij,ij->i", self.normals, v)

    def _segments(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest point on every edge, (N, E, 2), and its distance, (N, E)."""
        rel = points[:, None, :] - self.vertices[None]
        length2 = np.sum(self._edges**2, axis=1)
        s = np.clip(np.einsum("nej,ej->ne", rel, self._edges) / length2, 0.0, 1.0)
        nearest = self.vertices[None] + s[..., None] * self._edges[None]
        return nearest, np.linalg.norm(points[:, None, :] - nearest, axis=-1)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        points = _points(points)
        face = points @ self.normals.T - self.offsets
        _, dist = self._segments(points)
        inside = np.all(face <= 0, axis=1)
        return np.where(inside, np.max(face, axis=1), np.min(dist, axis=1))

    def nearest_boundary(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = _points(points)
        nearest, dist = self._segments(points)
        edge = np.argmin(dist, axis=1)
        q = nearest[np.arange(points.shape[0]), edge]
        face = points @ self.normals.T - self.offsets
        inside = np.all(face <= 0, axis=1)
        deepest = np.argmax(face, axis=1)
        # outside: p - q lies in the normal cone at q; inside or on the boundary: a face normal
        outward = _unit(points - q, self.normals[edge])
        normal = np.where(inside[:, None], self.normals[deepest], outward)
        q = np.where(inside[:, None], points - face[np.arange(points.shape[0]), deepest][:, None]
                     * self.normals[deepest], q)
        return q, normal

    def support(self, directions: np.ndarray) -> np.ndarray:
        return self.vertices[np.argmax(_points(directions) @ self.vertices.T, axis=1)]

    def to_config(self) -> dict[str, Any]:
        return {"kind": self.kind, "vertices": self.vertices.tolist()}


def _is_matrix(value: Any) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _polygon_from_halfspaces(A: Any, b: Any, field: str) -> Polygon:
    """Vertices of the bounded, full-dimensional polygon ``{p : A p <= b}``."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    if not (_is_matrix(A) and _is_matrix(b)):
        raise ParameterError(f"{field}.A", A, "a list of [a_x, a_y] rows with a matching b")
    A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
    if A.ndim != 2 or A.shape[1] != 2 or b.shape != (A.shape[0],) or A.shape[0] < 3:
        raise ParameterError(f"{field}.A", A.tolist(), "3 or more rows [a_x, a_y] and one b each")
    norms = np.linalg.norm(A, axis=1)
    if np.any(norms < 1e-12):
        raise ParameterError(f"{field}.A", A.tolist(), "non-zero rows")
    # Chebyshev centre: an interior point, and proof the set is bounded and full-dimensional
    lp = linprog(np.array([0.0, 0.0, -1.0]), A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                 bounds=[(None, None), (None, None), (0, None)])
    if lp.status != 0 or lp.x[2] < 1e-9:
        raise ParameterError(f"{field}.A", A.tolist(), "half-spaces {A p <= b} enclosing a "
                             "bounded polygon with an interior")
    with np.errstate(invalid="ignore", divide="ignore"):
        vertices = HalfspaceIntersection(np.hstack([A, -b[:, None]]), lp.x[:2]).intersections
    if not np.all(np.isfinite(vertices)):
        raise ParameterError(f"{field}.A", A.tolist(), "half-spaces {A p <= b} enclosing a "
                             "bounded polygon with an interior")
    centre = vertices.mean(axis=0)
    order = np.argsort(np.arctan2(vertices[:, 1] - centre[1], vertices[:, 0] - centre[0]))
    vertices = vertices[order]
    keep = np.linalg.norm(vertices - np.roll(vertices, 1, axis=0), axis=1) > 1e-9
    return Polygon(vertices[keep], field=field)


def from_config(spec: Mapping[str, Any], field: str = "obstacle") -> Obstacle:
    """Build an obstacle from plain config data (see the module docstring)."""
    if not isinstance(spec, Mapping) or "kind" not in spec:
        raise ParameterError(field, spec, "a mapping with a 'kind' (circle, ellipse, polygon)")
    kind = spec["kind"]
    allowed = {"circle": {"kind", "center", "radius"},
               "ellipse": {"kind", "center", "axes", "angle"},
               "polygon": {"kind", "vertices", "A", "b"}}
    if kind not in allowed:
        raise ParameterError(f"{field}.kind", kind, "one of circle, ellipse, polygon")
    unknown = set(spec) - allowed[kind]
    if unknown:
        raise ParameterError(f"{field}.{sorted(unknown)[0]}", spec[sorted(unknown)[0]],
                             f"keys of a {kind}: {', '.join(sorted(allowed[kind]))}")
    try:
        if kind == "circle":
            return Circle(spec["center"], spec["radius"], field=field)
        if kind == "ellipse":
            return Ellipse(spec["center"], spec["axes"], spec.get("angle", 0.0), field=field)
    except KeyError as missing:
        raise ParameterError(f"{field}.{missing.args[0]}", None, "a value (missing)") from None
    if "vertices" in spec:
        return Polygon(spec["vertices"], field=field)
    if "A" in spec and "b" in spec:
        return _polygon_from_halfspaces(spec["A"], spec["b"], field)
    raise ParameterError(f"{field}.vertices", None, "vertices, or half-spaces A and b")


@numba.njit(cache=True)
def _ellipse_nearest_parameter(y: np.ndarray, a: float, b: float, grid: np.ndarray,
                               px: np.ndarray, py: np.ndarray) -> np.ndarray:
    """:meth:`Ellipse._nearest_local_reference` per point, compiled: (K,) parameters θ.

    The grid's nearest sample (the first, on a tie, as ``argmin``), then Newton on
    ``g(θ) = (x(θ) - y)·x'(θ)`` with steps clipped to 0.1, until a step is below 1e-13
    (at most 30)."""
    K = y.shape[0]
    out = np.empty(K)
    for k in range(K):
        yx, yy = y[k, 0], y[k, 1]
        best, theta = np.inf, 0.0
        for i in range(grid.size):
            d2 = (yx - px[i]) ** 2 + (yy - py[i]) ** 2
            if d2 < best:
                best, theta = d2, grid[i]
        for _ in range(30):
            c, s = math.cos(theta), math.sin(theta)
            g = (a * c - yx) * (-a * s) + (b * s - yy) * (b * c)
            dg = (a * s) ** 2 + (b * c) ** 2 + (a * c - yx) * (-a * c) + (b * s - yy) * (-b * s)
            step = min(max(g / dg, -0.1), 0.1) if abs(dg) > 1e-14 else 0.0
            theta = theta - step
            if abs(step) < 1e-13:
                break
        out[k] = theta
    return out


@numba.njit(cache=True)
def _circle_halfspaces(centers: np.ndarray, sizes: np.ndarray, points: np.ndarray,
                       radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Circle.tangent_halfspace` of J circles at K points, compiled: (K, J, 2), (K, J)."""
    K, J = points.shape[0], centers.shape[0]
    normals = np.empty((K, J, 2))
    offsets = np.empty((K, J))
    for k in range(K):
        for j in range(J):
            vx, vy = points[k, 0] - centers[j, 0], points[k, 1] - centers[j, 1]
            norm = np.sqrt(vx * vx + vy * vy)
            if norm > 1e-12:
                nx, ny = vx / norm, vy / norm
            else:
                nx, ny = 1.0, 0.0
            qx, qy = centers[j, 0] + sizes[j] * nx, centers[j, 1] + sizes[j] * ny
            normals[k, j, 0], normals[k, j, 1] = nx, ny
            offsets[k, j] = nx * qx + ny * qy + radii[k]
    return normals, offsets


@numba.njit(cache=True)
def _circle_clearance(centers: np.ndarray, sizes: np.ndarray, points: np.ndarray,
                      radii: np.ndarray) -> np.ndarray:
    """Smallest :meth:`Circle.clearance` over J circles at K points, compiled: (K,)."""
    K, J = points.shape[0], centers.shape[0]
    out = np.full(K, np.inf)
    for k in range(K):
        for j in range(J):
            vx, vy = points[k, 0] - centers[j, 0], points[k, 1] - centers[j, 1]
            out[k] = min(out[k], np.sqrt(vx * vx + vy * vy) - sizes[j] - radii[k])
    return out


def _as_circles(obstacles: Sequence[Obstacle]) -> tuple[np.ndarray, np.ndarray] | None:
    """Centres (J, 2) and radii (J,) if every obstacle is a circle (the compiled path)."""
    circles = [o for o in obstacles if type(o) is Circle]
    if not obstacles or len(circles) < len(obstacles):
        return None
    return (np.array([o.center for o in circles]), np.array([o.radius for o in circles]))


def min_clearance(obstacles: Sequence[Obstacle], points: np.ndarray,
                  radii: np.ndarray | float = 0.0) -> np.ndarray:
    """Smallest signed distance of each point to the obstacles inflated by ``radii``; (K,).

    ``inf`` without obstacles. Circles go through a compiled kernel (tested equal).
    """
    points = _points(points)
    if not obstacles:
        return np.full(points.shape[0], np.inf)
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (points.shape[0],))
    circles = _as_circles(obstacles)
    if circles is not None:
        return _circle_clearance(*circles, np.ascontiguousarray(points),
                                 np.ascontiguousarray(radii))
    return np.min([o.clearance(points, radii) for o in obstacles], axis=0)


def halfspaces(obstacles: Sequence[Obstacle], points: np.ndarray,
               radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent half-spaces of every obstacle at every reference point.

    Parameters
    ----------
    obstacles : sequence of Obstacle
    points : (K, 2) array
        Reference positions (the previous SCP iterate of the nominal prediction).
    radii : (K,) array
        Inflation at each point (the tube radius at that time).

    Returns
    -------
    normals : (K, J, 2) array
    offsets : (K, J) array
        Constraint ``normals[k, j]·p_k >= offsets[k, j]`` keeps ``p_k`` outside obstacle j
        inflated by ``radii[k]``. Circles go through a compiled kernel (tested equal).
    """
    circles = _as_circles(obstacles)
    if circles is not None:
        points = np.ascontiguousarray(_points(points))
        radii = np.broadcast_to(np.asarray(radii, dtype=float), (points.shape[0],))
        return _circle_halfspaces(*circles, points, np.ascontiguousarray(radii))
    return stack_halfspaces([o.tangent_halfspace(points, radii) for o in obstacles])


def stack_halfspaces(pairs: Sequence[tuple[np.ndarray, np.ndarray]]
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Per-obstacle ``(normals (K, 2), offsets (K,))`` as ``(K, J, 2)`` and ``(K, J)``."""
    normals, offsets = zip(*pairs, strict=True)
    return np.stack(normals, axis=1), np.stack(offsets, axis=1)
