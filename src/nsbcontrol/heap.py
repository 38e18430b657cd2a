"""Keep freed memory in the heap, so that large steps do not fault in fresh pages at every call.

A control step of a large team allocates megabytes of temporaries (the cell grids, the barrier's
rows, the command check's paths) and frees them again; glibc hands that memory back to the system
as soon as it is freed, and the next step pays the kernel for zeroing it page by page. On this
project's 2-core bench machine that was a third of ``nsb_velocity`` at 10⁵ robots until its fold
stopped allocating the candidates, and it is about a sixth of the 10 000-robot simulation
(``bench/`` measures both ways, ``--default-heap``).

:func:`keep_heap` asks glibc to serve blocks of up to ``pad`` bytes from its heap rather than
from fresh mappings, and to keep up to twice that of freed memory in the heap
(``mallopt(M_MMAP_THRESHOLD, M_TRIM_THRESHOLD, M_TOP_PAD)``; set explicitly, so that the result does
not depend on what the process allocated before). It changes the allocator of the whole process,
so the library never calls it on import: the ``nsb`` command line, the study workers and the
benchmarks do, and a program that embeds the controller may. Elsewhere than on glibc it does
nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

from .errors import ArgumentError

#: glibc's mallopt parameters (malloc.h): freed memory kept before the heap is trimmed, padding
#: kept at its top, the size from which a block gets its own mapping.
_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3
#: The cushion: a little over the temporaries of one 10⁵-robot step.
TOP_PAD = 64 * 2**20


@functools.cache
def keep_heap(pad: int = TOP_PAD) -> bool:
    """Serve blocks of up to ``pad`` bytes from the heap and keep up to ``2 pad`` of freed memory
    in it (once per process and value); returns whether the allocator took it (False off glibc).
    The memory stays the process's: its resident size can stay up to ``2 pad`` above what it uses."""
    if isinstance(pad, bool) or not isinstance(pad, int) or not 0 <= pad < 2**30:
        raise ArgumentError("pad", "a number of bytes from 0 to 2**30 - 1", repr(pad))
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):      # not glibc (musl, macOS, Windows)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    took = [mallopt(_M_MMAP_THRESHOLD, pad), mallopt(_M_TRIM_THRESHOLD, 2 * pad), mallopt(_M_TOP_PAD, pad)]
    return all(took)
