"""A command's imports: no garbage collection while they run, and none of those objects after.

Python's cyclic garbage collector runs every 700 new container objects. Importing what a command
needs (pydantic's mission schema, numpy, numba and its hundreds of modules, matplotlib) makes
hundreds of thousands that live as long as the process, so it ran hundreds of times over them for
nothing: about a sixth of ``nsb validate`` and of ``nsb run paper --no-report``. :func:`importing`
holds the collector off for a block of imports, then freezes what exists (``gc.freeze``: later
collections never look at it again). The few hundred garbage objects among those frozen stay:
collecting them once would cost more than they weigh.

That is the whole process's collector, so :func:`importing` acts only in a process nsbcontrol
owns (:func:`own`: the ``nsb`` command and ``python -m nsbcontrol``, the figure helper); in a
program, a notebook or a test that imports the library it does nothing. The ``nsb`` console
script also ends without Python's teardown (:func:`leave`).
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import os
import sys
import threading
from collections.abc import Iterator
from typing import NoReturn

_OWN = [False]


def own() -> None:
    """Make :func:`importing` act in this process: call it first thing in a process of nsbcontrol's own."""
    _OWN[0] = True


@contextlib.contextmanager
def importing() -> Iterator[None]:
    """In a process of nsbcontrol's own (:func:`own`): within the block, no cyclic garbage
    collection; after it, the objects that exist are left out of later collections (collection
    stays off when it was off before). Elsewhere nothing."""
    if not _OWN[0]:
        yield
        return
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was:
            gc.enable()


def leave(code: str | int | None = 0) -> NoReturn:
    """End the process as ``sys.exit(code)`` would, without Python's teardown of every module and
    object (a tenth of a second once numba is loaded, in a command that takes one or two): the
    ``atexit`` handlers run and the standard streams are flushed, then ``os._exit``. While another
    thread that Python would wait for is alive, the normal way instead."""
    others = [t for t in threading.enumerate() if t is not threading.main_thread() and not t.daemon]
    run_exitfuncs = getattr(atexit, "_run_exitfuncs", None)
    if others or run_exitfuncs is None:
        sys.exit(code)
    if code is None:
        status = 0
    elif isinstance(code, int):
        status = code
    else:                   # a message, as sys.exit prints one
        print(code, file=sys.stderr)
        status = 1
    run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):     # a closed pipe: Python's own exit says 120 then
            status = status or 120
    os._exit(status)
