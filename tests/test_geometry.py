"""Obstacles: distances, nearest points, tangent half-spaces and config validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.errors import ParameterError
from pipeline.geometry import Circle, Ellipse, Polygon, from_config, halfspaces

SHAPES = [
    Circle([1.0, 2.0], 0.5),
    Ellipse([0.0, 1.0], [0.8, 0.3], 0.3),
    Ellipse([-1.0, 0.0], [0.4, 0.4], 0.0),
    Polygon([[0, 0], [1, 0], [1.2, 0.8], [0.2, 1.0]]),
    from_config({"kind": "polygon", "A": [[1, 0], [-1, 0], [0, 1], [0, -1]], "b": [1, 1, 1, 1]}),
]


def brute_force(shape, points, samples=20_000):
    """Distance to S from a dense sampling of its boundary (for points outside S)."""
    if isinstance(shape, Polygon):  # its support points are only the vertices: walk the edges
        s = np.linspace(0, 1, samples // len(shape.vertices))[:, None, None]
        v = shape.vertices
        boundary = (v + s * (np.roll(v, -1, axis=0) - v)).reshape(-1, 2)
    else:
        boundary = shape.boundary(0.0, samples)
    return np.min(np.linalg.norm(points[:, None, :] - boundary[None], axis=-1), axis=1)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_signed_distance_matches_brute_force_outside(shape):
    rng = np.random.default_rng(0)
    points = rng.uniform(-3, 4, (400, 2))
    outside = shape.signed_distance(points) > 1e-3
    for r in (0.0, 0.3):
        d = shape.clearance(points[outside], r) + r
        np.testing.assert_allclose(d, brute_force(shape, points[outside]), atol=2e-3)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_inside_points_have_negative_distance(shape):
    center = shape.boundary(0.0, 64)[:-1].mean(axis=0)  # a convex combination: inside
    assert shape.signed_distance(center[None])[0] < 0


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(SHAPES), st.floats(-3, 4), st.floats(-3, 4), st.floats(0.0, 0.8),
       st.integers(0, 2**31))
def test_tangent_halfspace_lies_outside_the_inflated_obstacle(shape, px, py, r, seed):
    """Every point of the half-space is at least r away from S (sampled in the half-space)."""
    normal, offset = shape.tangent_halfspace(np.array([[px, py]]), r)
    normal, offset = normal[0], offset[0]
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    rng = np.random.default_rng(seed)
    points = rng.uniform(-6, 7, (4000, 2))
    inside_halfspace = points @ normal >= offset
    assert np.all(shape.clearance(points[inside_halfspace], r) >= -1e-7)
    # and it touches the inflated obstacle: the support point in direction -normal... at q + r n
    touch = shape.nearest_boundary(np.array([[px, py]]))[0][0] + r * normal
    assert touch @ normal == pytest.approx(offset, abs=1e-9)
    assert shape.clearance(touch[None], r)[0] == pytest.approx(0.0, abs=2e-3)


def test_halfspaces_stack_over_obstacles_and_steps():
    obstacles = SHAPES[:3]
    points = np.array([[3.0, 3.0], [-2.0, -2.0]])
    normals, offsets = halfspaces(obstacles, points, np.array([0.1, 0.2]))
    assert normals.shape == (2, 3, 2) and offsets.shape == (2, 3)
    assert np.all(np.einsum("kjd,kd->kj", normals, points) >= offsets)  # outside points


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"kind": "circle", "center": [0, 0], "radius": -0.5}, "obstacles[0].radius"),
        ({"kind": "circle", "center": [0, 0], "radius": 0}, "obstacles[0].radius"),
        ({"kind": "circle", "center": [0], "radius": 1}, "obstacles[0].center"),
        ({"kind": "circle", "center": [0, 0]}, "obstacles[0].radius"),
        ({"kind": "ellipse", "center": [0, 0], "axes": [1, -1]}, "obstacles[0].axes"),
        ({"kind": "polygon", "vertices": [[0, 0], [2, 0], [1, 1], [2, 2], [0, 2]]},
         "obstacles[0].vertices"),
        ({"kind": "polygon", "vertices": [[0, 0], [1, 1], [2, 2]]}, "obstacles[0].vertices"),
        ({"kind": "polygon", "vertices": [[0, 0], [1, 0], [1, 0], [0, 1]]},
         "obstacles[0].vertices"),
        ({"kind": "polygon", "vertices": [[0, 0], [2, 1], [0, 2], [1.5, -0.5], [1, 2.5]]},
         "obstacles[0].vertices"),
        ({"kind": "polygon", "A": [[1, 0], [-1, 0], [0, 1]], "b": [1, 1, 1]}, "obstacles[0].A"),
        ({"kind": "hexagon"}, "obstacles[0].kind"),
        ({"kind": "circle", "center": [0, 0], "radius": 1, "colour": "red"},
         "obstacles[0].colour"),
        ([1, 2], "obstacles[0]"),
    ],
)
def test_malformed_obstacles_are_rejected(spec, field):
    with pytest.raises(ParameterError) as info:
        from_config(spec, "obstacles[0]")
    assert info.value.field == field


def test_polygon_orientation_is_normalised():
    cw = Polygon([[0, 0], [0, 1], [1, 1], [1, 0]])
    ccw = Polygon([[0, 0], [1, 0], [1, 1], [0, 1]])
    points = np.array([[2.0, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(cw.signed_distance(points), ccw.signed_distance(points))
    np.testing.assert_allclose(cw.signed_distance(points), [1.0, -0.5])


def test_compiled_circle_kernels_equal_the_per_obstacle_numpy_code():
    from pipeline.geometry import min_clearance, stack_halfspaces

    rng = np.random.default_rng(3)
    circles = [Circle(rng.uniform(-2, 2, 2), rng.uniform(0.1, 1.0)) for _ in range(6)]
    points = rng.uniform(-3, 3, (80, 2))
    points[0] = circles[0].center  # the fallback normal
    radii = rng.uniform(0.0, 0.5, 80)
    normals, offsets = halfspaces(circles, points, radii)
    ref_normals, ref_offsets = stack_halfspaces([c.tangent_halfspace(points, radii)
                                                 for c in circles])
    np.testing.assert_allclose(normals, ref_normals, rtol=0, atol=1e-12)
    np.testing.assert_allclose(offsets, ref_offsets, rtol=0, atol=1e-12)
    np.testing.assert_allclose(min_clearance(circles, points, radii),
                               np.min([c.clearance(points, radii) for c in circles], axis=0),
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("axes", [(0.8, 0.3), (0.4, 0.4), (2.0, 0.05)])
def test_compiled_nearest_ellipse_parameter_equals_the_numpy_one(axes):
    ellipse = Ellipse([0.0, 0.0], axes, 0.0)
    rng = np.random.default_rng(11)
    # inside, on and far outside the ellipse, and its centre (every grid point ties)
    points = np.vstack([rng.normal(size=(300, 2)) * s for s in (0.1, 0.5, 3.0)]
                       + [np.zeros((1, 2)), [[axes[0], 0.0]]])
    fast, reference = ellipse._nearest_local(points), ellipse._nearest_local_reference(points)
    a, b = axes
    np.testing.assert_allclose(np.c_[a * np.cos(fast), b * np.sin(fast)],
                               np.c_[a * np.cos(reference), b * np.sin(reference)],
                               rtol=0, atol=1e-12)
