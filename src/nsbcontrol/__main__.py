"""The ``nsb`` command line: ``python -m nsbcontrol`` and the ``nsb`` console script."""

from .startup import importing, own


def nsb() -> None:
    """Run ``nsb``: :mod:`nsbcontrol.cli` imported with the garbage collector held off."""
    own()
    with importing():
        from .cli import main
    main()


if __name__ == "__main__":
    nsb()
