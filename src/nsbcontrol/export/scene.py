"""The topics a run is recorded on (``log.mcap``) and streamed on (Foxglove, live), and their messages.

One set of topics and ROS 2 message definitions serves the file and the stream, so a Foxglove layout
works for both (frame ``world``, SI units, REP 103; robots numbered 1…n as in every output a person
reads; times are the run's, from 0):

- ``/robot<k>/pose`` (geometry_msgs/msg/PoseStamped: the true pose of a simulation, the measured
  one of a live run), ``/robot<k>/pose_measured`` (the controller's input), ``/robot<k>/cmd_vel``
  (geometry_msgs/msg/Twist, body frame);
- ``/scene/obstacles`` (visualization_msgs/msg/MarkerArray: obstacles and their safety bands, once
  at t = 0), ``/scene/robots`` (bodies, and their safety rings as translucent discs of diameter d)
  and ``/scene/targets`` (the barycenter target and the formation's slots), at every control step;
- ``/task_errors/<task>`` (std_msgs/msg/Float64: the task's error norm, m, on the true poses where
  they are known) at every control step, for plots;
- ``/rosout`` (rcl_interfaces/msg/Log): each phase's start (its event) and the verdict.

A team of ``LARGE_TEAM`` robots or more has no topic per robot: ``/scene/robots`` holds it as two
SPHERE_LIST markers per step (bodies, rings), which a viewer draws at once.

Each message type is encoded once by mcap_ros2 with stand-in values in the fields that change
(:class:`_Template`); the messages of a run are those bytes with the stand-ins overwritten, many
at once (numpy), which is what makes writing ``log.mcap`` and streaming a step cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..mission.schema import Mission
from ..obstacles import Obstacle
from ..run.folder import LARGE_TEAM, RunData
from ..run.summary import RunSummary
from . import ros_msgs as rm

FloatArray = NDArray[np.float64]

BLUE = (0.12, 0.47, 0.71, 1.0)
BAND = (0.12, 0.47, 0.71, 0.5)
RING = (0.6, 0.6, 0.6, 0.25)
ORANGE = (0.9, 0.4, 0.1, 1.0)
GREEN = (0.17, 0.63, 0.17, 1.0)
SLOT = (0.17, 0.63, 0.17, 0.6)

#: rcl_interfaces/msg/Log levels
INFO, WARN = 20, 30


def _ring(cx: float, cy: float, radius: float, k: int = 48) -> list[tuple[float, float]]:
    a = np.linspace(0, 2 * np.pi, k + 1)
    return list(zip(cx + radius * np.cos(a), cy + radius * np.sin(a), strict=True))


def _band(ob: Obstacle, d: float | None) -> list[list[tuple[float, float]]]:
    """The safety band of an obstacle (distance d) as closed polylines, from a distance contour
    (contourpy's, with matplotlib's algorithm: the lines Fig. 5 draws, without importing matplotlib,
    0.6 s of `nsb run --no-report`)."""
    import contourpy

    if d is None:
        return []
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


def encoded(schema: tuple[str, str], message: dict[str, Any]) -> bytes:
    """``message`` as mcap_ros2 encodes it (written to a scratch MCAP and read back)."""
    import io

    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf)
    writer.write_message("/t", writer.register_msgdef(*schema), message, log_time=0, publish_time=0)
    writer.finish()  # type: ignore[no-untyped-call]
    buf.seek(0)
    return bytes(next(iter(make_reader(buf).iter_messages()))[2].data)


#: Stand-in values: none of them is a number a run writes, and each is found exactly where it was
#: put (their fractions differ, so robot i's of one field never equals robot j's of another).
_SEC, _NSEC = 1_234_567_891, 987_654_321
_STAND = (-7_777.125, -8_888.375, -9_999.625, -6_666.875)
_TARGET = (-5_555.25, -4_444.75)


def stamps(t: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Times ``t`` (s) as nanoseconds and as ROS stamps (sec, nanosec), with rm.stamp's rounding."""
    ns = np.array([nanoseconds(x) for x in np.atleast_1d(np.asarray(t, dtype=np.float64)).tolist()],
                  dtype=np.int64)
    return ns, ns // 1_000_000_000, ns % 1_000_000_000


def nanoseconds(t: float) -> int:
    """A time (s) in nanoseconds, rounded as rm.stamp rounds it."""
    return round(float(t) * 1e9)


@dataclass
class Step:
    """What one or more control steps show: times (J,), true and measured poses (J, n, 3),
    commands (J, n), task errors (name -> (J,)), the barycenter target (J, 2) and the slots (J, n, 2)."""

    t: FloatArray
    pose: FloatArray
    measured: FloatArray
    v: FloatArray
    omega: FloatArray
    errors: dict[str, FloatArray]
    target: FloatArray
    slots: FloatArray


