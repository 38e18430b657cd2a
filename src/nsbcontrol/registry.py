"""Registries from the names in mission files to the classes that implement them; plug-ins by entry point.

There is one registry per extensible part: tasks, obstacle shapes, robot models, composition
schemes and controller schemes. A class (or function) registers itself with its name, the pydantic spec of its
mission-file entry and how it is built from that spec, so adding a kind is one file::

    from nsbcontrol.registry import TASKS

    @TASKS.register
    class LeaderX(Task):
        kind = "leader_x"
        Spec = LeaderXSpec                 # a pydantic model (or any type pydantic validates)

        @classmethod
        def from_spec(cls, spec, ctx): ...

Third-party packages register without being imported by the user: an entry point in the group
``nsbcontrol.tasks`` (``nsbcontrol.obstacles``, ``nsbcontrol.robots``, ``nsbcontrol.composers``,
``nsbcontrol.schemes``) names
a module (imported, so its ``register`` calls run) or an object (registered under the entry
point's name).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import pkgutil
import sys
import types
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any, Generic, TypeVar

from .errors import NSBError, RegistryError

__all__ = ["COMPOSERS", "LAYOUTS", "OBSTACLES", "ROBOTS", "SCHEMES", "TASKS", "Entry", "Registry",
           "RegistryError", "load_plugin", "register_composer", "register_layout", "register_obstacle",
           "register_robot", "register_scheme", "register_task"]

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One registered kind: its mission-file name, the type its entry is validated as, the builder
    (``build(spec, context) -> object``), the object registered and a one-line description."""

    name: str
    spec: Any
    build: Callable[..., T]
    target: Any
    description: str


def _same_definition(a: Any, b: Any) -> bool:
    """The same object, or the same definition executed again (a module or notebook cell re-run)."""
    return a is b or (getattr(a, "__qualname__", None) is not None
                      and getattr(a, "__qualname__", None) == getattr(b, "__qualname__", None)
                      and getattr(a, "__module__", None) == getattr(b, "__module__", None))


def _first_line(obj: Any) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip()
    return " ".join(doc.split("\n\n")[0].split())


class _Installed:
    """The installed distributions' entry points, read once for every registry's group: one read
    costs as much as selecting one group did (a command's five registries read them five times)."""

    def __init__(self) -> None:
        self._found: Any = None     # EntryPoints (SelectableGroups before Python 3.12): .select()

    def group(self, group: str, fresh: bool) -> list[EntryPoint]:
        """The entry points of ``group``, read again when ``fresh`` (or never read yet)."""
        if fresh or self._found is None:
            self._found = entry_points()
        return list(self._found.select(group=group))


_INSTALLED = _Installed()


class Registry(Generic[T]):
    """Names → :class:`Entry`; built-ins are imported on first use, plug-ins found by entry point."""

    def __init__(self, what: str, group: str, builtins: tuple[str, ...]) -> None:
        """``builtins``: the modules (or packages, every module of which) that register the
        built-in kinds, imported on first use."""
        self.what = what
        self.group = group
        self._builtins = builtins
        self._entries: dict[str, Entry[T]] = {}
        self._loaded = False
        self._seen_plugins: set[str] = set()

    # -- registering -----------------------------------------------------------------------------
    def add(self, name: str, spec: Any, build: Callable[..., T], target: Any = None,
            description: str | None = None, replace: bool = False) -> Entry[T]:
        """Register ``name``; a second registration of a name raises unless ``replace``."""
        if not isinstance(name, str) or not name.isidentifier():
            raise RegistryError(f"{self.what} name: expected an identifier, got {name!r}")
        old = self._entries.get(name)
        if old is not None and not replace and not _same_definition(old.target, target):
            raise RegistryError(f"{self.what} {name!r} is registered already (by {old.target!r}); "
                                "pass replace=True to override it")
        entry = Entry(name, spec, build, target, description if description is not None
                      else _first_line(target if target is not None else build))
        self._entries[name] = entry
        return entry

    def remove(self, name: str) -> None:
        """Unregister ``name`` (a plug-in's test cleaning up after itself)."""
        self._ensure()
        if self._entries.pop(name, None) is None:
            raise RegistryError(self.unknown(name))

    def register(self, cls: Any) -> Any:
        """Class decorator: register ``cls`` under ``cls.kind`` with ``cls.Spec`` and ``cls.from_spec``."""
        for attr in ("kind", "Spec", "from_spec"):
            if not hasattr(cls, attr):
                raise RegistryError(f"{self.what} {cls!r}: a registered class needs {attr!r} "
                                    "(its mission-file name, spec and builder)")
        self.add(cls.kind, cls.Spec, cls.from_spec, cls)
        return cls

    # -- looking up ------------------------------------------------------------------------------
    def _ensure(self) -> None:
        if not self._loaded:
            self._loaded = True
            for name in self._builtins:
                module = importlib.import_module(name)
                # a package's every module registers its kinds: a built-in is its module alone
                for info in pkgutil.iter_modules(getattr(module, "__path__", ())):
                    importlib.import_module(f"{name}.{info.name}")
            self._load_plugins(fresh=False)

    def load_plugins(self) -> None:
        """Load the entry points of this registry's group not loaded yet (the installed
        distributions read again)."""
        self._load_plugins(fresh=True)

    def _load_plugins(self, fresh: bool) -> None:
        for ep in _INSTALLED.group(self.group, fresh):
            key = f"{ep.name}={ep.value}"
            if key in self._seen_plugins:
                continue
            self._seen_plugins.add(key)
            try:
                obj = ep.load()
            except Exception as exc:  # a broken plug-in must say which one it is
                raise RegistryError(f"plug-in {ep.name!r} ({ep.value}) of {self.group}: cannot be "
                                    f"loaded: {type(exc).__name__}: {exc}") from None
            if hasattr(obj, "from_spec") and hasattr(obj, "Spec") and ep.name not in self._entries:
                self.add(ep.name, obj.Spec, obj.from_spec, obj)

    def names(self) -> list[str]:
        self._ensure()
        return list(self._entries)

    def __contains__(self, name: object) -> bool:
        self._ensure()
        return name in self._entries

    def __iter__(self) -> Iterator[Entry[T]]:
        self._ensure()
        return iter(list(self._entries.values()))

    def get(self, name: str) -> Entry[T]:
        """The entry of ``name``; an unknown name lists the known ones (after a new plug-in scan)."""
        self._ensure()
        if name not in self._entries:
            self.load_plugins()
        if name not in self._entries:
            raise RegistryError(self.unknown(name))
        return self._entries[name]

    def unknown(self, name: str) -> str:
        """The message for an unknown name: did-you-mean and the known names."""
        known = self.names()
        hint = difflib.get_close_matches(str(name), known, n=1)
        return (f"unknown {self.what} {name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
                + f" (known: {', '.join(known)})")


