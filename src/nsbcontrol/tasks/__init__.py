"""NSB tasks: the paper's three (section III) on one base class that users can extend."""

from .barycenter import Barycenter
from .base import ActiveObstacle, DenseLevel, Desired, Level, LevelDetails, Target, Task, TaskContext
from .obstacle_avoidance import ObstacleAvoidance
from .rigid_formation import RigidFormation

__all__ = [
    "ActiveObstacle",
    "Barycenter",
    "DenseLevel",
    "Desired",
    "Level",
    "LevelDetails",
    "ObstacleAvoidance",
    "RigidFormation",
    "Target",
    "Task",
    "TaskContext",
]
