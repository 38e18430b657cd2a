"""``log.mcap``: a run in the ROS 2 MCAP profile, which Foxglove replays and ``ros2 bag`` reads.

Its topics and messages are :mod:`nsbcontrol.export.scene`'s, the ones ``--foxglove`` streams
live, so one Foxglove layout shows both.
"""

from __future__ import annotations

from pathlib import Path

from ..files import write_atomic
from ..run.folder import RunData
from .scene import RING, Scene, nanoseconds, run_lines, run_step, stamps

__all__ = ["RING", "write_mcap"]


def write_mcap(run: RunData, path: Path | None = None) -> Path:
    """Write the run as ``log.mcap`` (atomically) and return its path."""
    import io

    from mcap.writer import Writer as McapWriter

    path = run.folder / "log.mcap" if path is None else path
    scene = Scene.of(run)
    buf = io.BytesIO()
    writer = McapWriter(buf)
    writer.start(profile="ros2", library="nsbcontrol (mcap, messages encoded by mcap-ros2-support)")
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    for topic, (name, text) in scene.topics():
        if name not in schemas:
            schemas[name] = writer.register_schema(name, "ros2msg", text.encode())
        channels[topic] = writer.register_channel(topic, "cdr", schemas[name])
    writer.add_message(channels["/scene/obstacles"], 0, scene.obstacle_markers(), 0)
    ns = stamps(run.t)[0]
    steps = scene.steps(run_step(run))
    lines = sorted(run_lines(run))
    at = 0
    for j, t_ns in enumerate(ns.tolist()):
        for topic, encoded in steps:
            writer.add_message(channels[topic], t_ns, encoded[j], t_ns)
        while at < len(lines) and (j + 1 == len(ns) or nanoseconds(lines[at][0]) < ns[j + 1]):
            t, text, level = lines[at]
            t_line = nanoseconds(t)
            writer.add_message(channels["/rosout"], t_line, Scene.log(t, text, level), t_line)
            at += 1
    writer.finish()  # type: ignore[no-untyped-call]
    write_atomic(path, buf.getvalue())
    return path
