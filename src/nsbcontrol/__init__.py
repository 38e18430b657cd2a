"""nsbcontrol: Null-Space-based Behavioral (NSB) control of multi-robot teams.

Public API: :func:`nsb_velocity`, :func:`compose`, the :mod:`~nsbcontrol.tasks`,
:mod:`~nsbcontrol.obstacles` and :mod:`~nsbcontrol.formations` modules, :func:`load_mission` and
:func:`simulate`, :func:`study` (Monte Carlo studies on Dask), :class:`Controller` and :class:`World`
(the controller and the simulator for a loop of your own), the registries and the errors.
"""

from . import formations, obstacles, tasks
from .compose import CompositionResult, LevelReport, compose, nsb_velocity
from .control.own_loop import Controller
from .errors import ArgumentError, CompositionError, MissionError, NSBError, RobotIOError, TaskDefinitionError
from .linalg import Damping
from .mission import Mission, load_mission
from .sim import simulate
from .sim.world import World
from .studies import StudyResult, study
from .version import __version__

__all__ = [
    "ArgumentError",
    "CompositionError",
    "CompositionResult",
    "Controller",
    "Damping",
    "LevelReport",
    "Mission",
    "MissionError",
    "NSBError",
    "RobotIOError",
    "StudyResult",
    "TaskDefinitionError",
    "World",
    "__version__",
    "compose",
    "formations",
    "load_mission",
    "nsb_velocity",
    "obstacles",
    "simulate",
    "study",
    "tasks",
]
