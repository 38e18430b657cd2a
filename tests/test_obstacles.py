"""Obstacle geometry against brute force: distances, normals as gradients, inside tests, degenerate cases."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest

from nsbcontrol.errors import TaskDefinitionError
from nsbcontrol.obstacles import Circle, Obstacle, Point, Polygon, Polyline, Segment

from .cases import random_polygon


def _boundary_samples(ob: Obstacle, k: int = 4000) -> np.ndarray:
    """Dense points on the obstacle's boundary."""
    if isinstance(ob, Point):
        return ob.position[None, :]
    if isinstance(ob, Circle):
        a = np.linspace(0, 2 * np.pi, k, endpoint=False)
        return ob.center + ob.radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    pts = ob.vertices
    if isinstance(ob, Polygon):
        pts = np.vstack([pts, pts[:1]])
    t = np.linspace(0, 1, k // max(1, len(pts) - 1))[:, None]
    return np.vstack([a + t * (b - a) for a, b in itertools.pairwise(pts)])


def _inside_convex(poly: Polygon, q: np.ndarray) -> np.ndarray:
    v = poly.vertices
    e = np.roll(v, -1, axis=0) - v
    cross = e[None, :, 0] * (q[:, None, 1] - v[None, :, 1]) - e[None, :, 1] * (q[:, None, 0] - v[None, :, 0])
    return np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)


def _obstacles(rng: np.random.Generator) -> list[Obstacle]:
    return [Point((0.2, 0.1)), Circle((0.5, 0.5), 0.2), Segment((0.0, 0.0), (1.0, 0.4)),
            Polyline([[0, 1], [0.5, 0.2], [1, 1], [1.2, 0.3]]),
            random_polygon(rng, np.array([0.5, 0.5]), 0.4), random_polygon(rng, np.array([0.4, 0.6]), 0.3, convex=True)]


def test_distance_and_closest_point_match_brute_force() -> None:
    rng = np.random.default_rng(1)
    for ob in _obstacles(rng):
        q = rng.uniform(-0.3, 1.3, (300, 2))
        res = ob.distance(q)
        samples = _boundary_samples(ob)
        brute = np.min(np.linalg.norm(q[:, None, :] - samples[None], axis=2), axis=1)
        np.testing.assert_allclose(np.abs(res.distance), brute, atol=2e-3)
        # the closest point is on the obstacle and at that distance
        np.testing.assert_allclose(np.linalg.norm(q - res.closest, axis=1), np.abs(res.distance), atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(res.normal, axis=1), 1.0, atol=1e-12)
        if ob.solid:
            assert np.any(res.distance < 0)
        else:
            assert np.all(res.distance >= 0)


def test_normal_is_the_gradient_of_the_distance() -> None:
    rng = np.random.default_rng(2)
    h = 1e-7
    for ob in _obstacles(rng):
        q = rng.uniform(-0.3, 1.3, (200, 2))
        res = ob.distance(q)
        grad = np.stack([(ob.distance(q + [h, 0]).distance - ob.distance(q - [h, 0]).distance) / (2 * h),
                         (ob.distance(q + [0, h]).distance - ob.distance(q - [0, h]).distance) / (2 * h)], axis=1)
        smooth = np.abs(res.distance) > 1e-3       # the distance is not differentiable on the boundary
        np.testing.assert_allclose(res.normal[smooth], grad[smooth], atol=1e-5)


def test_polygon_inside_test_matches_convex_cross_products() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        poly = random_polygon(rng, rng.uniform(size=2), rng.uniform(0.1, 0.5), convex=True)
        q = rng.uniform(-0.5, 1.5, (500, 2))
        np.testing.assert_array_equal(poly.contains(q), _inside_convex(poly, q))
        inside = poly.contains(q)
        assert np.all(poly.distance(q).distance[inside] < 0)


def test_concave_polygon_inside() -> None:
    u_shape = Polygon([[0, 0], [3, 0], [3, 3], [2, 3], [2, 1], [1, 1], [1, 3], [0, 3]])
    q = np.array([[0.5, 2.0], [1.5, 1.3], [2.5, 2.0], [1.5, 0.5]])
    np.testing.assert_array_equal(u_shape.contains(q), [True, False, True, True])
    d = u_shape.distance(q)
    np.testing.assert_allclose(d.distance, [-0.5, 0.3, -0.5, -0.5])
    np.testing.assert_allclose(d.normal[1], [0.0, 1.0])     # in the notch: away from its floor
    np.testing.assert_allclose(d.normal[3], [0.0, -1.0])    # inside, under the notch: out the bottom


def test_degenerate_points_give_finite_documented_normals() -> None:
    on = np.array([[0.2, 0.1]])
    np.testing.assert_allclose(Point((0.2, 0.1)).distance(on).normal, [[1.0, 0.0]])
    np.testing.assert_allclose(Circle((0.2, 0.1), 0.1).distance(on).normal, [[1.0, 0.0]])
    np.testing.assert_allclose(Circle((0.2, 0.1), 0.1).distance(on).distance, [-0.1])
    zero = Segment((0.2, 0.1), (0.2, 0.1))
    np.testing.assert_allclose(zero.distance(on).normal, [[1.0, 0.0]])
    np.testing.assert_allclose(zero.distance(np.array([[0.5, 0.5]])).distance, [0.5])
    seg = Segment((0, 0), (1, 0))
    np.testing.assert_allclose(seg.distance(np.array([[0.5, 0.0]])).normal, [[0.0, 1.0]])   # left normal
    square = Polygon([[0, 0], [0, 1], [1, 1], [1, 0]])       # clockwise
    np.testing.assert_allclose(square.distance(np.array([[0.5, 0.0]])).normal, [[0.0, -1.0]])  # outward
    np.testing.assert_allclose(square.distance(np.array([[0.5, 0.4]])).normal, [[0.0, -1.0]])  # inside: out


