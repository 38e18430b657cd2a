"""``log.mcap``: a run in the ROS 2 MCAP profile, which Foxglove replays and ``ros2 bag`` reads.

Topics (frame ``world``, SI units, REP 103; robots numbered 1…n as in every output a person reads):
``/robot<k>/pose`` (geometry_msgs/msg/PoseStamped, true pose), ``/robot<k>/pose_measured`` (the
controller's input), ``/robot<k>/cmd_vel``
(geometry_msgs/msg/Twist, body frame), ``/scene/obstacles`` (visualization_msgs/msg/MarkerArray:
obstacles and their safety bands, once at t = 0) and ``/scene/robots`` (bodies, and their safety
rings as translucent discs of diameter d, at every control step). Times are simulation time from 0.
A team of ``LARGE_TEAM`` robots or more has no topic per robot: ``/scene/robots`` holds it as two
SPHERE_LIST markers per step (bodies, rings), which a viewer draws at once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from mcap_ros2.writer import Writer
from numpy.typing import NDArray

from ..files import write_atomic
from ..run.folder import LARGE_TEAM, RunData
from . import ros_msgs as rm

BLUE = (0.12, 0.47, 0.71, 1.0)
BAND = (0.12, 0.47, 0.71, 0.5)
RING = (0.6, 0.6, 0.6, 0.25)


def _ring(cx: float, cy: float, radius: float, k: int = 48) -> list[tuple[float, float]]:
    a = np.linspace(0, 2 * np.pi, k + 1)
    return list(zip(cx + radius * np.cos(a), cy + radius * np.sin(a), strict=True))


def _band(run: RunData, k: int) -> list[list[tuple[float, float]]]:
    """The safety band of obstacle k (distance d) as closed polylines, from a distance contour
    (contourpy's, with matplotlib's algorithm: the lines Fig. 5 draws, without importing matplotlib,
    0.6 s of `nsb run --no-report`)."""
    import contourpy

    d = run.safety_distance
    if d is None:
        return []
    ob = run.obstacles[k]
    lo, hi = ob.vertices.min(axis=0) - d - 0.05, ob.vertices.max(axis=0) + d + 0.05
    o = ob.outline()
    if o.radius:        # a disc's band is a circle
        return [_ring(float(o.points[0, 0]), float(o.points[0, 1]), o.radius + d)]
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 160), np.linspace(lo[1], hi[1], 160))
    dist = ob.distance(np.column_stack([gx.ravel(), gy.ravel()])).distance.reshape(gx.shape)
    lines: Any = contourpy.contour_generator(gx, gy, dist, name="mpl2014", line_type="SeparateCode").lines(d)
    return [[(float(x), float(y)) for x, y in seg] for seg in lines[0]]


class _Template:
    """One message's CDR bytes as mcap_ros2 encodes them, with stand-in values in the fields that
    change from message to message, and where those fields lie: :meth:`fill` writes the values
    of many messages at once (numpy) instead of encoding each message field by field in Python,
    which took most of the time of writing the paper's ``log.mcap``."""

    def __init__(self, data: bytes, fields: dict[str, tuple[str, list[float], int]]) -> None:
        """``fields``: name -> (numpy format, its stand-in values, how often each occurs)."""
        self.data = data
        self.fields: dict[str, tuple[np.dtype[Any], NDArray[np.intp]]] = {}
        for name, (fmt, values, each) in fields.items():
            dt = np.dtype(fmt)
            found = _find(data, dt, values)
            offsets = []
            for v in values:
                if len(found.get(v, [])) != each:
                    raise RuntimeError(f"log.mcap: {name}'s stand-in {v} occurs {len(found.get(v, []))} "
                                       f"times in its message, not {each}")
                offsets += found[v]
            self.fields[name] = (dt, np.array(offsets, dtype=np.intp))

    def fill(self, columns: dict[str, Any]) -> list[bytes]:
        """The messages whose fields take ``columns``: per field an (m,) array (one value for
        all its places) or (m, places) in the order of the stand-ins."""
        m = len(next(iter(columns.values())))
        raw = np.tile(np.frombuffer(self.data, dtype=np.uint8), (m, 1))
        for name, values in columns.items():
            dt, offsets = self.fields[name]
            vals = np.asarray(values, dtype=dt).reshape(m, -1)
            if vals.shape[1] != len(offsets):
                vals = np.repeat(vals, len(offsets), axis=1)
            raw[:, offsets[:, None] + np.arange(dt.itemsize)] = \
                np.ascontiguousarray(vals).view(np.uint8).reshape(m, len(offsets), dt.itemsize)
        return [row.tobytes() for row in raw]


