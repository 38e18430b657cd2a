"""Khepera II robots on serial links with poses from UDP, as a :class:`~nsbcontrol.world.RobotIO`.

The simulator (:class:`~nsbcontrol.sim.world.SimulatedRobots`) is the other world the same loop
driver runs on.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..robots import Command
from ..world import PoseSample, RobotIO
from .khepera2 import Khepera2
from .udp import UdpPoseSource

__all__ = ["PoseSample", "RobotIO", "SerialRobots"]


class SerialRobots(RobotIO):
    """Khepera II robots on serial links (robot i on ``links[i]``), poses from a UDP source."""

    def __init__(self, links: list[Khepera2], source: UdpPoseSource) -> None:
        self.links, self.source = links, source
        self.n = len(links)

    def poses(self) -> PoseSample:
        return self.source.latest()

    def send(self, command: Command, robots: NDArray[np.intp] | None = None) -> None:
        if command.units is None:
            raise RobotIOError("the Khepera II takes wheel speeds in units: use the khepera2 model")
        for i in (range(self.n) if robots is None else robots):
            self.links[i].set_speed(int(command.units[i, 0]), int(command.units[i, 1]))

    def stop(self, robots: NDArray[np.intp] | None = None) -> list[RobotIOError]:
        failed = []
        for i in (range(self.n) if robots is None else robots):
            try:
                self.links[i].stop()
            except RobotIOError as exc:
                failed.append(exc)
        return failed

    def check(self) -> list[tuple[int, int]]:
        """Every robot answers (``B``); returns their firmware versions."""
        return [link.version() for link in self.links]

    def close(self) -> None:
        for link in self.links:
            link.close()
        self.source.close()