@pytest.mark.parametrize("build, field", [
    (lambda: Point((np.nan, 0)), "Point.position"),
    (lambda: Point((1, 2, 3)), "Point.position"),
    (lambda: Circle((0, 0), -1), "Circle.radius"),
    (lambda: Segment((0, 0), "a"), "Segment.end"),
    (lambda: Polyline([[0, 0]]), "Polyline.vertices"),
    (lambda: Polygon([[0, 0], [1, 1], [2, 2]]), "Polygon.vertices"),
])
def test_bad_obstacles_raise_named_errors(build, field: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(TaskDefinitionError, match=field):
        build()


def test_compiled_distances_equal_the_numpy_definition() -> None:
    """The safety monitor's compiled distances against each obstacle's numpy distance()."""
    from nsbcontrol import _kernels
    from nsbcontrol.obstacles import pack

    from .cases import random_obstacles

    rng = np.random.default_rng(9)
    for _ in range(20):
        obs = random_obstacles(rng, 6, 1.0) + [Segment((0.2, 0.2), (0.2, 0.2))]
        q = rng.uniform(-0.3, 1.3, (400, 2))
        packed = pack(tuple(obs))
        assert packed is not None
        got = _kernels.distances(q, packed.shapes, packed.params, packed.edges)
        expected = np.stack([ob.distance(q).distance for ob in obs], axis=1)
        # to the bit: ObstacleField answers a small query on numpy until the kernel is loaded
        np.testing.assert_array_equal(got, expected)


def test_a_small_query_before_any_kernel_imports_no_numba() -> None:
    """`nsb validate` asks a few distances: numpy answers them, and numba is not even imported;
    the kernel, loaded later in the same process, gives the same bits."""
    script = """
import sys
import numpy as np
from nsbcontrol.mission import load_example
from nsbcontrol.mission.build import build_obstacles, resolve_layout, run_streams
from nsbcontrol.obstacles import ObstacleField
from nsbcontrol.sim.result import start_poses
from nsbcontrol.control.guidance.feasibility import check

m = load_example("mixed")       # as `nsb validate` does it: the layout drawn, the starts, the check
drawn = resolve_layout(m, run_streams(m, None)[3])
found = check(drawn, start_poses(m))
assert "numba" not in sys.modules, "validating imported numba"
field = ObstacleField(build_obstacles(drawn))
q = np.random.default_rng(3).uniform(-1.0, 3.0, (2000, 2))
before = field.distances(q)
from nsbcontrol import _kernels
_kernels.distances(q[:2], field.packed.shapes, field.packed.params, field.packed.edges)
assert _kernels.distances_loaded()
assert np.array_equal(field.distances(q), before)
print(found.feasible, "numba" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True"]


def test_an_obstacles_bounds_are_the_smallest_box_holding_its_boundary() -> None:
    rng = np.random.default_rng(7)
    shapes: list[Obstacle] = [Circle((0.3, -0.2), 0.5), Point((0.4, 0.1)), Segment((-0.5, 0.2), (0.7, -0.3)),
                              Polyline([(0.0, 0.0), (0.6, 0.4), (0.2, 0.9)]),
                              random_polygon(rng, np.array([0.2, 0.3]), 0.6)]
    # the boundary's closest points to points all round, far off: they reach every side of the box
    ang = np.linspace(0.0, 2 * np.pi, 3600, endpoint=False)
    far = 50.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    near = rng.uniform(-2.0, 2.0, (2000, 2))
    for ob in shapes:
        lo, hi = ob.bounds()
        edge = np.vstack([ob.distance(far).closest, ob.distance(near).closest])
        assert (edge >= lo - 1e-12).all() and (edge <= hi + 1e-12).all(), ob
        np.testing.assert_allclose(edge.min(axis=0), lo, atol=1e-3)
        np.testing.assert_allclose(edge.max(axis=0), hi, atol=1e-3)


def test_the_clearance_of_a_field_is_each_point_s_nearest_obstacle() -> None:
    """ObstacleField.clearance: every point's signed distance to the nearest of the obstacles,
    each obstacle's own distance minimised over them (inside one: negative), inf without any."""
    from nsbcontrol.obstacles import ObstacleField

    rng = np.random.default_rng(3)
    obstacles = [Circle((0.5, 0.5), 0.2), Segment((1.0, 0.0), (1.0, 1.0)), Point((0.2, 0.9)),
                 random_polygon(rng, (1.5, 1.5), 0.3), Polyline([(0.0, 1.5), (0.6, 1.8), (0.9, 1.4)])]
    pts = rng.uniform(-0.5, 2.5, (3000, 2))
    pts[:5] = [(0.5, 0.5), (1.0, 0.5), (0.2, 0.9), (1.5, 1.5), (0.6, 1.8)]    # on or inside each
    expected = np.min([ob.distance(pts).distance for ob in obstacles], axis=0)
    np.testing.assert_allclose(ObstacleField(obstacles).clearance(pts), expected, rtol=0, atol=1e-12)
    assert (ObstacleField(obstacles).clearance(pts[:5]) <= 1e-12).all()
    assert np.isposinf(ObstacleField(()).clearance(pts)).all()
