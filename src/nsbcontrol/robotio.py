"""The boundary between the controller and a world (simulated or real): poses in, commands out, and its clock.

This module depends on numpy only, so the controller, the simulator and ``import nsbcontrol`` never
load a transport: serial (termios), UDP sockets and ROS 2 live in :mod:`nsbcontrol.io` and are
imported when a live run asks for them.

* :class:`RobotIO` — n robots: their latest timestamped poses, and their commands.
* :class:`Clock` — the time base of the loop driver (:func:`nsbcontrol.control.loop.run_loop`): the
  simulator is its own clock (waiting integrates the physics), a live run waits on the wall clock
  (:class:`WallClock`), a test on a :class:`FakeClock`.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .errors import RobotIOError
    from .robots import Command

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass
class PoseSample:
    """The latest poses (n, 3) [x, y, θ] (m, m, rad), their stamps (n,) and their age on the
    receiver's clock (n,), s (inf for a robot never seen)."""

    poses: FloatArray
    stamps: FloatArray
    age: FloatArray


@dataclass(frozen=True)
class Trajectory:
    """True positions a simulated world went through: ``xy`` (S, n, 2) at times
    ``t0 + (s + 1) dt`` (s), for the safety monitor."""

    t0: float
    dt: float
    xy: FloatArray


@dataclass
class Delivery:
    """What became of one period's commands: the links that ``failed`` (robot → error) and the
    robots whose reply was ``late`` (not back by the deadline: the command may still arrive)."""

    failed: dict[int, RobotIOError] = field(default_factory=dict)
    late: list[int] = field(default_factory=list)


class RobotIO(ABC):
    """n robots: their latest timestamped poses, and their commands."""

    n: int

    @abstractmethod
    def poses(self) -> PoseSample:
        """The latest measured poses (n, 3) with their stamps and ages (s)."""

    @abstractmethod
    def send(self, command: Command, robots: IntArray | None = None) -> None:
        """Send each robot (default: all) its command for the coming control period."""

    def deliver(self, command: Command, robots: IntArray, deadline: float) -> Delivery:
        """Send ``robots`` their commands, waiting at most ``deadline`` s for the replies (never
        raises). Default: one robot after the other; a transport with independent links overrides
        this to send to all at once."""
        from .errors import RobotIOError

        out = Delivery()
        for i in robots:
            try:
                self.send(command, np.array([i], dtype=np.intp))
            except RobotIOError as exc:
                out.failed[int(i)] = exc
        return out

    @abstractmethod
    def stop(self, robots: IntArray | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        """Zero speeds to the robots (default: all): the others first, then the ``suspect`` ones
        (links that failed: each try may wait its timeout); returns the stops that failed (never
        raises). A robot not in the list returned was confirmed stopped."""

    def truth(self) -> FloatArray | None:
        """The true poses (n, 3) now, where the world knows them (a simulator); None for real robots."""
        return None

    def trajectory(self) -> Trajectory | None:
        """True positions since the last call (a simulator, at its physics rate); None for real robots."""
        return None

    def contacts(self) -> list[tuple[float, FloatArray, FloatArray]] | None:
        """The physical contacts since the last call, where the world detects them (MuJoCo:
        :meth:`~nsbcontrol.sim.physics.MujocoRobots.contacts`); None: the safety monitor finds
        contacts from the distances of the trajectory."""
        return None

    def report(self) -> dict[str, Any]:
        """What the links and the pose source went through, for the summary (JSON-ready). Default: {}."""
        return {}

    def time_source(self) -> Callable[[], float] | None:
        """The clock the loop must follow (s), where it is not the wall clock (a simulator's
        /clock); None: the wall clock."""
        return None

    def missing_poses(self, robots: list[int]) -> str:
        """Why these robots have no fresh pose, where the transport knows more (QoS, frames)."""
        return ""

    def check(self) -> Any:
        """Make sure every robot answers before anything moves (raise RobotIOError if one does not)."""
        return None

    def close(self) -> None:  # noqa: B027 - nothing to release by default
        """Release ports and sockets."""


class Clock(ABC):
    """The time base of a run: seconds from its start."""

    @abstractmethod
    def start(self) -> None:
        """Time zero is now."""

    @abstractmethod
    def wait_until(self, t: float) -> bool:
        """Return at time ``t`` (s from the start): True, or False if the run was asked to stop."""


class FakeClock(Clock):
    """A clock that jumps to every deadline at once (tests, replays): no waiting, nothing missed."""

    def __init__(self) -> None:
        self.now = 0.0

    def start(self) -> None:
        self.now = 0.0

    def wait_until(self, t: float) -> bool:
        self.now = max(self.now, t)
        return True


@dataclass
class WallClock(Clock):
    """Real time (``time.monotonic``) with absolute deadlines ``t0 + t``, so jitter does not
    accumulate; a step that starts more than half a ``period`` late counts as a missed deadline.
    Setting ``stop`` (a signal handler does) ends the wait at once. With another time ``source``
    (a simulator's /clock over ROS 2), the wait polls it every ``poll`` s of real time."""

    period: float
    stop: threading.Event = field(default_factory=threading.Event)
    starts: list[float] = field(default_factory=list)
    compute: list[float] = field(default_factory=list)
    missed: int = 0
    t0: float = 0.0
    source: Callable[[], float] | None = None
    poll: float = 0.002

    def _now(self) -> float:
        return time.monotonic() if self.source is None else self.source()

    def start(self) -> None:
        self.t0 = self._now()

    def wait_until(self, t: float) -> bool:
        now = self._now()
        if self.starts:
            self.compute.append(now - self.starts[-1])
        deadline = self.t0 + t
        if now > deadline + 0.5 * self.period:
            self.missed += 1
        elif self.source is None:
            if self.stop.wait(max(0.0, deadline - now)):
                return False
        else:
            while self._now() < deadline:
                if self.stop.wait(self.poll):
                    return False
        if self.stop.is_set():
            return False
        self.starts.append(self._now())
        return True

    def report(self) -> dict[str, Any]:
        """Period, jitter and missed deadlines of the loop (s)."""
        p = np.diff(self.starts) if len(self.starts) > 1 else np.zeros(0)
        return {"target_period": self.period, "steps": len(self.starts),
                "mean_period": float(p.mean()) if p.size else None,
                "jitter": float(p.std()) if p.size else None,
                "max_period": float(p.max()) if p.size else None,
                "missed_deadlines": self.missed,
                "max_compute": float(max(self.compute)) if self.compute else None}
