"""A command's start-up: no garbage collection while it imports, and none of those objects after.

Python's cyclic garbage collector runs every 700 new container objects. Importing what a command
needs (pydantic's mission schema, numpy, numba, matplotlib) makes hundreds of thousands that live
as long as the process, so it ran hundreds of times over them for nothing: about a sixth of
``nsb validate`` and of ``nsb run paper --no-report``. :func:`importing` holds the collector off
for a block of imports, then freezes what exists (``gc.freeze``: later collections never look at
it again). The few hundred garbage objects among those frozen stay: collecting them once would
cost more than they weigh.

It changes the whole process, so the library never calls it on import: the ``nsb`` command (and
``python -m nsbcontrol``) and the figure helper do, at their start.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def importing() -> Iterator[None]:
    """Within the block, no cyclic garbage collection; after it, the objects that exist are left
    out of later collections (collection stays off when it was off before)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if was:
            gc.enable()

