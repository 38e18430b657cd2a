"""Static obstacles: vectorised distance, unit normal and closest point for many robot positions at once.

Every obstacle answers :meth:`Obstacle.distance` for points ``p`` of shape (k, 2) with an
:class:`ObstacleDistance` whose

* ``distance`` (k,) is σ_o of section III-C: the distance from the robot centre to the obstacle (to
  the rim of a circle, to the boundary of a polygon). Solid obstacles (:class:`Circle`,
  :class:`Polygon`) give a *negative* distance inside, so the avoidance task pushes a robot out;
* ``normal`` (k, 2) is r̂, the unit vector along which the distance grows fastest — the gradient of
  ``distance``, hence ``J_o = r̂ᵀ``. Outside it is ``(p − p_o)/‖p − p_o‖``;
* ``closest`` (k, 2) is p_o, the closest point of the obstacle ("the coordinates of the closest point
  of the obstacle to the vehicle", section III-C).

Where r̂ is undefined (a robot exactly on a point or on a line), a documented, finite choice is made:
on a segment or polyline edge, its left normal; on a polygon's boundary, the outward normal of the
closest edge; on a point, at a circle's centre or on a zero-length segment, ``+x`` (REP 103 forward).
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Annotated, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from . import _kernels
from . import _validate as v
from .errors import PerformanceWarning, TaskDefinitionError
from .registry import register_obstacle
from .spec import XY, Positive, Strict

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_TINY = 1e-12
_PLUS_X = np.array([1.0, 0.0])


class ObstacleDistance(NamedTuple):
    """Distances (k,), unit normals r̂ (k, 2) and closest points p_o (k, 2)."""

    distance: FloatArray
    normal: FloatArray
    closest: FloatArray


class Obstacle(ABC):
    """A static obstacle; subclasses implement :meth:`distance` vectorised over points.

    To use a new shape in mission files, give it ``kind`` (its key), ``Spec`` (the type of its
    value, validated by pydantic) and ``from_spec(spec)``, and register it
    (:func:`nsbcontrol.registry.register_obstacle` or the ``nsbcontrol.obstacles`` entry point).
    Shapes the compiled kernels do not know run on the numpy path (a :class:`PerformanceWarning`
    says so).
    """

    #: Solid obstacles report negative distances inside.
    solid: bool = False

    @abstractmethod
    def distance(self, p: FloatArray) -> ObstacleDistance:
        """Distance, normal and closest point for points ``p`` (k, 2), in metres."""

    @property
    @abstractmethod
    def vertices(self) -> FloatArray:
        """The defining points (k, 2), for drawing and files."""


def _unit_or(vec: FloatArray, norm: FloatArray, fallback: FloatArray) -> FloatArray:
    """``vec / norm`` row-wise, with ``fallback`` (k, 2) where the norm is ~0."""
    out = np.array(fallback, dtype=np.float64, copy=True)
    ok = norm > _TINY
    out[ok] = vec[ok] / norm[ok, None]
    return out


def _closest_on_segments(p: FloatArray, a: FloatArray, b: FloatArray) -> tuple[
        FloatArray, FloatArray, IntArray]:
    """For points p (k, 2) and segments a→b (e, 2): closest points (k, e, 2), distances (k, e), and
    the index of the closest segment per point (k,)."""
    ab = b - a                                           # (e, 2)
    L2 = np.einsum("ij,ij->i", ab, ab)                   # (e,)
    ap = p[:, None, :] - a[None, :, :]                   # (k, e, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(L2 > _TINY * _TINY, np.einsum("kej,ej->ke", ap, ab) / L2, 0.0)
    t = np.clip(t, 0.0, 1.0)
    c = a[None, :, :] + t[..., None] * ab[None, :, :]    # (k, e, 2)
    d = np.linalg.norm(p[:, None, :] - c, axis=2)        # (k, e)
    return c, d, np.argmin(d, axis=1)


def _left_normals(a: FloatArray, b: FloatArray) -> FloatArray:
    ab = b - a
    n = np.stack([-ab[:, 1], ab[:, 0]], axis=1)
    return _unit_or(n, np.linalg.norm(n, axis=1), np.tile(_PLUS_X, (len(a), 1)))


class _Chain(Obstacle):
    """Shared maths for obstacles made of straight edges."""

    def __init__(self, pts: FloatArray, closed: bool) -> None:
        self._pts = pts
        self._pts.setflags(write=False)
        self._a = pts
        self._b = np.roll(pts, -1, axis=0) if closed else pts[1:]
        if not closed:
            self._a = pts[:-1]
        self._edge_normals = _left_normals(self._a, self._b)

    @property
    def vertices(self) -> FloatArray:
        return self._pts

    def _boundary(self, p: FloatArray) -> tuple[FloatArray, FloatArray, IntArray]:
        """Closest boundary point (k, 2), its distance (k,) and the closest edge (k,)."""
        c, d, idx = _closest_on_segments(p, self._a, self._b)
        rows = np.arange(len(p))
        return c[rows, idx], d[rows, idx], idx

    def distance(self, p: FloatArray) -> ObstacleDistance:
        closest, dist, edge = self._boundary(p)
        normal = _unit_or(p - closest, dist, self._edge_normals[edge])
        return ObstacleDistance(dist, normal, closest)


@register_obstacle
class Point(Obstacle):
    """A dot-like obstacle at ``position`` [x, y] (m): σ_o = ‖p − p_o‖ (section III-C)."""

    kind = "point"
    Spec = XY

    @classmethod
    def from_spec(cls, spec: tuple[float, float]) -> Point:
        return cls(spec)

    def __init__(self, position: ArrayLike) -> None:
        self.position = v.point(position, "Point.position", TaskDefinitionError)
        self.position.setflags(write=False)

    @property
    def vertices(self) -> FloatArray:
        return self.position[None, :]

    def distance(self, p: FloatArray) -> ObstacleDistance:
        diff = p - self.position
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        closest = np.broadcast_to(self.position, p.shape).copy()
        return ObstacleDistance(dist, _unit_or(diff, dist, np.tile(_PLUS_X, (len(p), 1))), closest)

    def __repr__(self) -> str:
        return f"Point(({self.position[0]:g}, {self.position[1]:g}))"


class CircleSpec(Strict):
    center: XY = Field(description="Centre, m.")
    radius: Positive = Field(description="Radius, m.")


@register_obstacle
class Circle(Obstacle):
    """A solid disc of ``radius`` (m) around ``center``: σ_o is the distance to its rim, negative inside."""

    solid = True
    kind = "circle"
    Spec = CircleSpec

    @classmethod
    def from_spec(cls, spec: CircleSpec) -> Circle:
        return cls(spec.center, spec.radius)

    def __init__(self, center: ArrayLike, radius: float) -> None:
        self.center = v.point(center, "Circle.center", TaskDefinitionError)
        self.center.setflags(write=False)
        self.radius = v.positive_scalar(radius, "Circle.radius", TaskDefinitionError)

    @property
    def vertices(self) -> FloatArray:
        return self.center[None, :]

    def distance(self, p: FloatArray) -> ObstacleDistance:
        diff = p - self.center
        r = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        normal = _unit_or(diff, r, np.tile(_PLUS_X, (len(p), 1)))
        return ObstacleDistance(r - self.radius, normal, self.center + self.radius * normal)

    def __repr__(self) -> str:
        return f"Circle(({self.center[0]:g}, {self.center[1]:g}), radius={self.radius:g})"


@register_obstacle
class Segment(_Chain):
    """A straight segment from ``start`` to ``end`` (m); a linear obstacle of the paper's experiment.

    A zero-length segment behaves as a :class:`Point`.
    """

    kind = "segment"
    Spec = tuple[XY, XY]

    @classmethod
    def from_spec(cls, spec: tuple[Any, Any]) -> Segment:
        return cls(*spec)

    def __init__(self, start: ArrayLike, end: ArrayLike) -> None:
        a = v.point(start, "Segment.start", TaskDefinitionError)
        b = v.point(end, "Segment.end", TaskDefinitionError)
        super().__init__(np.stack([a, b]), closed=False)

    def __repr__(self) -> str:
        (x0, y0), (x1, y1) = self._pts
        return f"Segment(({x0:g}, {y0:g}), ({x1:g}, {y1:g}))"


def _vertex_array(vertices: ArrayLike, name: str, minimum: int) -> FloatArray:
    arr = v.as_float_array(vertices, name, TaskDefinitionError)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < minimum:
        raise TaskDefinitionError(name, f"an array of shape (k, 2) with k >= {minimum} vertices",
                                  v.describe(arr))
    return np.array(v.finite(arr, name, TaskDefinitionError))


@register_obstacle
class Polyline(_Chain):
    """An open chain of segments through ``vertices`` (k >= 2, m): distance to the closest edge."""

    kind = "polyline"
    Spec = Annotated[list[XY], Field(min_length=2)]

    @classmethod
    def from_spec(cls, spec: list[Any]) -> Polyline:
        return cls(spec)

    def __init__(self, vertices: ArrayLike) -> None:
        super().__init__(_vertex_array(vertices, "Polyline.vertices", 2), closed=False)

    def __repr__(self) -> str:
        return f"Polyline({len(self._pts)} vertices)"


@register_obstacle
class Polygon(_Chain):
    """A solid simple polygon with ``vertices`` (k >= 3, either orientation, m).

    σ_o is the distance to the boundary, negative inside, so a robot inside is pushed out along the
    shortest way; r̂ points out of the polygon.
    """

    solid = True
    kind = "polygon"
    Spec = Annotated[list[XY], Field(min_length=3)]

    @classmethod
    def from_spec(cls, spec: list[Any]) -> Polygon:
        return cls(spec)

    def __init__(self, vertices: ArrayLike) -> None:
        pts = _vertex_array(vertices, "Polygon.vertices", 3)
        x, y = pts[:, 0], pts[:, 1]
        area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        if abs(area2) <= _TINY:
            raise TaskDefinitionError("Polygon.vertices", "a polygon of non-zero area",
                                      v.describe(pts))
        super().__init__(pts, closed=True)
        if area2 > 0:   # counter-clockwise: the left normal points inwards
            self._edge_normals = -self._edge_normals

    def contains(self, p: FloatArray) -> NDArray[np.bool_]:
        """Strictly-inside test (even–odd rule) for points (k, 2)."""
        a, b = self._a, self._b
        py = p[:, 1:2]
        crosses = (a[None, :, 1] > py) != (b[None, :, 1] > py)          # (k, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
                b[None, :, 1] - a[None, :, 1])
        hits = crosses & (p[:, 0:1] < x_at)
        inside: NDArray[np.bool_] = (np.count_nonzero(hits, axis=1) % 2) == 1
        return inside

    def distance(self, p: FloatArray) -> ObstacleDistance:
        closest, dist, edge = self._boundary(p)
        inside = self.contains(p)
        outward = self._edge_normals[edge]
        normal = _unit_or(p - closest, dist, outward)
        normal[inside] = -normal[inside]
        # on the boundary (dist ~ 0) the sign test is fragile; the edge's outward normal is exact
        on_edge = dist <= _TINY
        normal[on_edge] = outward[on_edge]
        return ObstacleDistance(np.where(inside, -dist, dist), normal, closest)

    def __repr__(self) -> str:
        return f"Polygon({len(self._pts)} vertices)"


class Packed(NamedTuple):
    """Obstacles packed into flat arrays for the compiled kernels (see ``_kernels.py``).

    ``shapes[k] = [kind, first edge, end edge]`` with kind 0 point, 1 circle, 2 open chain,
    3 polygon; ``params[k] = [cx, cy, radius, xmin, ymin, xmax, ymax]`` (centre, radius and the
    bounding box that lets the kernel skip far obstacles); ``edges[e] = [ax, ay, bx, by, nx, ny]``.
    """

    shapes: NDArray[np.intp]
    params: FloatArray
    edges: FloatArray


def pack(obstacles: tuple[Obstacle, ...]) -> Packed | None:
    """Pack the built-in obstacle types; ``None`` if any is another type (the numpy path then, with a
    :class:`~nsbcontrol.errors.PerformanceWarning` naming it)."""
    shapes: list[tuple[int, int, int]] = []
    params: list[tuple[float, ...]] = []
    edges: list[FloatArray] = []
    count = 0
    for ob in obstacles:
        if type(ob) is Point:
            shapes.append((0, count, count))
            params.append((*ob.position, 0.0, *ob.position, *ob.position))
        elif type(ob) is Circle:
            shapes.append((1, count, count))
            r = ob.radius
            params.append((*ob.center, r, *(ob.center - r), *(ob.center + r)))
        elif type(ob) in (Segment, Polyline, Polygon) and isinstance(ob, _Chain):
            k = len(ob._a)
            shapes.append((3 if isinstance(ob, Polygon) else 2, count, count + k))
            params.append((0.0, 0.0, 0.0, *ob.vertices.min(axis=0), *ob.vertices.max(axis=0)))
            edges.append(np.hstack([ob._a, ob._b, ob._edge_normals]))
            count += k
        else:
            warnings.warn(f"obstacle {ob!r} ({type(ob).__name__}) is not a shape the compiled kernels "
                          "know: every obstacle of this task runs on the numpy path (about 8x slower)",
                          PerformanceWarning, stacklevel=3)
            return None
    return Packed(np.array(shapes, dtype=np.intp).reshape(-1, 3),
                  np.array(params, dtype=np.float64).reshape(-1, 7),
                  np.ascontiguousarray(np.concatenate(edges) if edges else np.zeros((1, 6))))


class ObstacleField:
    """A fixed set of obstacles queried together, on the compiled kernel when every one is a
    built-in shape (else on each obstacle's numpy :meth:`~Obstacle.distance`, with a
    :class:`~nsbcontrol.errors.PerformanceWarning` from :func:`pack`)."""

    def __init__(self, obstacles: Sequence[Obstacle] = ()) -> None:
        self.obstacles = tuple(obstacles)
        self.packed = pack(self.obstacles) if self.obstacles else None

    def __len__(self) -> int:
        return len(self.obstacles)

    def distances(self, points: FloatArray) -> FloatArray:
        """Signed distance (P, m) of every point (P, 2) to every obstacle, m."""
        q = v.kernel_array(points).reshape(-1, 2)
        if not self.obstacles:
            return np.zeros((len(q), 0))
        pk = self.packed
        if pk is not None:
            out: FloatArray = _kernels.distances(q, pk.shapes, pk.params, pk.edges)
            return out
        return np.stack([ob.distance(q).distance for ob in self.obstacles], axis=1)

    def distances_normals(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Signed distance (P, m) and outward unit normal (P, m, 2) of every point to every obstacle."""
        q = v.kernel_array(points).reshape(-1, 2)
        if not self.obstacles:
            return np.zeros((len(q), 0)), np.zeros((len(q), 0, 2))
        pk = self.packed
        if pk is not None:
            dist, nrm = _kernels.distances_normals(q, pk.shapes, pk.params, pk.edges)
            return dist, nrm
        found = [ob.distance(q) for ob in self.obstacles]
        return (np.stack([f.distance for f in found], axis=1),
                np.stack([f.normal for f in found], axis=1))
