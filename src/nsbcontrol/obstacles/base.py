"""The obstacle contract: vectorised distance, unit normal and closest point, an outline, a compiled form.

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

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as v
from ..errors import TaskDefinitionError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_TINY = 1e-12
_PLUS_X = np.array([1.0, 0.0])


class ObstacleDistance(NamedTuple):
    """Distances (k,), unit normals r̂ (k, 2) and closest points p_o (k, 2)."""

    distance: FloatArray
    normal: FloatArray
    closest: FloatArray


class Outline(NamedTuple):
    """A shape as drawings and exports see it (m): a disc of ``radius`` around ``points[0]`` when
    ``radius`` is not None (0 for a dot), else the chain through ``points`` (k, 2), closed and
    filled when ``solid``."""

    points: FloatArray
    radius: float | None
    solid: bool


class KernelShape(NamedTuple):
    """A shape as the compiled kernels measure it: ``code`` (:data:`POINT`, :data:`CIRCLE`,
    :data:`CHAIN` open, :data:`POLYGON` closed), ``params`` = (cx, cy, radius, x_min, y_min,
    x_max, y_max) — the centre and radius of a point or disc, and the bounding box that lets a
    kernel skip far obstacles — and a chain's ``edges`` (k, 6): [ax, ay, bx, by, nx, ny], n the
    edge's left (a polygon's outward) unit normal."""

    code: int
    params: tuple[float, ...]
    edges: FloatArray | None = None


#: The codes of :attr:`KernelShape.code`, as the kernels know them.
POINT, CIRCLE, CHAIN, POLYGON = 0, 1, 2, 3


class Obstacle(ABC):
    """A static obstacle; subclasses implement :meth:`distance` vectorised over points.

    To use a new shape in mission files, give it ``kind`` (its key), ``Spec`` (the type of its
    value, validated by pydantic) and ``from_spec(spec)``, and register it
    (:func:`nsbcontrol.registry.register_obstacle` or the ``nsbcontrol.obstacles`` entry point).
    A shape draws itself through :meth:`outline`; one that gives :meth:`kernel_shape` runs on the
    compiled kernels, the others on the numpy path (a :class:`PerformanceWarning` says so).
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

    def outline(self) -> Outline:
        """The shape as the figures, the report, MCAP and the baselines draw or grow it; by
        default the chain through :attr:`vertices`, filled when the obstacle is solid."""
        return Outline(self.vertices, None, self.solid)

    def bounds(self) -> FloatArray:
        """The corners (2, 2) of the smallest box that holds the shape, m: lower left, upper right."""
        o = self.outline()
        r = o.radius or 0.0
        pts = np.asarray(o.points, dtype=np.float64).reshape(-1, 2)
        return np.vstack([pts.min(axis=0) - r, pts.max(axis=0) + r])

    def kernel_shape(self) -> KernelShape | None:
        """The shape as the compiled kernels measure it, or None (default: the numpy path,
        :meth:`distance`, with a :class:`~nsbcontrol.errors.PerformanceWarning`)."""
        return None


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


def vertex_array(vertices: ArrayLike, name: str, minimum: int) -> FloatArray:
    arr = v.as_float_array(vertices, name, TaskDefinitionError)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < minimum:
        raise TaskDefinitionError(name, f"an array of shape (k, 2) with k >= {minimum} vertices",
                                  v.describe(arr))
    return np.array(v.finite(arr, name, TaskDefinitionError))
