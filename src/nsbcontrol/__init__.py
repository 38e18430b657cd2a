"""nsbcontrol: Null-Space-based Behavioral (NSB) control of multi-robot teams.

Public API: :func:`nsb_velocity`, :func:`compose`, the :mod:`~nsbcontrol.tasks`,
:mod:`~nsbcontrol.obstacles` and :mod:`~nsbcontrol.formations` modules, :func:`load_mission` and
:func:`simulate`, :func:`study` (Monte Carlo studies on Dask), :class:`Controller` and :class:`World`
(the controller and the simulator for a loop of your own), the registries and the errors.
"""

import importlib
import sys
import types
from typing import TYPE_CHECKING

from .errors import ArgumentError, CompositionError, MissionError, NSBError, RobotIOError, TaskDefinitionError
from .version import __version__

if TYPE_CHECKING:       # what a type checker sees; at run time they load on first use (below)
    from . import formations, obstacles, tasks
    from .compose import CompositionResult, LevelReport, compose, nsb_velocity
    from .control.own_loop import Controller
    from .linalg import Damping
    from .mission import Mission, load_mission
    from .sim import simulate
    from .sim.world import World
    from .studies import StudyResult, study

#: The public names and the modules they live in, imported when first asked for: a command pays
#: only for what it uses (``nsb validate`` needs neither the studies nor the own-loop controller).
_LAZY = {
    "formations": ".formations", "obstacles": ".obstacles", "tasks": ".tasks",
    "CompositionResult": ".compose", "LevelReport": ".compose", "compose": ".compose",
    "nsb_velocity": ".compose", "Controller": ".control.own_loop", "Damping": ".linalg",
    "Mission": ".mission", "load_mission": ".mission", "simulate": ".sim", "World": ".sim.world",
    "StudyResult": ".studies", "study": ".studies",
}
_MODULES = frozenset({"formations", "obstacles", "tasks"})


def __getattr__(name: str) -> object:
    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(where, __name__)
    value = module if name in _MODULES else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """The package's module: importing its submodule ``compose`` (which the library does) binds
    the function of that name, as ``from .compose import compose`` did, not the module."""

    def __setattr__(self, name: str, value: object) -> None:
        if name == "compose" and isinstance(value, types.ModuleType):
            value = value.compose
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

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
