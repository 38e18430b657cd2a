"""Foxglove live: a run's topics (those of ``log.mcap``) served over the Foxglove WebSocket protocol.

:class:`Stream` serves :mod:`~nsbcontrol.export.scene`'s topics with the Foxglove SDK
(``foxglove-sdk``, the ``foxglove`` extra): the ROS 2 message definitions and CDR bytes of
``log.mcap``, so Foxglove decodes them as it decodes the file and one layout shows both. The
server holds at most :data:`BACKLOG` messages per viewer and drops the oldest beyond (a slow
viewer loses messages, the loop never waits for it); a step nobody subscribes to is not encoded.
:func:`replay` streams a run folder paced to real time (or ``speed`` times it), which is what
``nsb run --foxglove`` does once the run is simulated; ``nsb live --foxglove`` publishes each
control step as the loop takes it (:meth:`Stream.publish_step`).
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ArgumentError, NSBError
from ..run.folder import RunData
from .scene import Scene, Step, nanoseconds, run_lines, run_step, stamps

if TYPE_CHECKING:
    from ..control.loop import ControlLoop

#: The most messages the server holds for a viewer that does not keep up (then drops the oldest):
#: about 4 s of the paper's run.
BACKLOG = 512
#: At most this long (s) a closing server waits for its viewers to leave: the SDK sends what it
#: holds in the background and has no flush, so a server stopped at once cut a slow viewer's
#: last messages (the verdict) off.
LINGER = 5.0


def address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` as (host, port), the host 127.0.0.1 by default; port 0 lets the system choose."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise ArgumentError("--foxglove", "[HOST:]PORT with a port from 0 to 65535 (0: any free one)",
                            repr(text))
    return (host or "127.0.0.1"), number


def _listener() -> Any:
    """The server's callbacks (the SDK's ServerListener, whose other callbacks do nothing):
    someone subscribed (to anything; to the obstacles, which are sent once to each new
    subscriber), someone unsubscribed."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def __init__(self) -> None:
            self.watched = threading.Event()
            self.obstacles = threading.Event()
            self.left = threading.Event()

        def on_subscribe(self, client: Any, channel: Any) -> None:
            self.watched.set()
            if channel.topic == "/scene/obstacles":
                self.obstacles.set()

        def on_unsubscribe(self, client: Any, channel: Any) -> None:
            self.left.set()

    return Listener()


class Stream:
    """A Foxglove WebSocket server on ``host``:``port`` serving ``scene``'s topics (close it, or
    use it as a context manager)."""

    def __init__(self, scene: Scene, host: str = "127.0.0.1", port: int = 8765) -> None:
        try:
            import foxglove
        except ImportError:
            raise NSBError("--foxglove needs the Foxglove SDK: pip install 'nsbcontrol[foxglove]' "
                           "(from a checkout: pip install -e '.[foxglove]')") from None
        self.scene = scene
        self._context = foxglove.Context()
        self._listener = _listener()
        try:
            self.server = foxglove.start_server(
                name="nsbcontrol", host=host, port=port, context=self._context,
                server_listener=self._listener, message_backlog_size=BACKLOG)
        except Exception as exc:        # the SDK raises its own error types (address in use, …)
            raise NSBError(f"--foxglove {host}:{port}: cannot serve there ({exc})") from None
        self.host = host
        self._channels = {
            topic: foxglove.Channel(topic, message_encoding="cdr", context=self._context,
                                    schema=foxglove.Schema(name=name, encoding="ros2msg", data=text.encode()))
            for topic, (name, text) in scene.topics()}
        self._obstacles = scene.obstacle_markers()

    @property
    def port(self) -> int:
        """The port served on (the one the system chose for port 0)."""
        return int(self.server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def __enter__(self) -> Stream:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        self.close(LINGER if kind is None else 0.0)     # an error or Ctrl-C: at once

    def close(self, linger: float = LINGER) -> None:
        """Stop serving once every viewer has left (unsubscribed, or gone), waiting at most
        ``linger`` seconds for them."""
        deadline = time.monotonic() + linger
        while self.watched() and time.monotonic() < deadline:
            self._listener.left.wait(0.05)
            self._listener.left.clear()
        self.server.stop()

    def wait_for_viewer(self, stop: threading.Event | None = None) -> bool:
        """Wait until a viewer subscribes to a topic (True) or ``stop`` is set (False)."""
        while not self._listener.watched.wait(0.05):
            if stop is not None and stop.is_set():
                return False
        return True

    def publish(self, topic: str, data: bytes, t_ns: int) -> None:
        self._channels[topic].log(data, log_time=t_ns)

    def watched(self) -> bool:
        """Whether any topic has a subscriber now."""
        return any(c.has_sinks() for c in self._channels.values())

    def publish_steps(self, messages: list[tuple[str, list[bytes]]], j: int, t_ns: int) -> None:
        """Step ``j`` of ``messages`` (:meth:`Scene.steps`), at ``t_ns``; the obstacles first to a
        viewer that has just subscribed to them."""
        if self._listener.obstacles.is_set():
            self._listener.obstacles.clear()
            self.publish("/scene/obstacles", self._obstacles, t_ns)
        for topic, encoded in messages:
            self.publish(topic, encoded[j], t_ns)

    def publish_step(self, step: Step) -> None:
        """One control step (a :class:`Step` of one row); the caller asks :meth:`watched` first,
        so that nothing is gathered or encoded while nobody subscribes."""
        self.publish_steps(self.scene.steps(step), 0, nanoseconds(step.t[0]))

    def line(self, t: float, text: str, level: int) -> None:
        """A ``/rosout`` line at time ``t``."""
        self.publish("/rosout", Scene.log(t, text, level), nanoseconds(t))


def replay(run: RunData, stream: Stream, speed: float = 1.0, stop: threading.Event | None = None) -> int:
    """Stream a run folder's steps paced at ``speed`` times real time, its ``/rosout`` lines at
    their times; returns the steps sent (fewer when ``stop`` was set)."""
    if not speed > 0:
        raise ArgumentError("speed", "a positive number", repr(speed))
    stop = stop if stop is not None else threading.Event()
    messages = stream.scene.steps(run_step(run))
    ns = stamps(run.t)[0]
    lines = sorted(run_lines(run))
    start = time.monotonic()
    sent, at = 0, 0
    for j, t_ns in enumerate(ns.tolist()):
        if stop.wait(max(0.0, start + float(run.t[j]) / speed - time.monotonic())):
            break
        stream.publish_steps(messages, j, t_ns)
        while at < len(lines) and (j + 1 == len(ns) or lines[at][0] < float(run.t[j + 1])):
            stream.line(*lines[at])
            at += 1
        sent += 1
    return sent


def loop_step(loop: ControlLoop, j: int) -> Step:
    """Control step ``j`` of a control loop as it logged it (a live run: the measured poses, the
    errors on them), with its controller's slots."""
    log = loop.log
    rows = slice(j, j + 1)
    target = np.full((1, 2), np.nan)
    for lv in log.levels.values():
        if "target_x" in lv.values:
            target = np.array([[lv.values["target_x"][j], lv.values["target_y"][j]]])
    pose = log.pose[rows] if log.truth else log.measured[rows]
    return Step(log.t[rows], pose, log.measured[rows], log.v[rows], log.omega[rows],
                {name: lv.error[rows] for name, lv in log.levels.items()}, target,
                loop.ctrl.slot_points(float(log.t[j]))[None])
