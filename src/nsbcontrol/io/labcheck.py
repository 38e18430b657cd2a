"""The lab check before a live run: every robot's firmware, link round trip and wheels, and the pose source.

``nsb robots check ROBOTS.yaml`` talks to every robot of the file — its firmware version (``B``),
the round-trip time of five ``E`` exchanges, and a short spin in place (``D,+s,−s`` for a moment,
then ``D,0,0``) read back through the position counters (``G``/``H``), which must have turned the
right way by about the right amount — and listens to the pose source for a few seconds: the rate
and jitter of each robot's poses and which robots it sees. One row per robot, a verdict, and a
non-zero exit when anything is wrong.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import RobotIOError
from .khepera2 import PULSE, Khepera2
from .udp import UdpPoseSource

#: The spin: units of 8 mm/s on each wheel (opposite signs), and how long, s.
SPIN_UNITS = 3
SPIN_TIME = 0.3
#: The counters must show between these fractions of the commanded turn (the lag, the timing).
SPIN_TOLERANCE = (0.4, 1.6)


@dataclass
class RobotCheck:
    """What one robot answered; ``problems`` is empty when it is fit to drive."""

    robot: int
    port: str
    firmware: str | None = None
    round_trip: float | None = None          # median of the E exchanges, s
    spin: tuple[int, int] | None = None      # counter pulses (left, right) over the spin
    pose_rate: float | None = None           # poses per second from the pose source
    pose_jitter: float | None = None         # std of the interval between its poses, s
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def check_link(robot: int, port: str, baud: int, timeout: float, retries: int, spin: bool) -> RobotCheck:
    """Firmware, round trip and (``spin``) the wheels of one robot; never raises."""
    out = RobotCheck(robot, port)
    try:
        link = Khepera2(port, baud, timeout, retries, robot=robot)
    except RobotIOError as exc:
        out.problems.append(str(exc))
        return out
    try:
        out.firmware = "/".join(link.version())
        trips = []
        for _ in range(5):
            t = time.perf_counter()
            link.read_speed()
            trips.append(time.perf_counter() - t)
        out.round_trip = float(np.median(trips))
        if spin:
            link.set_position(0, 0)
            link.set_speed(SPIN_UNITS, -SPIN_UNITS)
            t0 = time.perf_counter()
            time.sleep(SPIN_TIME)
            link.stop()
            elapsed = time.perf_counter() - t0
            left, right = link.read_position()
            out.spin = (left, right)
            expected = SPIN_UNITS * 0.008 * elapsed / PULSE
            for name, value, sign in (("left", left, 1), ("right", right, -1)):
                lo, hi = SPIN_TOLERANCE
                if not lo * expected <= sign * value <= hi * expected:
                    out.problems.append(f"{name} wheel turned {value} pulses, expected about "
                                        f"{sign * expected:.0f}")
    except RobotIOError as exc:
        out.problems.append(str(exc))
        with contextlib.suppress(RobotIOError):
            link.stop()
    finally:
        link.close()
    return out


def listen(source: UdpPoseSource, robots: list[int], seconds: float) -> dict[int, tuple[float, float | None]]:
    """Each robot's pose rate (1/s) and interval jitter (s) over ``seconds`` of the pose source."""
    arrivals: dict[int, list[float]] = {i: [] for i in robots}
    last = source.latest().stamps.copy()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        source.wait_for(_newer_than(source.datagrams), timeout=max(0.0, end - time.monotonic()))
        now = time.monotonic()
        stamps = source.latest().stamps
        for i in robots:
            if i < len(stamps) and np.isfinite(stamps[i]) and stamps[i] != last[i]:
                arrivals[i].append(now)
        last = stamps.copy()
    out: dict[int, tuple[float, float | None]] = {}
    for i, ts in arrivals.items():
        gaps = np.diff(ts)
        out[i] = (len(ts) / seconds, float(gaps.std()) if gaps.size > 1 else None)
    return out


def _newer_than(count: int) -> Callable[[UdpPoseSource], bool]:
    """A wait condition: more than ``count`` datagrams in (read under the source's own lock)."""
    def newer(s: UdpPoseSource) -> bool:
        return s.datagrams > count
    return newer
