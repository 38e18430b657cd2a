"""A Khepera II emulator speaking SerCom on a pseudo-terminal and moving a simulated unicycle.

Dry-run a mission before the lab: the driver talks to it exactly as to a robot (real ptys, no
mocked serial object), and it behaves as a robot does rather than as the driver would like:

* the version reply is the documented ``b,5.02,5.01``;
* wheel speeds follow the command through a first-order lag (``wheel_lag``, s) and ``E`` reports
  the *measured* speeds, not the commanded ones; ``H`` the position counters they turned;
* ``N`` gives proximity values from the emulated geometry (the other robots of its
  :class:`EmulatedWorld` and its obstacles), ``O`` ambient light, and the other documented
  commands (A, C, F, I, J, K) answer in their documented form;
* a reply takes the time its bytes take on the line at ``baud`` (8 data bits, 2 stop bits: 11
  bits a byte) plus ``link_delay`` s (a Bluetooth link), and can be dropped or garbled with the
  probabilities ``drop`` and ``garble_rate`` (drawn from its own ``rng``).

Faults for tests: :attr:`KheperaEmulator.mute` (stops answering), :attr:`KheperaEmulator.garble`
(answers garbage), :meth:`KheperaEmulator.close` (the port goes).
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import threading
import time
import tty
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..robots import Unicycle, khepera2
from ..robots.khepera2 import MAX_UNITS, SPEED_UNIT
from .khepera2 import PULSE

if TYPE_CHECKING:
    from ..obstacles import Obstacle

#: The eight infra-red sensors of a Khepera II: bearing from the heading (rad), CCW; 0–5 in
#: front from left to right, 6–7 at the back.
SENSOR_BEARINGS = np.deg2rad([90.0, 45.0, 10.0, -10.0, -45.0, -90.0, -170.0, 170.0])
#: Proximity reading of a surface at distance s from the body: 1023 at contact, fading by e every 1 cm.
PROXIMITY_RANGE = 0.06
#: Ambient light reading in a lit room (lower is brighter; 500 is dark).
AMBIENT = 450


@dataclass
class EmulatedWorld:
    """What the emulated robots' proximity sensors see: each other and the ``obstacles``."""

    obstacles: Sequence[Obstacle] = ()
    robots: list[KheperaEmulator] = field(default_factory=list)


