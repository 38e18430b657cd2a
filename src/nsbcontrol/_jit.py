"""numba's ``njit`` and ``prange``, imported at the first kernel call rather than with the package.

Importing numba takes a fifth of a second, and most ``nsb`` commands (``validate``, ``report``,
``examples``, ``--help``) call no kernel. A kernel module decorates its functions with this
module's :func:`njit` and loops over this module's :data:`prange`; each function stays a
:class:`Deferred` until a kernel is first called or inspected. Then :func:`load` imports numba,
makes every deferred function a numba dispatcher (with the options it was decorated with, so its
cache is numba's own, beside its file) and puts the dispatchers, and numba's ``prange``, in the
place of the stand-ins in every module that holds them: a kernel calling another finds a
dispatcher when numba compiles it, as it would with numba imported from the start.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable
from typing import Any

#: The stand-in for numba's ``prange`` until numba is imported (a kernel read as Python loops so).
prange: Any = range

_deferred: list[Deferred] = []
_modules: set[str] = set()
_loaded: list[bool] = [False]
_lock = threading.Lock()


class Deferred:
    """A kernel numba has not been imported for yet: called or inspected, it loads them all."""

    def __init__(self, py_func: Callable[..., Any], options: dict[str, Any]) -> None:
        functools.update_wrapper(self, py_func)     # its name and docstring, as numba's has
        self.py_func = py_func
        self.options = options
        self._real: Any = None

    def _dispatcher(self) -> Any:
        load()
        return self._real

    def __call__(self, *args: Any) -> Any:
        return self._dispatcher()(*args)

    def __getattr__(self, name: str) -> Any:       # signatures, overloads, _cache, …
        return getattr(self._dispatcher(), name)

    def __repr__(self) -> str:
        return f"<deferred kernel {self.__qualname__}>"


def njit(*args: Any, **options: Any) -> Any:
    """``numba.njit``, deferred: ``@njit`` or ``@njit(cache=True, …)`` (numba's own once loaded)."""
    def deferred(func: Callable[..., Any]) -> Any:
        if _loaded[0]:
            import numba

            return numba.njit(**options)(func)
        d = Deferred(func, options)
        _deferred.append(d)
        _modules.add(func.__module__)
        return d

    if args and callable(args[0]) and not options:
        return deferred(args[0])
    return deferred


def loaded() -> bool:
    """Whether numba has been imported for the kernels (a kernel was called or inspected)."""
    return _loaded[0]


def load() -> None:
    """Import numba and make every deferred kernel a dispatcher, in every module that holds one."""
    with _lock:
        if not _loaded[0]:
            _load()


def _load() -> None:
    import numba

    global prange
    for d in _deferred:
        d._real = numba.njit(**d.options)(d.py_func)
    prange = numba.prange
    _loaded[0] = True
    for name in _modules:
        module = sys.modules.get(name)
        if module is None:
            continue
        space = vars(module)
        for key, value in list(space.items()):
            if isinstance(value, Deferred):
                space[key] = value._real
            elif value is range and key == "prange":
                space[key] = numba.prange


def ready() -> None:
    """:func:`load`, and numba's CPU target made ready now: its hundreds of implementation modules,
    which the first kernel call would import (a command that will call kernels does it inside
    :func:`nsbcontrol.startup.importing`). With a numba whose internals differ, only :func:`load`."""
    load()
    try:
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()
    except Exception:       # pragma: no cover - a numba whose internals moved: its first call does it
        pass
