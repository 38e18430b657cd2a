"""The paper's experiment (section IV) from code: its mission and task stack, read from the shipped
mission file so its values live in one place (``nsb examples paper``)."""

from __future__ import annotations

from .mission import Mission, load_example
from .tasks import Task


def mission() -> Mission:
    """The paper's mission (5 Khepera II robots, the line at −25°, the inversion at t = 50 s)."""
    return load_example("paper")


def stack(inverted: bool = False) -> list[Task]:
    """The paper's stack: 1) obstacle avoidance, 2) barycenter, 3) rigid formation; ``inverted``
    gives the second step (robot i takes robot n−1−i's slot)."""
    from .control.controller import MissionController

    m = mission()
    ctrl = MissionController(m)
    if inverted:
        for event in m.events:
            if event.formation is not None:
                ctrl.apply(event)
    return ctrl.stack()
