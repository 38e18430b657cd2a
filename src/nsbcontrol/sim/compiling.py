"""The kernels' one-time compile: what numba's cache holds, a run that does not wait for it, the compile.

numba compiles the kernels of :mod:`nsbcontrol._kernels` and :mod:`nsbcontrol.sim.batched.kernels`
once per install (minutes on 2 cores) and caches them on disk. Until it has, a small mission runs
on the same kernels read as Python (:func:`interpreted`: the same source, so the same results bit
for bit, a few seconds slower) while :func:`start_background` compiles them in a process of its
own for later runs; ``nsb compile`` compiles them in the foreground and says which one takes the
time. ``NSBCONTROL_COMPILE=wait`` makes ``nsb`` and ``simulate`` compile first instead of interpreting.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from .. import _kernels

#: The modules whose numba dispatchers :func:`interpreted` reads as Python.
KERNEL_MODULES = ("nsbcontrol._kernels", "nsbcontrol.sim.batched.kernels")
#: The most robot-steps (robots × control steps) a run interprets instead of waiting for the
#: compiler: the paper's mission (5 robots, 500 steps) runs in about 2 s so, a guided one in 6 s.
INTERPRET_MAX = 10_000
ENV = "NSBCONTROL_COMPILE"


def needed(threads: bool, batched: bool) -> tuple[Any, ...]:
    """The kernels a run loads: the control step's (``threads``: their threaded variants too) and,
    ``batched``, the batched simulator's."""
    from .batched import kernels as batch

    out = _kernels.warmed(threads)
    if batched:
        out += (batch.run_threads if threads else batch.run_serial,)
    return out


def missing(kernels: tuple[Any, ...]) -> list[str]:
    """The names of ``kernels`` that numba's cache does not hold compiled from their current source."""
    return [_kernels._name(k) for k in kernels if not _kernels.on_disk(k)]


def interpretable(robots: int, steps: int) -> bool:
    """Whether a run of ``robots`` for ``steps`` control steps takes seconds read as Python."""
    return robots * steps <= INTERPRET_MAX


#: Whether this process runs the kernels as Python now (inside :func:`interpreted`).
_INTERPRETING: list[bool] = [False]


def for_run(robots: int, steps: int, batched: bool) -> contextlib.AbstractContextManager[None]:
    """The context a library run (``simulate``) goes in: :func:`interpreting`'s, or none (numba
    loads the kernels, or compiles what it lacks, when first called). Free once a kernel ran in
    this process: only the first run reads numba's cache."""
    from .batched import kernels as batch

    first = batch.run_serial if batched else _kernels._fold_serial
    if _INTERPRETING[0] or getattr(first, "signatures", True):
        return contextlib.nullcontext()      # loaded here already (or NUMBA_DISABLE_JIT)
    return interpreting(robots, steps, batched) or contextlib.nullcontext()


def interpreting(robots: int, steps: int, batched: bool) -> contextlib.AbstractContextManager[None] | None:
    """When numba's cache lacks the kernels of a small run (:func:`interpretable`) and
    ``NSBCONTROL_COMPILE`` is not ``wait``: start compiling them in the background, warn
    (:class:`~nsbcontrol.errors.CompileWarning`) and return :func:`interpreted`; else None."""
    if (os.environ.get(ENV, "") == "wait" or not interpretable(robots, steps)
            or not missing(needed(False, batched))):
        return None
    import warnings

    from ..errors import CompileWarning

    failed = last_failure()
    start_background()
    warnings.warn("numba has not compiled nsbcontrol's kernels yet (once per install): this run reads "
                  "them as Python (the same results, a few seconds slower) while they compile in the "
                  "background; `nsb compile` waits for them"
                  + (f" (the last background compile failed: see {failed})" if failed else ""),
                  CompileWarning, stacklevel=3)
    return interpreted()


def _dispatchers(module: Any) -> dict[str, Any]:
    return {name: f for name, f in vars(module).items()
            if callable(getattr(f, "py_func", None)) and hasattr(f, "overloads")}