class Scene:
    """The topics of a team of ``n`` robots of body radius ``radius`` keeping ``d`` (None: no
    clearance) among ``obstacles``, whose tasks are ``tasks``; the messages of its steps."""

    def __init__(self, n: int, radius: float, d: float | None, obstacles: Sequence[Obstacle],
                 tasks: Sequence[str]) -> None:
        self.n, self.d, self.obstacles, self.tasks = n, d, list(obstacles), list(tasks)
        self.team = n >= LARGE_TEAM      # the team as one marker per kind, no topic per robot
        r = max(radius, 0.01)
        sx, sy, sz, sw = _STAND
        when = {"sec": _SEC, "nanosec": _NSEC}
        stamp_fields: dict[str, tuple[str, list[float], int]] = {"sec": ("<i4", [_SEC], 1),
                                                                  "nanosec": ("<u4", [_NSEC], 1)}
        self._pose = _Template(encoded(rm.POSE_STAMPED, {
            "header": {"stamp": when, "frame_id": "world"},
            "pose": {"position": {"x": sx, "y": sy, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": sz, "w": sw}}}),
            {**stamp_fields, "x": ("<f8", [sx], 1), "y": ("<f8", [sy], 1), "qz": ("<f8", [sz], 1),
             "qw": ("<f8", [sw], 1)})
        self._twist = _Template(encoded(rm.TWIST, rm.twist(sx, sy)),
                                {"v": ("<f8", [sx], 1), "omega": ("<f8", [sy], 1)})
        self._float = _Template(encoded(rm.FLOAT64, {"data": sx}), {"data": ("<f8", [sx], 1)})
        self._per_robot = 1 if d is None else 2
        scene = []
        xs, ys = [sx - i for i in range(n)], [sy - i for i in range(n)]     # robot i's stand-ins
        if self.team:
            stand_ins = list(zip(xs, ys, strict=True))
            scene.append(rm.marker(0.0, "robots", 0, rm.SPHERE_LIST, points=stand_ins,
                                   scale=(2 * r, 2 * r, 0.03), color=ORANGE))
            if d is not None:
                scene.append(rm.marker(0.0, "safety_rings", 0, rm.SPHERE_LIST, points=stand_ins,
                                       scale=(d, d, 0.002), color=RING))
        for i in range(0 if self.team else n):
            scene.append(rm.marker(0.0, "robots", i, rm.CYLINDER, center=(xs[i], ys[i]),
                                   scale=(2 * r, 2 * r, 0.03), color=ORANGE))
            if d is not None:       # a flat translucent disc: one marker, not a ring of 49 points
                scene.append(rm.marker(0.0, "safety_rings", i, rm.CYLINDER, center=(xs[i], ys[i]),
                                       scale=(d, d, 0.002), color=RING))
        for m in scene:
            m["header"]["stamp"] = m["texture"]["header"]["stamp"] = when
        self._robots = _Template(encoded(rm.MARKER_ARRAY, {"markers": scene}), {
            "sec": ("<i4", [_SEC], 2 * len(scene)), "nanosec": ("<u4", [_NSEC], 2 * len(scene)),
            "x": ("<f8", xs, self._per_robot), "y": ("<f8", ys, self._per_robot)})
        qx, qy = [sz - i for i in range(n)], [sw - i for i in range(n)]      # slot i's stand-ins
        targets = [rm.marker(0.0, "target", 0, rm.SPHERE, center=_TARGET, scale=(0.04, 0.04, 0.04),
                             color=GREEN),
                   rm.marker(0.0, "slots", 0, rm.SPHERE_LIST, points=list(zip(qx, qy, strict=True)),
                             scale=(0.025, 0.025, 0.025), color=SLOT)]
        for m in targets:
            m["header"]["stamp"] = m["texture"]["header"]["stamp"] = when
        self._targets = _Template(encoded(rm.MARKER_ARRAY, {"markers": targets}), {
            "sec": ("<i4", [_SEC], 2 * len(targets)), "nanosec": ("<u4", [_NSEC], 2 * len(targets)),
            "tx": ("<f8", [_TARGET[0]], 1), "ty": ("<f8", [_TARGET[1]], 1),
            "qx": ("<f8", qx, 1), "qy": ("<f8", qy, 1)})

    @classmethod
    def of(cls, run: RunData) -> Scene:
        """The scene of a run folder's team, obstacles and tasks."""
        return cls(run.n, run.model.body_radius, run.safety_distance, run.obstacles, list(run.log.levels))

    @classmethod
    def of_mission(cls, mission: Mission) -> Scene:
        """The scene of a run of ``mission`` (its layout resolved): the levels its loop logs."""
        from ..control.controller import MissionController
        from ..mission.build import build_model, build_obstacles
        from ..run.log import Log

        model = build_model(mission.robots)
        clearance = mission.clearance()
        levels = list(Log.levels_for(MissionController(mission, model).stack(), 1, mission.robots.count))
        return cls(mission.robots.count, model.body_radius,
                   None if clearance is None else float(clearance.distance), build_obstacles(mission), levels)

    # -- the topics ---------------------------------------------------------------------------------
    def topics(self) -> list[tuple[str, tuple[str, str]]]:
        """Every topic with its message definition (name, msgdef text), in the order written."""
        out = [("/scene/obstacles", rm.MARKER_ARRAY)]
        for i in range(0 if self.team else self.n):
            k = i + 1                   # topics number the robots from 1, as every output a person reads
            out += [(f"/robot{k}/pose", rm.POSE_STAMPED), (f"/robot{k}/pose_measured", rm.POSE_STAMPED),
                    (f"/robot{k}/cmd_vel", rm.TWIST)]
        out += [("/scene/robots", rm.MARKER_ARRAY), ("/scene/targets", rm.MARKER_ARRAY)]
        out += [(f"/task_errors/{name}", rm.FLOAT64) for name in self.tasks]
        out.append(("/rosout", rm.LOG))
        return out

    # -- the messages -------------------------------------------------------------------------------
    def obstacle_markers(self) -> bytes:
        """``/scene/obstacles``: every obstacle and its safety band."""
        markers = []
        for k, ob in enumerate(self.obstacles):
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
            for b, band in enumerate(_band(ob, self.d)):
                markers.append(rm.marker(0.0, f"safety_band/{k}", b, rm.LINE_STRIP, points=band,
                                         scale=(0.004, 0, 0), color=BAND))
        return encoded(rm.MARKER_ARRAY, {"markers": markers})

    def steps(self, s: Step) -> list[tuple[str, list[bytes]]]:
        """Each step topic with its messages at the times ``s.t`` (one per step), in the order of
        :meth:`topics`."""
        _, sec, nanosec = stamps(s.t)
        out: list[tuple[str, list[bytes]]] = []
        for i in range(0 if self.team else self.n):
            k = i + 1
            for name, poses in (("pose", s.pose[:, i]), ("pose_measured", s.measured[:, i])):
                out.append((f"/robot{k}/{name}", self._pose.fill({
                    "sec": sec, "nanosec": nanosec, "x": poses[:, 0], "y": poses[:, 1],
                    "qz": np.sin(poses[:, 2] / 2), "qw": np.cos(poses[:, 2] / 2)})))
            out.append((f"/robot{k}/cmd_vel", self._twist.fill({"v": s.v[:, i], "omega": s.omega[:, i]})))
        out.append(("/scene/robots", self._robots.fill({
            "sec": sec, "nanosec": nanosec, "x": np.repeat(s.pose[:, :, 0], self._per_robot, axis=1),
            "y": np.repeat(s.pose[:, :, 1], self._per_robot, axis=1)})))
        # a robot without a slot (failed, or no formation) has its dot under the target's
        slots = np.where(np.isfinite(s.slots), s.slots, s.target[:, None, :])
        target = np.nan_to_num(s.target)
        slots = np.nan_to_num(slots)
        out.append(("/scene/targets", self._targets.fill({
            "sec": sec, "nanosec": nanosec, "tx": target[:, 0], "ty": target[:, 1],
            "qx": slots[:, :, 0], "qy": slots[:, :, 1]})))
        for name in self.tasks:
            out.append((f"/task_errors/{name}", self._float.fill({"data": s.errors[name]})))
        return out

    @staticmethod
    def log(t: float, text: str, level: int = INFO) -> bytes:
        """``/rosout``: a line ``text`` at time ``t`` (s)."""
        return encoded(rm.LOG, {"stamp": rm.stamp(t), "level": level, "name": "nsbcontrol", "msg": text,
                                "file": "", "function": "", "line": 0})


def run_step(run: RunData) -> Step:
    """Every control step of a run folder as one :class:`Step`."""
    from ..control.controller import phase_offsets

    truth = run.log.truth
    errors = {name: np.asarray(lv.true_error if truth and not lv.set_based else lv.error, dtype=np.float64)
              for name, lv in run.log.levels.items()}
    target = run.barycenter_target
    offsets = phase_offsets(run.mission)
    k = np.clip(np.asarray(run.log.phase, dtype=np.intp), 0, len(offsets) - 1)
    slots = target[:, None, :] + np.stack(offsets)[k]
    return Step(run.t, run.pose, run.measured, run.v, run.omega, errors, target, slots)


def phase_line(k: int, start: float, event: str | None) -> str:
    """The ``/rosout`` line of phase k's start (s) and the event that started it."""
    return f"phase {k} starts at {start:g} s: {event or 'event'}"


def run_lines(run: RunData) -> list[tuple[float, str, int]]:
    """The ``/rosout`` lines of a run: each phase's start and the verdict (time, text, level)."""
    lines = []
    for k, ph in enumerate(run.summary.phases):
        if k:
            lines.append((float(ph.start), phase_line(k, ph.start, ph.event), INFO))
    end = float(run.t[-1]) if len(run.t) else 0.0
    lines.append((end, *verdict_line(run.summary)))
    return lines


def verdict_line(summary: RunSummary) -> tuple[str, int]:
    """The ``/rosout`` line of a run's verdict and its level (a warning when it failed)."""
    ok, verdict = summary.verdict()
    return f"verdict: {verdict}", INFO if ok else WARN