#: NSB tasks (``tasks:`` entries of a mission file).
TASKS: Registry[Any] = Registry("task", "nsbcontrol.tasks", ("nsbcontrol.tasks",))
#: Obstacle shapes (``obstacles:`` entries).
OBSTACLES: Registry[Any] = Registry("obstacle shape", "nsbcontrol.obstacles", ("nsbcontrol.obstacles",))
#: Robot models (``robots.model``).
ROBOTS: Registry[Any] = Registry("robot model", "nsbcontrol.robots", ("nsbcontrol.robots",))
#: Composition schemes of the NSB law (``controller.composition``).
COMPOSERS: Registry[Any] = Registry("composition", "nsbcontrol.composers", ("nsbcontrol.compose",))
#: Layout families: obstacles drawn from each run's seed (``layout:`` entries).
LAYOUTS: Registry[Any] = Registry("layout family", "nsbcontrol.layouts", ("nsbcontrol.mission.layouts",))
#: Controller schemes: NSB and the baselines it is compared with (``controller.scheme``).
SCHEMES: Registry[Any] = Registry("controller scheme", "nsbcontrol.schemes", ("nsbcontrol.schemes",))


def register_task(cls: Any) -> Any:
    """Register a :class:`~nsbcontrol.tasks.Task` subclass for mission files (class decorator)."""
    return TASKS.register(cls)


def register_obstacle(cls: Any) -> Any:
    """Register an :class:`~nsbcontrol.obstacles.Obstacle` subclass for mission files."""
    return OBSTACLES.register(cls)


def register_robot(cls: Any) -> Any:
    """Register a robot model for mission files (``kind``, ``Spec`` of its overrides, ``from_spec``)."""
    return ROBOTS.register(cls)


def register_layout(cls: Any) -> Any:
    """Register a layout family (``kind``, ``Spec``, ``from_spec`` and ``generate(spec, rng)``
    returning obstacle entries) for mission files' ``layout:``."""
    return LAYOUTS.register(cls)


def register_composer(name: str, description: str | None = None) -> Callable[[F], F]:
    """Register a composition scheme of the NSB law under ``name`` (function decorator):
    ``fn(stack, p, t, damping, path, report) -> Composed``, chosen by ``compose(..., composition=name)``
    and ``controller.composition`` in mission files."""

    def deco(fn: F) -> F:
        COMPOSERS.add(name, None, fn, fn, description)
        return fn

    return deco


def register_scheme(cls: Any) -> Any:
    """Register a controller scheme (a :class:`~nsbcontrol.schemes.Scheme` subclass: a baseline beside
    NSB) for mission files (``controller.scheme``; class decorator)."""
    return SCHEMES.register(cls)


def load_plugin(ref: str) -> types.ModuleType:
    """Import a plug-in so its ``register`` calls run: a module name (``mypkg.tasks``) or a ``.py``
    file (imported once, as ``nsbcontrol_plugin_<stem>``); returns the module."""
    path = Path(ref)
    try:
        if path.suffix == ".py":
            if not path.is_file():
                raise RegistryError(f"plug-in {ref}: no such file")
            name = f"nsbcontrol_plugin_{path.stem}"
            if name in sys.modules:
                return sys.modules[name]
            spec = importlib.util.spec_from_file_location(name, path)
            if spec is None or spec.loader is None:
                raise RegistryError(f"plug-in {ref}: not a Python module")
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module
        return importlib.import_module(ref)
    except NSBError:
        raise
    except SystemExit as exc:   # a script, not a plug-in: it must not end the caller
        raise RegistryError(f"plug-in {ref}: cannot be loaded: it exits (sys.exit({exc.code!r})) when "
                            "imported") from None
    except Exception as exc:  # the plug-in's own failure, named
        raise RegistryError(f"plug-in {ref}: cannot be loaded: {type(exc).__name__}: {exc}") from None
