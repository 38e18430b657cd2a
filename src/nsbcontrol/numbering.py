"""Robots as a person reads them: numbered 1…n as in the paper, wherever a person reads a robot's name.

The data (arrays, ``summary.json``, the log, ROBOTS.yaml keys, a mission's robot indices) keep
0-based indices; figures, tables, messages, reports and ``log.mcap``'s topic names say
``robot 1`` for index 0.
"""

from __future__ import annotations

from collections.abc import Iterable


def number(index: int) -> int:
    """The number a person reads for the robot at 0-based ``index``."""
    return int(index) + 1


def robot(index: int) -> str:
    """``"robot 1"`` for index 0."""
    return f"robot {number(index)}"


def numbers(indices: Iterable[int]) -> str:
    """Robots' numbers as a list in words: "1", "1 and 2", "1, 3 and 4" ("" for none)."""
    names = [str(number(i)) for i in indices]
    return " and ".join([", ".join(names[:-1]), names[-1]]) if len(names) > 1 else "".join(names)


def robots(indices: Iterable[int]) -> str:
    """"robot 2", "robots 1 and 3" ("no robot" for none)."""
    listed = list(indices)
    if not listed:
        return "no robot"
    return f"robot{'s' if len(listed) > 1 else ''} {numbers(listed)}"
