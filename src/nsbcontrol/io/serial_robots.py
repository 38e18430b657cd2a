"""Khepera II robots on serial links with poses from UDP, as a :class:`~nsbcontrol.robotio.RobotIO`.

The links are independent, so a period's commands go out to every robot at once (one I/O thread
per link) and the loop waits for the replies only until a deadline: a slow link delays nobody
else. Stops go to the healthy links first, all at once, and only then to the links that failed.
The simulator (:class:`~nsbcontrol.sim.kinematic.SimulatedRobots`) is the other world the same loop
driver runs on.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import asdict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..robotio import Delivery, PoseSample, RobotIO
from ..robots import Command
from .khepera2 import Khepera2
from .udp import UdpPoseSource

__all__ = ["PoseSample", "RobotIO", "SerialRobots"]


class SerialRobots(RobotIO):
    """Khepera II robots on serial links (robot i on ``links[i]``), poses from a UDP source."""

    def __init__(self, links: list[Khepera2], source: UdpPoseSource) -> None:
        self.links, self.source = links, source
        self.n = len(links)
        self._pool = ThreadPoolExecutor(max_workers=max(1, self.n), thread_name_prefix="khepera-link")
        #: Each link's last command still in flight (a link carries one exchange at a time).
        self._inflight: dict[int, Future[None]] = {}

    def poses(self) -> PoseSample:
        return self.source.latest()

    def _units(self, command: Command) -> NDArray[np.int64]:
        if command.units is None:
            raise RobotIOError("the Khepera II takes wheel speeds in units: use the khepera2 model")
        return command.units

    def send(self, command: Command, robots: NDArray[np.intp] | None = None) -> None:
        units = self._units(command)
        for i in (range(self.n) if robots is None else robots):
            self.links[i].set_speed(int(units[i, 0]), int(units[i, 1]))

    def deliver(self, command: Command, robots: NDArray[np.intp], deadline: float) -> Delivery:
        """Every robot's command at once, one thread per link; waits for the replies until
        ``deadline`` s. A link whose previous command is still in flight gets nothing new this
        period (it counts as late); an exchange that failed after its deadline is reported now."""
        units = self._units(command)
        out = Delivery()
        sent: dict[int, Future[None]] = {}
        for i in (int(k) for k in robots):
            prev = self._inflight.get(i)
            if prev is not None:
                if not prev.done():
                    out.late.append(i)
                    continue
                del self._inflight[i]
                exc = prev.exception()
                if exc is not None:          # the late reply of an earlier period never came
                    out.failed[i] = _as_link_error(exc, i)
                    continue
            fut = self._pool.submit(self.links[i].set_speed, int(units[i, 0]), int(units[i, 1]))
            sent[i] = self._inflight[i] = fut
        wait(list(sent.values()), timeout=max(0.0, deadline))
        for i, fut in sent.items():
            if not fut.done():
                out.late.append(i)
                continue
            del self._inflight[i]
            exc = fut.exception()
            if exc is not None:
                out.failed[i] = _as_link_error(exc, i)
        out.late.sort()
        return out

    def stop(self, robots: NDArray[np.intp] | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        """``D,0,0`` to every robot at once, the healthy links first; then the ``suspect`` ones
        (each try of a dead link waits its timeout), also at once."""
        todo = list(range(self.n)) if robots is None else [int(i) for i in robots]
        failed: list[RobotIOError] = []
        lock = threading.Lock()

        def one(i: int) -> None:
            try:
                self.links[i].stop()
            except RobotIOError as exc:
                with lock:
                    failed.append(exc)

        for group in ([i for i in todo if i not in suspect], [i for i in todo if i in suspect]):
            threads = [threading.Thread(target=one, args=(i,), name=f"stop robot {i}") for i in group]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
        return sorted(failed, key=lambda e: -1 if e.robot is None else e.robot)

    def check(self) -> list[tuple[str, str]]:
        """Every robot answers (``B``); returns their firmware versions."""
        self.firmware = [link.version() for link in self.links]
        return self.firmware

    def report(self) -> dict[str, Any]:
        return {"firmware": [list(v) for v in getattr(self, "firmware", [])],
                "links": [{"robot": i, "port": link.port, **asdict(link.stats)}
                          for i, link in enumerate(self.links)],
                "poses": self.source.report()}

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        for link in self.links:
            link.close()
        self.source.close()


def _as_link_error(exc: BaseException, robot: int) -> RobotIOError:
    return exc if isinstance(exc, RobotIOError) else RobotIOError(f"the link failed ({exc})", robot)
