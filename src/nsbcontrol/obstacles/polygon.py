"""A solid simple polygon: σ_o is the distance to its boundary, negative inside."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from .. import _validate as v
from ..errors import TaskDefinitionError
from ..registry import register_obstacle
from ..spec import XY
from .base import _TINY, FloatArray, KernelShape, ObstacleDistance, _unit_or, vertex_array
from .chain import Chain


@register_obstacle
class Polygon(Chain):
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
        pts = vertex_array(vertices, "Polygon.vertices", 3)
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

    def kernel_shape(self) -> KernelShape:
        return super().kernel_shape()     # the kernels measure the inside as this distance does

    def __repr__(self) -> str:
        return f"Polygon({len(self._pts)} vertices)"
