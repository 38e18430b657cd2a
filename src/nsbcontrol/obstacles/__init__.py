"""Static obstacles, one shape a module: vectorised distance, unit normal and closest point at once.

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