def _find(data: bytes, dt: np.dtype[Any], values: list[float]) -> dict[float, list[int]]:
    """The byte offsets in ``data`` where each of ``values`` lies, as ``dt``, at any alignment."""
    found: dict[float, list[int]] = {}
    size = dt.itemsize
    for a in range(size):
        words = np.frombuffer(data, dtype=dt, count=(len(data) - a) // size, offset=a)
        for k in np.flatnonzero(np.isin(words, values)).tolist():
            found.setdefault(words[k].item(), []).append(a + k * size)
    return {v: sorted(offsets) for v, offsets in found.items()}


def _encoded(schema: tuple[str, str], message: dict[str, Any]) -> bytes:
    """``message`` as mcap_ros2 encodes it (written to a scratch MCAP and read back)."""
    import io

    from mcap.reader import make_reader

    buf = io.BytesIO()
    writer = Writer(buf)
    writer.write_message("/t", writer.register_msgdef(*schema), message, log_time=0, publish_time=0)
    writer.finish()  # type: ignore[no-untyped-call]
    buf.seek(0)
    return bytes(next(iter(make_reader(buf).iter_messages()))[2].data)


#: Stand-in values: none of them is a number a run writes, and each is found exactly where it was put.
_SEC, _NSEC = 1_234_567_891, 987_654_321
_STAND = (-7_777.125, -8_888.375, -9_999.625, -6_666.875)


def write_mcap(run: RunData, path: Path | None = None) -> Path:
    """Write the run as ``log.mcap`` (atomically) and return its path."""
    import io

    from mcap.writer import Writer as McapWriter

    path = run.folder / "log.mcap" if path is None else path
    sx, sy, sz, sw = _STAND
    when = {"sec": _SEC, "nanosec": _NSEC}
    stamp_fields: dict[str, tuple[str, list[float], int]] = {"sec": ("<i4", [_SEC], 1),
                                                              "nanosec": ("<u4", [_NSEC], 1)}
    pose_t = _Template(_encoded(rm.POSE_STAMPED, {
        "header": {"stamp": when, "frame_id": "world"},
        "pose": {"position": {"x": sx, "y": sy, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": sz, "w": sw}}}),
        {**stamp_fields, "x": ("<f8", [sx], 1), "y": ("<f8", [sy], 1), "qz": ("<f8", [sz], 1),
         "qw": ("<f8", [sw], 1)})
    twist_t = _Template(_encoded(rm.TWIST, rm.twist(sx, sy)),
                        {"v": ("<f8", [sx], 1), "omega": ("<f8", [sy], 1)})
    r = max(run.model.body_radius, 0.01)
    d = run.safety_distance
    per_robot = 1 if d is None else 2
    team = run.n >= LARGE_TEAM      # the team as one marker per kind, no topic per robot
    scene = []
    xs, ys = [sx - i for i in range(run.n)], [sy - i for i in range(run.n)]     # robot i's stand-ins
    if team:
        stand_ins = list(zip(xs, ys, strict=True))
        scene.append(rm.marker(0.0, "robots", 0, rm.SPHERE_LIST, points=stand_ins,
                               scale=(2 * r, 2 * r, 0.03), color=(0.9, 0.4, 0.1, 1.0)))
        if d is not None:
            scene.append(rm.marker(0.0, "safety_rings", 0, rm.SPHERE_LIST, points=stand_ins,
                                   scale=(d, d, 0.002), color=RING))
    for i in range(0 if team else run.n):
        scene.append(rm.marker(0.0, "robots", i, rm.CYLINDER, center=(xs[i], ys[i]),
                               scale=(2 * r, 2 * r, 0.03), color=(0.9, 0.4, 0.1, 1.0)))
        if d is not None:       # a flat translucent disc: one marker, not a ring of 49 points
            scene.append(rm.marker(0.0, "safety_rings", i, rm.CYLINDER, center=(xs[i], ys[i]),
                                   scale=(d, d, 0.002), color=RING))
    for m in scene:
        m["header"]["stamp"] = m["texture"]["header"]["stamp"] = when
    scene_t = _Template(_encoded(rm.MARKER_ARRAY, {"markers": scene}), {
        "sec": ("<i4", [_SEC], 2 * len(scene)), "nanosec": ("<u4", [_NSEC], 2 * len(scene)),
        "x": ("<f8", xs, per_robot), "y": ("<f8", ys, per_robot)})

    buf = io.BytesIO()
    writer = McapWriter(buf)
    writer.start(profile="ros2", library="nsbcontrol (mcap, messages encoded by mcap-ros2-support)")
    schemas = {name: writer.register_schema(name, "ros2msg", text.encode())
               for name, text in (rm.POSE_STAMPED, rm.TWIST, rm.MARKER_ARRAY)}

    def channel(topic: str, schema: str) -> int:
        return writer.register_channel(topic, "cdr", schemas[schema])

    markers = []
    for k, ob in enumerate(run.obstacles):
        o = ob.outline()
        if o.radius is not None:       # a disc, or a dot drawn 2 cm across
            dia = 2 * o.radius if o.radius else 0.02
            markers.append(rm.marker(0.0, "obstacles", k, rm.CYLINDER, center=tuple(o.points[0]),
                                     scale=(dia, dia, 0.05), color=BLUE))
        else:
            v = o.points
            pts = [*map(tuple, v), tuple(v[0])] if o.solid else list(map(tuple, v))
            markers.append(rm.marker(0.0, "obstacles", k, rm.LINE_STRIP, points=pts, scale=(0.02, 0, 0),
                                     color=BLUE))
        for b, band in enumerate(_band(run, k)):
            markers.append(rm.marker(0.0, f"safety_band/{k}", b, rm.LINE_STRIP, points=band,
                                     scale=(0.004, 0, 0), color=BAND))
    obstacles = channel("/scene/obstacles", rm.MARKER_ARRAY[0])
    writer.add_message(obstacles, 0, _encoded(rm.MARKER_ARRAY, {"markers": markers}), 0)

    ns = np.array([round(float(t) * 1e9) for t in run.t], dtype=np.int64)     # rm.stamp's rounding
    sec, nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    topics, messages = [], []
    for i in range(0 if team else run.n):
        k = i + 1                   # topics number the robots from 1, as every output a person reads
        for name, poses in (("pose", run.pose[:, i]), ("pose_measured", run.measured[:, i])):
            topics.append(channel(f"/robot{k}/{name}", rm.POSE_STAMPED[0]))
            messages.append(pose_t.fill({"sec": sec, "nanosec": nanosec, "x": poses[:, 0], "y": poses[:, 1],
                                         "qz": np.sin(poses[:, 2] / 2), "qw": np.cos(poses[:, 2] / 2)}))
        topics.append(channel(f"/robot{k}/cmd_vel", rm.TWIST[0]))
        messages.append(twist_t.fill({"v": run.v[:, i], "omega": run.omega[:, i]}))
    topics.append(channel("/scene/robots", rm.MARKER_ARRAY[0]))
    columns = {"sec": sec, "nanosec": nanosec, "x": np.repeat(run.pose[:, :, 0], per_robot, axis=1),
               "y": np.repeat(run.pose[:, :, 1], per_robot, axis=1)}
    messages.append(scene_t.fill(columns))
    for j, t_ns in enumerate(ns.tolist()):
        for topic, encoded in zip(topics, messages, strict=True):
            writer.add_message(topic, t_ns, encoded[j], t_ns)
    writer.finish()  # type: ignore[no-untyped-call]
    write_atomic(path, buf.getvalue())
    return path
