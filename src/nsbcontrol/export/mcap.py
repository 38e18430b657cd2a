"""``log.mcap``: a run in the ROS 2 MCAP profile, which Foxglove replays and ``ros2 bag`` reads.

Topics (frame ``world``, SI units, REP 103; robots numbered 1…n as in every output a person reads):
``/robot<k>/pose`` (geometry_msgs/msg/PoseStamped, true pose), ``/robot<k>/pose_measured`` (the
controller's input), ``/robot<k>/cmd_vel``
(geometry_msgs/msg/Twist, body frame), ``/scene/obstacles`` (visualization_msgs/msg/MarkerArray:
obstacles and their safety bands, once at t = 0) and ``/scene/robots`` (bodies, and their safety
rings as translucent discs of diameter d, at every control step). Times are simulation time from 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap_ros2.writer import Writer

from ..files import write_atomic
from ..run.folder import RunData
from . import ros_msgs as rm

BLUE = (0.12, 0.47, 0.71, 1.0)
BAND = (0.12, 0.47, 0.71, 0.5)
RING = (0.6, 0.6, 0.6, 0.25)


def _ring(cx: float, cy: float, radius: float, k: int = 48) -> list[tuple[float, float]]:
    a = np.linspace(0, 2 * np.pi, k + 1)
    return list(zip(cx + radius * np.cos(a), cy + radius * np.sin(a), strict=True))


def _band(run: RunData, k: int) -> list[list[tuple[float, float]]]:
    """The safety band of obstacle k (distance d) as closed polylines, from a distance contour."""
    from matplotlib.figure import Figure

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
    cs = Figure().subplots().contour(gx, gy, dist, levels=[d])
    return [[(float(x), float(y)) for x, y in seg] for seg in cs.allsegs[0]]


def write_mcap(run: RunData, path: Path | None = None) -> Path:
    """Write the run as ``log.mcap`` (atomically) and return its path."""
    import io

    path = run.folder / "log.mcap" if path is None else path
    buf = io.BytesIO()
    writer = Writer(buf)
    s_pose = writer.register_msgdef(*rm.POSE_STAMPED)
    s_twist = writer.register_msgdef(*rm.TWIST)
    s_markers = writer.register_msgdef(*rm.MARKER_ARRAY)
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
    writer.write_message("/scene/obstacles", s_markers, {"markers": markers}, log_time=0, publish_time=0)
    r = max(run.model.body_radius, 0.01)
    d = run.safety_distance
    for j, t in enumerate(run.t):
        ns = round(float(t) * 1e9)
        robots = []
        for i in range(run.n):
            x, y, th = run.pose[j, i]
            writer.write_message(f"/robot{i + 1}/pose", s_pose, rm.pose_stamped(t, x, y, th), log_time=ns,
                                 publish_time=ns)
            mx, my, mth = run.measured[j, i]
            writer.write_message(f"/robot{i + 1}/pose_measured", s_pose, rm.pose_stamped(t, mx, my, mth),
                                 log_time=ns, publish_time=ns)
            writer.write_message(f"/robot{i + 1}/cmd_vel", s_twist, rm.twist(run.v[j, i], run.omega[j, i]),
                                 log_time=ns, publish_time=ns)
            robots.append(rm.marker(t, "robots", i, rm.CYLINDER, center=(x, y), scale=(2 * r, 2 * r, 0.03),
                                    color=(0.9, 0.4, 0.1, 1.0)))
            if d is not None:       # a flat translucent disc: one marker, not a ring of 49 points
                robots.append(rm.marker(t, "safety_rings", i, rm.CYLINDER, center=(x, y), scale=(d, d, 0.002),
                                        color=RING))
        writer.write_message("/scene/robots", s_markers, {"markers": robots}, log_time=ns, publish_time=ns)
    writer.finish()  # type: ignore[no-untyped-call]
    write_atomic(path, buf.getvalue())
    return path
