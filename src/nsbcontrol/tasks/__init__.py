"""NSB tasks: the paper's three (section III), and the platoon, escort, flocking and region tasks after it."""

from .barycenter import Barycenter
from .base import ActiveObstacle, DenseLevel, Desired, FoldOp, Level, LevelDetails, Target, Task, TaskContext
from .escort import Escort
from .flocking import Cohesion, Migration
from .heading import HeadingSector
from .keep_in import KeepIn
from .obstacle_avoidance import ObstacleAvoidance
from .rigid_formation import RigidFormation
from .set_based import Arena, SetBasedTask
from .variance import SpreadLimit, Variance

__all__ = [
                   "ActiveObstacle",
                   "Arena",
                   "Barycenter",
                   "Cohesion",
                   "DenseLevel",
                   "Desired",
                   "Escort",
                   "FoldOp",
                   "HeadingSector",
                   "KeepIn",
                   "Level",
                   "LevelDetails",
                   "Migration",
                   "ObstacleAvoidance",
                   "RigidFormation",
                   "SetBasedTask",
                   "SpreadLimit",
                   "Target",
                   "Task",
                   "TaskContext",
                   "Variance",
]