class KheperaEmulator:
    """One emulated robot at ``pose`` [x, y, θ] (m, m, rad); its port is :attr:`port`."""

    def __init__(self, pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 model: Unicycle | None = None, version: tuple[str, str] = ("5.02", "5.01"),
                 baud: int = 115200, link_delay: float = 0.0, wheel_lag: float = 0.03,
                 drop: float = 0.0, garble_rate: float = 0.0, rng: np.random.Generator | None = None,
                 world: EmulatedWorld | None = None) -> None:
        self.model = model or khepera2(wheel_lag=wheel_lag)
        self._pose = np.array(pose, dtype=np.float64)
        self._units = np.zeros(2, dtype=np.int64)          # commanded [left, right]
        self._wheels = np.zeros(2)                          # actual wheel speeds, m/s
        self._counters = np.zeros(2)                        # pulses, as floats between reads
        self._last = time.monotonic()
        self.version = version
        self.baud, self.link_delay = baud, link_delay
        self.drop, self.garble_rate = drop, garble_rate
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.world = world
        if world is not None:
            world.robots.append(self)
        self.leds = [0, 0]
        #: Fixed proximity readings (fault injection in tests); None: from the geometry.
        self.proximity: list[int] | None = None
        self.mute = False
        self.garble = False
        self.received: list[str] = []
        #: When each line of :attr:`received` came in (time.monotonic).
        self.received_at: list[float] = []
        self._lock = threading.Lock()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"khepera-emulator {self.port}",
                                        daemon=True)
        self._thread.start()

    # -- physics -------------------------------------------------------------------------------
    def _advance(self) -> None:
        now = time.monotonic()
        dt = now - self._last
        self._last = now
        if dt <= 0:
            return
        command = (self._units * SPEED_UNIT).astype(np.float64)
        traj, v, omega, state = self.model.integrate(self._pose[None, :], command[None, None, :],
                                                     self._wheels[None, :], dt)
        self._pose = traj[-1, 0]
        self._wheels = state[0]
        # the wheels' mean speeds over the interval, as the body moved
        half = 0.5 * float(self.model.wheel_base) * float(omega[0, 0])
        self._counters += np.array([v[0, 0] - half, v[0, 0] + half]) * dt / PULSE

    @property
    def pose(self) -> np.ndarray:
        """The true pose now (what a vision system would see)."""
        with self._lock:
            self._advance()
            return self._pose.copy()

    @property
    def units(self) -> tuple[int, int]:
        """The commanded wheel speeds (units of 8 mm/s)."""
        with self._lock:
            return int(self._units[0]), int(self._units[1])

    def _proximity(self) -> list[int]:
        """Each sensor's reading from the nearest surface along its ray (other bodies, obstacles)."""
        r = float(self.model.body_radius)
        x, y, th = self._pose
        out = []
        others = [e for e in (self.world.robots if self.world else []) if e is not self]
        for bearing in SENSOR_BEARINGS:
            ang = th + bearing
            d = np.array([math.cos(ang), math.sin(ang)])
            origin = np.array([x, y]) + r * d
            ray = origin + np.outer(np.linspace(0.0, PROXIMITY_RANGE, 25), d)
            best = np.inf
            for e in others:
                c = e._pose[:2]          # read without its lock: a sensor reading, not physics
                gap = np.hypot(*(ray - c).T) - float(e.model.body_radius)
                hit = np.flatnonzero(gap <= 0.0)
                if hit.size:
                    best = min(best, float(hit[0]) * PROXIMITY_RANGE / 24)
            for ob in (self.world.obstacles if self.world else ()):
                hit = np.flatnonzero(ob.distance(ray).distance <= 1e-3)
                if hit.size:
                    best = min(best, float(hit[0]) * PROXIMITY_RANGE / 24)
            out.append(0 if not np.isfinite(best) else round(1023 * math.exp(-best / 0.01)))
        return out

    # -- the protocol --------------------------------------------------------------------------
    def _answer(self, line: str) -> str:
        parts = line.strip().split(",")
        letter, args = parts[0], parts[1:]
        try:
            vals = [int(a) for a in args]
        except ValueError:
            return "z\r\n"                                  # the firmware's "unknown command"
        with self._lock:
            self._advance()
            if letter == "D" and len(vals) == 2:
                self._units = np.clip(np.array(vals), -MAX_UNITS, MAX_UNITS)
                return "d\r\n"
            if letter == "E" and not vals:
                measured = np.rint(self._wheels / SPEED_UNIT).astype(np.int64)
                return f"e,{measured[0]},{measured[1]}\r\n"
            if letter == "G" and len(vals) == 2:
                self._counters = np.array(vals, dtype=np.float64)
                return "g\r\n"
            if letter == "H" and not vals:
                c = np.rint(self._counters).astype(np.int64)
                return f"h,{c[0]},{c[1]}\r\n"
            if letter == "N" and not vals:
                readings = self.proximity if self.proximity is not None else self._proximity()
                return "n," + ",".join(str(v) for v in readings) + "\r\n"
            if letter == "O" and not vals:
                return "o," + ",".join([str(AMBIENT)] * 8) + "\r\n"
            if letter == "B" and not vals:
                return f"b,{self.version[0]},{self.version[1]}\r\n"
            if letter == "L" and len(vals) == 2 and vals[0] in (0, 1):
                self.leds[vals[0]] = 1 - self.leds[vals[0]] if vals[1] == 2 else vals[1]
                return "l\r\n"
            if letter == "K" and not vals:       # motion controller status: targets reached, modes
                moving = np.any(self._units != 0)
                return f"k,{int(not moving)},{int(not moving)},0,0,0,0\r\n"
            if letter == "I" and len(vals) == 1 and 0 <= vals[0] <= 5:
                return "i,0\r\n"
            if letter in ("A", "F") and len(vals) == 3:
                return f"{letter.lower()}\r\n"
            if letter in ("C", "J") and len(vals) in (2, 4):
                return f"{letter.lower()}\r\n"
        return "z\r\n"

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._master], [], [], 0.05)
                if not ready:
                    continue
                chunk = os.read(self._master, 256)
            except OSError:
                return
            if not chunk:
                return
            buf += chunk
            while b"\r" in buf or b"\n" in buf:
                cut = min(i for i in (buf.find(b"\r"), buf.find(b"\n")) if i >= 0)
                line, buf = buf[:cut].decode("ascii", "replace"), buf[cut + 1:]
                if not line.strip():
                    continue
                self.received.append(line)
                self.received_at.append(time.monotonic())
                if self.mute or (self.drop and self.rng.random() < self.drop):
                    continue
                garbled = self.garble or (self.garble_rate and self.rng.random() < self.garble_rate)
                reply = "q,?#!\r\n" if garbled else self._answer(line)
                # the line's time: the command in, the reply out (11 bits a byte), and the link
                wire = 11.0 * (len(line) + 1 + len(reply)) / self.baud + self.link_delay
                if self._stop.wait(wire):
                    return
                try:
                    os.write(self._master, reply.encode("ascii"))
                except OSError:
                    return

    def close(self) -> None:
        """Stop the emulator; its port disappears."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        if self.world is not None and self in self.world.robots:
            self.world.robots.remove(self)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> KheperaEmulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