@contextlib.contextmanager
def interpreted() -> Iterator[None]:
    """Within the block, every kernel runs as the Python it is written in (as with
    ``NUMBA_DISABLE_JIT``, for this process and this block only): nothing is compiled, and the
    results are the compiled ones bit for bit (the tests hold them to it), at Python's speed."""
    import importlib

    from .._jit import load

    compose: Any = importlib.import_module("nsbcontrol.compose")    # the package exports a function so named
    modules = [importlib.import_module(name) for name in KERNEL_MODULES]
    load()          # the modules hold numba's dispatchers, whose Python is swapped in below
    saved = [(module, _dispatchers(module)) for module in modules]
    hot, was = compose._HOT, _INTERPRETING[0]
    try:
        _INTERPRETING[0] = True
        for module, kernels in saved:
            for name, kernel in kernels.items():
                setattr(module, name, kernel.py_func)
        compose._HOT = (None, _kernels.fold_kernel(0), ())     # not a compiled entry held from before
        yield
    finally:
        for module, kernels in saved:
            for name, kernel in kernels.items():
                setattr(module, name, kernel)
        compose._HOT, _INTERPRETING[0] = hot, was


def compile_kernels(threads: bool = False, batched: bool = True,
                    progress: Callable[[int, int, str], None] | None = None) -> None:
    """Compile (or load) the control step's kernels and, ``batched``, the batched simulator's,
    calling ``progress(done, total, name)`` before each one."""
    from .batched import planner

    names = [_kernels._name(k) for k in _kernels.warmed(threads)]
    total = len(names) + (1 if batched else 0)
    for done, name in enumerate(_kernels.warm_steps(threads)):
        if progress is not None:
            progress(min(done, total - 1), total, name)
    if batched:
        if progress is not None:
            progress(total - 1, total, "the batched simulator")
        planner.warm_up(threads)
    if progress is not None:
        progress(total, total, "")


def _lock_path() -> Path:
    """One lock per install and numba cache: two background compiles of the same cache would do
    the same work twice."""
    key = f"{Path(_kernels.__file__).resolve()}|{os.environ.get('NUMBA_CACHE_DIR', '')}"
    digest = hashlib.sha1(key.encode()).hexdigest()[:12]
    return Path(tempfile.gettempdir()) / f"nsbcontrol-compile-{digest}.lock"


@contextlib.contextmanager
def compile_lock(wait: bool) -> Iterator[bool]:
    """The install's compile lock (``fcntl.flock``: released when its holder ends, however it
    ends): yields whether this process holds it (with ``wait``, once the holder has let go)."""
    import fcntl

    path = _lock_path()
    try:
        handle = open(path, "a+")      # noqa: SIM115 - held for the block
    except OSError:
        yield True                     # no lock to be had: compile without one
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except OSError:
            yield False
            return
        with contextlib.suppress(OSError):        # who holds it, for holder()
            handle.seek(0)
            handle.truncate()
            handle.write(str(os.getpid()))
            handle.flush()
        try:
            yield True
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def holder() -> int | None:
    """The process id of the last process that held the compile lock (None when unknown)."""
    try:
        return int(_lock_path().read_text().strip())
    except (OSError, ValueError):
        return None


def compiling_elsewhere() -> bool:
    """Whether another process holds the compile lock (a background compile is under way)."""
    with compile_lock(wait=False) as mine:
        return not mine


def start_background() -> bool:
    """Start compiling the small teams' kernels in a process of its own, at low priority, that
    outlives this one (numba writes each kernel to its cache as it is done). False when one is
    already under way or none can be started."""
    if compiling_elsewhere():
        return False
    try:
        # the child forks the compiler off and ends at once: nothing of it is left to this process
        # (no child to reap, no "subprocess still running" when this one ends first)
        starter = subprocess.Popen([sys.executable, "-m", "nsbcontrol.sim.compiling"],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
        return starter.wait(timeout=60) == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def _failure_path() -> Path:
    return _lock_path().with_suffix(".failed")


def last_failure() -> Path | None:
    """The file where the last background compile wrote why it failed, if it did (it is removed
    when one succeeds)."""
    path = _failure_path()
    return path if path.is_file() else None


def _main() -> int:
    """The background compile: the small teams' kernels, under the install's lock; why it failed,
    if it does, goes to :func:`last_failure`'s file."""
    import traceback

    if os.fork() > 0:       # the starter ends here; the compiler goes on, adopted by init
        os._exit(0)
    with contextlib.suppress(OSError, AttributeError):
        os.nice(10)         # behind whatever the machine runs in the foreground
    with compile_lock(wait=False) as mine:
        if not mine:
            return 0        # another process is at it
        try:
            compile_kernels(threads=False, batched=True)
        except BaseException:
            with contextlib.suppress(OSError):
                _failure_path().write_text(traceback.format_exc())
            return 1
    with contextlib.suppress(OSError):
        _failure_path().unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
