"""Poses in over UDP, from a vision or motion-capture system; and a streamer that plays poses into it.

Datagram format (little-endian), any number of poses per datagram::

    b"NSBP"  uint16 version = 1  uint16 count
    count × (uint32 robot, float64 x, float64 y, float64 theta, float64 stamp)

x, y in m, theta in rad (REP 103), stamp in s on the sender's clock. A datagram that does not
follow this (wrong magic or version, a length that does not match count, a robot out of range,
a value that is not finite) is counted in :attr:`UdpPoseSource.malformed` and dropped.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..robotio import PoseSample

MAGIC = b"NSBP"
VERSION = 1
_HEAD = struct.Struct("<4sHH")
_POSE = struct.Struct("<Idddd")
FloatArray = NDArray[np.float64]


def encode(poses: dict[int, tuple[float, float, float, float]]) -> bytes:
    """One datagram for ``{robot: (x, y, theta, stamp)}``."""
    body = b"".join(_POSE.pack(i, *p) for i, p in poses.items())
    return _HEAD.pack(MAGIC, VERSION, len(poses)) + body


#: Poses per datagram a sender puts at most: one Ethernet frame (1500 bytes less the IP and UDP
#: headers) carries them unfragmented; a larger team's poses go in several datagrams.
POSES_PER_DATAGRAM = (1472 - _HEAD.size) // _POSE.size


def datagrams(poses: dict[int, tuple[float, float, float, float]]) -> list[bytes]:
    """``poses`` in datagrams of at most :data:`POSES_PER_DATAGRAM` poses (a single datagram
    cannot exceed 64 KiB: 1 800 robots)."""
    items = list(poses.items())
    return [encode(dict(items[k:k + POSES_PER_DATAGRAM]))
            for k in range(0, max(1, len(items)), POSES_PER_DATAGRAM)]


def decode(data: bytes, n: int) -> dict[int, tuple[float, float, float, float]]:
    """The poses of a datagram; ValueError if it is malformed."""
    if len(data) < _HEAD.size:
        raise ValueError("shorter than the header")
    magic, version, count = _HEAD.unpack_from(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError("wrong magic or version")
    if len(data) != _HEAD.size + count * _POSE.size:
        raise ValueError("length does not match the count")
    out = {}
    for k in range(count):
        i, x, y, th, st = _POSE.unpack_from(data, _HEAD.size + k * _POSE.size)
        if i >= n or not all(math.isfinite(v) for v in (x, y, th, st)):
            raise ValueError(f"robot {i} out of range or a value not finite")
        out[i] = (x, y, th, st)
    return out


class UdpPoseSource:
    """Receives pose datagrams on ``host:port`` (127.0.0.1 by default) in a background thread.

    Every pose is checked before it counts: outside ``arena`` ((x_min, y_min), (x_max, y_max), m) or
    a jump from the robot's last pose faster than ``max_speed`` (m/s, by the sender's stamps) and
    it is rejected; a stamp that goes back is rejected; the same pose with the same stamp again (a
    frozen vision system re-sending its last frame) is counted as frozen and does not make the
    pose any younger. A pose's age is the larger of its age on arrival and its age by the sender's
    stamp (the stamps' offset from this clock taken as its smallest value seen): a sender that
    keeps sending old frames ages too. Once that offset is known, a pose stamped more than
    :data:`FUTURE_SLACK` ahead of it is rejected ("stamped in the future"): taken, it would shift the
    offset and age every other robot's pose by as much.
    """

    #: A jump may exceed max_speed · Δt by this much (measurement noise, m).
    JUMP_SLACK = 0.05
    #: A stamp may run ahead of the stamps' offset by this much (the sender's clock jitter, s).
    FUTURE_SLACK = 1.0

    def __init__(self, n: int, host: str = "127.0.0.1", port: int = 0,
                 arena: tuple[tuple[float, float], tuple[float, float]] | None = None,
                 max_speed: float | None = None) -> None:
        self.n = n
        self.arena = None if arena is None else np.asarray(arena, dtype=np.float64)
        self.max_speed = max_speed
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise RobotIOError(f"cannot bind the pose socket {host}:{port} ({exc.strerror})") from None
        self._sock.settimeout(0.05)
        self.address: tuple[str, int] = self._sock.getsockname()
        self._poses = np.full((n, 3), np.nan)
        self._stamps = np.full(n, np.nan)
        self._received = np.full(n, -np.inf)
        self._offset = np.inf            # min(arrival − stamp): this clock minus the sender's
        self.datagrams = 0
        self.malformed = 0
        self.frozen = 0
        self.rejected: dict[str, int] = {"outside the arena": 0, "jump": 0, "stamp went back": 0,
                                         "stamped in the future": 0}
        self._lock = threading.Lock()
        self._new = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="udp-pose-source", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic()
            try:
                poses = decode(data, self.n)
            except (ValueError, struct.error):
                with self._lock:
                    self.malformed += 1
                continue
            with self._new:
                self.datagrams += 1
                for i, pose in poses.items():
                    self._take(i, pose, now)
                self._new.notify_all()

    def _take(self, i: int, pose: tuple[float, float, float, float], now: float) -> None:
        x, y, th, st = pose
        last = self._stamps[i]
        if np.isfinite(last):
            if st == last:
                if (x, y, th) == tuple(self._poses[i]):
                    self.frozen += 1
                else:
                    self.rejected["stamp went back"] += 1
                return
            if st < last:
                self.rejected["stamp went back"] += 1
                return
        if np.isfinite(self._offset) and now - st < self._offset - self.FUTURE_SLACK:
            self.rejected["stamped in the future"] += 1
            return
        if self.arena is not None and not (self.arena[0, 0] <= x <= self.arena[1, 0]
                                           and self.arena[0, 1] <= y <= self.arena[1, 1]):
            self.rejected["outside the arena"] += 1
            return
        if self.max_speed is not None and np.isfinite(last):
            step = math.hypot(x - self._poses[i, 0], y - self._poses[i, 1])
            if step > self.max_speed * (st - last) + self.JUMP_SLACK:
                self.rejected["jump"] += 1
                return
        self._poses[i] = (x, y, th)
        self._stamps[i] = st
        self._received[i] = now
        self._offset = min(self._offset, now - st)

    def latest(self) -> PoseSample:
        with self._lock:
            now = time.monotonic()
            age = now - self._received
            if np.isfinite(self._offset):
                by_stamp = now - (self._stamps + self._offset)
                age = np.fmax(age, np.where(np.isfinite(by_stamp), by_stamp, np.inf))
            return PoseSample(self._poses.copy(), self._stamps.copy(), age)

    def report(self) -> dict[str, int]:
        """Datagrams received, malformed, frozen repeats and rejected poses (by reason)."""
        with self._lock:
            return {"datagrams": self.datagrams, "malformed": self.malformed, "frozen": self.frozen,
                    **{f"rejected: {k}": v for k, v in self.rejected.items()}}

    def wait_for(self, predicate: Callable[[UdpPoseSource], bool], timeout: float) -> bool:
        """Block until ``predicate(self)`` holds (checked on every datagram) or ``timeout`` s."""
        end = time.monotonic() + timeout
        with self._new:
            while not predicate(self):
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._new.wait(left)
        return True

    def close(self) -> None:
        self._stop.set()
        self._sock.close()
        self._thread.join(timeout=1.0)


class PoseStreamer:
    """Sends ``source()`` → {robot: (x, y, theta)} to ``address`` every ``period`` s, with optional
    bounded noise drawn from ``rng`` (a stand-in for the vision system in tests and dry runs)."""

    def __init__(self, source: Callable[[], dict[int, tuple[float, float, float]]],
                 address: tuple[str, int], period: float = 0.06, noise: float = 0.0,
                 rng: np.random.Generator | None = None) -> None:
        self.source, self.address, self.period, self.noise = source, address, period, noise
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.paused = False
        self.sent = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pose-streamer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not self.paused:
                now = time.monotonic()
                poses = {}
                for i, (x, y, th) in self.source().items():
                    dx, dy, dth = self.rng.uniform(-1, 1, 3) * (self.noise, self.noise, np.deg2rad(1.0)) \
                        if self.noise else (0.0, 0.0, 0.0)
                    poses[i] = (x + dx, y + dy, th + dth, now)
                for datagram in datagrams(poses):
                    self._sock.sendto(datagram, self.address)
                self.sent += 1
            next_t += self.period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def close(self) -> None:
        """Stop sending (idempotent); once it returns, no more datagrams leave."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._sock.close()
