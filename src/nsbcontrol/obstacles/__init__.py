"""Static obstacles, one shape a module: point, circle, segment, polyline, polygon.

The contract (distance, normal and closest point, vectorised over points; an outline; a compiled
form) is :class:`~nsbcontrol.obstacles.base.Obstacle`'s; :class:`ObstacleField` queries many at once.
"""

# isort: skip_file
# the shapes register in this order, which the mission reference and error messages list
from .base import KernelShape, Obstacle, ObstacleDistance, Outline
from .chain import Chain
from .point import Point
from .circle import Circle, CircleSpec
from .segment import Segment
from .polyline import Polyline
from .polygon import Polygon
from .field import ObstacleField, Packed, kernel_shape, pack

__all__ = ["Chain", "Circle", "CircleSpec", "KernelShape", "Obstacle", "ObstacleDistance", "ObstacleField",
           "Outline", "Packed", "Point", "Polygon", "Polyline", "Segment", "kernel_shape", "pack"]
