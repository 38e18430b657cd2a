"""An open chain of segments."""

from __future__ import annotations

from typing import Annotated, Any

from numpy.typing import ArrayLike
from pydantic import Field

from ..registry import register_obstacle
from ..spec import XY
from .base import vertex_array
from .chain import Chain


@register_obstacle
class Polyline(Chain):
    """An open chain of segments through ``vertices`` (k >= 2, m): distance to the closest edge."""

    kind = "polyline"
    Spec = Annotated[list[XY], Field(min_length=2)]

    @classmethod
    def from_spec(cls, spec: list[Any]) -> Polyline:
        return cls(spec)

    def __init__(self, vertices: ArrayLike) -> None:
        super().__init__(vertex_array(vertices, "Polyline.vertices", 2), closed=False)

    def __repr__(self) -> str:
        return f"Polyline({len(self._pts)} vertices)"
