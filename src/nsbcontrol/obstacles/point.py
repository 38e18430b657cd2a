"""A dot-like obstacle (section III-C): σ_o = ‖p − p_o‖."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate as v
from ..errors import TaskDefinitionError
from ..registry import register_obstacle
from ..spec import XY
from .base import _PLUS_X, POINT, FloatArray, KernelShape, Obstacle, ObstacleDistance, Outline, _unit_or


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

    def outline(self) -> Outline:
        return Outline(self.position[None, :], 0.0, False)

    def kernel_shape(self) -> KernelShape:
        x, y = self.position
        return KernelShape(POINT, (x, y, 0.0, x, y, x, y))

    def distance(self, p: FloatArray) -> ObstacleDistance:
        diff = p - self.position
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        closest = np.broadcast_to(self.position, p.shape).copy()
        return ObstacleDistance(dist, _unit_or(diff, dist, np.tile(_PLUS_X, (len(p), 1))), closest)

    def __repr__(self) -> str:
        return f"Point(({self.position[0]:g}, {self.position[1]:g}))"
