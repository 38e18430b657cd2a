"""A solid disc: σ_o is the distance to its rim, negative inside."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field

from .. import _validate as v
from ..errors import TaskDefinitionError
from ..registry import register_obstacle
from ..spec import XY, Positive, Strict
from .base import _PLUS_X, CIRCLE, FloatArray, KernelShape, Obstacle, ObstacleDistance, Outline, _unit_or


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

    def outline(self) -> Outline:
        return Outline(self.center[None, :], self.radius, True)

    def kernel_shape(self) -> KernelShape:
        (x, y), r = self.center, self.radius
        return KernelShape(CIRCLE, (x, y, r, x - r, y - r, x + r, y + r))

    def distance(self, p: FloatArray) -> ObstacleDistance:
        diff = p - self.center
        r = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        normal = _unit_or(diff, r, np.tile(_PLUS_X, (len(p), 1)))
        return ObstacleDistance(r - self.radius, normal, self.center + self.radius * normal)

    def __repr__(self) -> str:
        return f"Circle(({self.center[0]:g}, {self.center[1]:g}), radius={self.radius:g})"
