"""NSB tasks: the paper's three (section III), set-based tasks, on one base class that users can extend."""

from .barycenter import Barycenter
from .base import ActiveObstacle, DenseLevel, Desired, FoldOp, Level, LevelDetails, Target, Task, TaskContext
from .obstacle_avoidance import ObstacleAvoidance
from .rigid_formation import RigidFormation
from .set_based import Arena, SetBasedTask

__all__ = [
                   "ActiveObstacle",
                   "Arena",
                   "Barycenter",
                   "DenseLevel",
                   "Desired",
                   "FoldOp",
                   "Level",
                   "LevelDetails",
                   "ObstacleAvoidance",
                   "RigidFormation",
                   "SetBasedTask",
                   "Target",
                   "Task",
                   "TaskContext",
]
