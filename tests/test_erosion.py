"""The ellipsoidal erosion: exact against brute force, and the Euclidean case unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.erosion import Erosion
from pipeline.geometry import Circle, Ellipse, Polygon, halfspaces

WEIGHT = np.array([[4.0, 1.5, 0.3], [1.5, 2.0, -0.2], [0.3, -0.2, 1.0]])
OBSTACLES = [
    Circle([0.3, -0.2], 0.5),
    Ellipse([1.0, 0.5], [0.8, 0.3], angle=0.6),
    Polygon([[-1.0, -1.0], [0.2, -0.8], [-0.3, 0.4]]),
]


def _dense_boundary(erosion: Erosion, obstacle, radius: float) -> np.ndarray:
    """S ⊕ r E as a dense polyline: the boundary of a Minkowski sum is the sum of supports."""
    line = erosion.inflated_boundary(obstacle, radius, num=40_000)
    keep = np.append(True, np.linalg.norm(np.diff(line, axis=0), axis=1) > 1e-12)
    return line[keep]   # a polygon's support points repeat between its normals' fans


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("kji,ji->kj", points[:, None] - a, ab) / np.einsum("ji,ji->j", ab, ab),
                0.0, 1.0)
    nearest = a + t[..., None] * ab
    return np.min(np.linalg.norm(points[:, None] - nearest, axis=-1), axis=1)


def _inside(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Point in a convex counter-clockwise polygon."""
    a, b = line[:-1], line[1:]
    cross = ((b - a)[None, :, 0] * (points[:, None, 1] - a[None, :, 1])
             - (b - a)[None, :, 1] * (points[:, None, 0] - a[None, :, 0]))
    return np.all(cross >= -1e-12, axis=1)


@pytest.mark.parametrize("index", range(len(OBSTACLES)))
def test_clearance_matches_brute_force(index: int) -> None:
    obstacle = OBSTACLES[index]
    radii = np.array([0.0, 0.2, 0.45])
    erosion = Erosion(radii, weight=WEIGHT)
    rng = np.random.default_rng(index)
    points = rng.uniform(-2.5, 2.5, (60, 2))
    for t, r in enumerate(radii):
        line = _dense_boundary(erosion, obstacle, r)
        expected = _polyline_distance(points, line)
        expected = np.where(_inside(points, line), -expected, expected)
        got = erosion.clearance([obstacle], points, np.full(len(points), t))
        np.testing.assert_allclose(got, expected, atol=2e-5)


@pytest.mark.parametrize("index", range(len(OBSTACLES)))
def test_halfspaces_support_the_eroded_obstacle(index: int) -> None:
    """Every half-space lies outside S ⊕ r E and touches it (offset = the support value)."""
    obstacle = OBSTACLES[index]
    erosion = Erosion(np.array([0.0, 0.3]), weight=WEIGHT)
    rng = np.random.default_rng(10 + index)
    points = rng.uniform(-2.5, 2.5, (40, 2))
    normals, offsets = erosion.halfspaces([obstacle], points, np.ones(40, dtype=int))
    line = _dense_boundary(erosion, obstacle, 0.3)
    reach = line @ normals[:, 0].T                              # (boundary points, K)
    np.testing.assert_allclose(np.linalg.norm(normals[:, 0], axis=-1), 1.0, atol=1e-12)
    assert np.all(reach.max(axis=0) <= offsets[:, 0] + 1e-6)    # outside the set
    np.testing.assert_allclose(reach.max(axis=0), offsets[:, 0], atol=1e-6)  # and touching it
    # outside points: the half-space through the nearest point holds the point itself
    clear = erosion.clearance([obstacle], points, np.ones(40, dtype=int))
    slack = np.einsum("ki,ki->k", normals[:, 0], points) - offsets[:, 0]
    np.testing.assert_allclose(slack[clear > 0], clear[clear > 0], atol=1e-6)


def test_shadow_is_tighter_than_the_enclosing_ball() -> None:
    erosion = Erosion(np.array([0.0, 1.0]), weight=WEIGHT)
    disc = OBSTACLES[0]
    points = np.random.default_rng(3).uniform(-3, 3, (200, 2))
    ellipse = erosion.clearance([disc], points, np.ones(200, dtype=int))
    ball = disc.clearance(points, erosion.reach[1])
    assert np.all(ellipse >= ball - 1e-9)
    assert np.max(ellipse - ball) > 0.1   # strictly tighter somewhere


def test_euclidean_erosion_is_the_plain_inflation() -> None:
    radii = np.array([0.0, 0.1, 0.25])
    erosion = Erosion(radii)
    points = np.random.default_rng(4).uniform(-2, 2, (30, 2))
    times = np.arange(30) % 3
    normals, offsets = erosion.halfspaces(OBSTACLES, points, times)
    ref_normals, ref_offsets = halfspaces(OBSTACLES, points, radii[times])
    np.testing.assert_array_equal(normals, ref_normals)
    np.testing.assert_array_equal(offsets, ref_offsets)
    np.testing.assert_allclose(Erosion(radii, weight=np.eye(3)).clearance(OBSTACLES, points,
                                                                          times),
                               erosion.clearance(OBSTACLES, points, times), atol=1e-7)


def test_norms_cover_the_shadow() -> None:
    """‖e‖_W <= r implies the position part lies in r E (position_norm <= r)."""
    erosion = Erosion(np.array([1.0]), weight=WEIGHT)
    e = np.random.default_rng(5).standard_normal((5000, 3))
    e /= erosion.error_norm(e)[:, None]           # on the boundary of the unit ellipsoid
    assert np.all(erosion.position_norm(e[:, :2]) <= 1.0 + 1e-9)
    assert np.max(erosion.position_norm(e[:, :2])) > 0.99   # and the shadow is reached
