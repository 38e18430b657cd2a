"""The ``nsb`` command line: ``python -m nsbcontrol`` and the ``nsb`` console script."""

from typing import NoReturn

from .startup import importing, leave, own


def nsb() -> None:
    """Run ``nsb``: :mod:`nsbcontrol.cli` imported with the garbage collector held off."""
    own()
    with importing():
        from .cli import main
    main()


def console() -> NoReturn:
    """The ``nsb`` console script: :func:`nsb`, then the process ends without Python's teardown
    (``python -m nsbcontrol`` ends the normal way, so that a profiler or a debugger around it
    still gets its turn)."""
    try:
        nsb()
    except SystemExit as stop:
        leave(stop.code)
    leave(0)


if __name__ == "__main__":
    nsb()
