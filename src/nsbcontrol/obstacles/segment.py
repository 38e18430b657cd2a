"""A straight segment: the linear obstacle of the paper's experiment."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate as v
from ..errors import TaskDefinitionError
from ..registry import register_obstacle
from ..spec import XY
from .chain import Chain


@register_obstacle
class Segment(Chain):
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
