"""ROBOTS.yaml: which link drives which robot, where the poses come from, the live safety policy."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .errors import MissionError
from .mission.schema import Mission
from .yamlfile import line_of, load_yaml, read_text


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


#: A ROS 2 topic name: tokens of letters, digits and underscores not starting with a digit,
#: separated by single slashes, absolute or relative, no trailing slash (``~`` is refused: the
#: node's private namespace would silently rename it).
ROS_NAME = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def _ros_name(value: str | None, what: str) -> str | None:
    if value is not None and (not ROS_NAME.match(value) or "__" in value):
        raise ValueError(f"{what} {value!r} is not a valid ROS 2 name (tokens of letters, digits and "
                         "_ not starting with a digit, separated by single /, no trailing /)")
    return value


class RobotLink(_Strict):
    """A robot's link: a serial ``port``, or ROS 2 topics — a ``topic`` namespace (``/robot0`` →
    ``/robot0/pose`` in, ``/robot0/cmd_vel`` out) and/or its own ``pose_topic`` and ``cmd_topic``
    (needs the ``ros2`` extra)."""

    port: str | None = Field(None, min_length=1, description="Serial port of the robot (e.g. /dev/rfcomm0).")
    topic: str | None = Field(None, description="ROS 2 namespace of the robot (e.g. /robot0).")
    pose_topic: str | None = Field(None, description="ROS 2 pose topic (default {topic}/pose).")
    cmd_topic: str | None = Field(None, description="ROS 2 command topic (default {topic}/cmd_vel).")
    baud: int = Field(115200, strict=True, ge=300, le=4_000_000,
                      description="Baud rate (the Khepera II: 9600 to 115200).")
    timeout: float = Field(0.1, strict=True, gt=0, le=10.0, allow_inf_nan=False,
                           description="Answer timeout, s (at most 10: a link slower than that is gone).")
    retries: int = Field(2, strict=True, ge=0, le=100,
                         description="Retries of a command before the link counts as failed.")

    @model_validator(mode="after")
    def _names(self) -> RobotLink:
        for what in ("topic", "pose_topic", "cmd_topic"):
            _ros_name(getattr(self, what), what)
        return self

    @property
    def ros(self) -> bool:
        return any(x is not None for x in (self.topic, self.pose_topic, self.cmd_topic))

    def topics(self) -> tuple[str, str]:
        """(pose topic, command topic)."""
        ns = (self.topic or "").rstrip("/")
        return (self.pose_topic or f"{ns}/pose", self.cmd_topic or f"{ns}/cmd_vel")


class QosSpec(_Strict):
    """Quality of service of one ROS 2 stream."""

    reliability: Literal["best_effort", "reliable"] = Field(description="Delivery guarantee.")
    depth: int = Field(strict=True, ge=1, le=1000, description="History depth (keep last N).")
    durability: Literal["volatile", "transient_local"] = Field(
        "volatile", description="transient_local: a late subscriber gets the last samples.")


class RosOptions(_Strict):
    """The ROS 2 transport: node, message types, QoS, frames and time."""

    node_name: str = Field("nsbcontrol", description="Name of the runner's node.")
    pose_type: Literal["pose_stamped", "odometry"] = Field(
        "pose_stamped", description="geometry_msgs/PoseStamped or nav_msgs/Odometry poses.")
    cmd_type: Literal["twist", "twist_stamped"] = Field(
        "twist", description="geometry_msgs/Twist or TwistStamped (Jazzy's diff_drive_controller).")
    frame_id: str | None = Field(None, description="Poses must be in this frame (header.frame_id).")
    pose_qos: QosSpec = Field(QosSpec(reliability="best_effort", depth=5, durability="volatile"),
                              description="Poses: sensor-data QoS (as mocap and odometry publish).")
    cmd_qos: QosSpec = Field(QosSpec(reliability="reliable", depth=1, durability="volatile"),
                             description="Commands: reliable, depth 1 (no stale commands queued).")
    use_sim_time: bool = Field(False, description="Follow /clock (a simulator's time), not the wall clock.")

    @model_validator(mode="after")
    def _name(self) -> RosOptions:
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", self.node_name):
            raise ValueError(f"node_name {self.node_name!r} is not a valid ROS 2 node name")
        return self


class UdpPoses(_Strict):
    host: str = Field("127.0.0.1", description="Address to bind (loopback by default).")
    port: int = Field(5600, strict=True, ge=0, le=65535, description="UDP port of the pose datagrams.")
    arena: tuple[tuple[float, float], tuple[float, float]] | None = Field(
        None, description="[[x_min, y_min], [x_max, y_max]] (m): poses outside are rejected. Default: the "
                          "mission's arena task grown by 0.5 m, else ±100 m.")

    def bounds(self, mission: Mission) -> tuple[tuple[float, float], tuple[float, float]]:
        """The box a pose must fall in: this file's, the mission's arena task grown by 0.5 m, or ±100 m."""
        if self.arena is not None:
            return self.arena
        box = next((b for t in mission.tasks if (b := t.spec.box()) is not None), None)
        if box is not None:
            lo, hi = box
            return (lo[0] - 0.5, lo[1] - 0.5), (hi[0] + 0.5, hi[1] + 0.5)
        return (-100.0, -100.0), (100.0, 100.0)


class RobotsFile(_Strict):
    """ROBOTS.yaml: which port drives which robot, where the poses come from, the safety policy."""

    robots: dict[int, RobotLink] = Field(description="Robot index (from 0) → its link.")
    poses: UdpPoses = Field(default_factory=UdpPoses, description="Pose source.")  # type: ignore[arg-type]
    ros: RosOptions = Field(default_factory=RosOptions,  # type: ignore[arg-type]
                            description="The ROS 2 transport's options (robots on topics only).")
    stale_periods: float = Field(3.0, strict=True, gt=0, le=1000, allow_inf_nan=False,
                                 description="A pose older than this many measurement periods is stale.")
    on_failure: Literal["halt", "drop"] = Field(
        "halt", description="Stop everything, or drop the robot as a failure event.")
    start_timeout: float = Field(5.0, strict=True, gt=0, le=3600, allow_inf_nan=False,
                                 description="Time to wait for every pose at the start, s.")
    reply_deadline: float = Field(0.5, strict=True, gt=0, le=1.0, description=(
        "The replies to a period's commands are awaited this fraction of the control period."))
    max_late: int = Field(3, strict=True, ge=1, le=1_000_000, description=(
        "A robot whose replies miss the deadline this many periods in a row counts as failed."))
    max_missed: int = Field(10, strict=True, ge=0, le=1_000_000, description=(
        "The run halts when the control loop has missed more deadlines than this."))


    @model_validator(mode="after")
    def _one_transport(self) -> RobotsFile:
        for i, link in self.robots.items():
            if (link.port is None) == (not link.ros):
                raise ValueError(f"robot {i}: give exactly one of port or topic")
            if link.ros and link.topic is None and (link.pose_topic is None or link.cmd_topic is None):
                raise ValueError(f"robot {i}: without a topic namespace give both pose_topic and cmd_topic")
        kinds = {link.port is None for link in self.robots.values()}
        if len(kinds) > 1:
            raise ValueError("all robots on serial ports, or all on ROS 2 topics, not a mix")
        seen: dict[str, int] = {}
        for i, link in sorted(self.robots.items()):
            for where in ([link.port] if link.port is not None else list(link.topics())):
                if where in seen:
                    raise ValueError(f"robots {seen[where]} and {i} are both on {where}: one link per robot")
                seen[str(where)] = i
        return self

    @property
    def ros2(self) -> bool:
        return any(link.ros for link in self.robots.values())


def load_robots_file(path: str | Path, count: int | None = None) -> RobotsFile:
    """Read ROBOTS.yaml (guarded YAML: no expanding aliases, no duplicated keys); with ``count``,
    also check that it gives a link to exactly the mission's robots 0 … count − 1."""
    p = Path(path)
    data, lines = load_yaml(read_text(p), str(p))
    try:
        config = RobotsFile.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(err["loc"])
        field = ".".join(str(x) for x in loc) or None
        raise MissionError(err["msg"].removeprefix("Value error, "), str(p), line_of(lines, loc),
                           field) from None
    if count is not None:
        missing = sorted(set(range(count)) - set(config.robots))
        unknown = sorted(set(config.robots) - set(range(count)))
        if unknown:
            raise MissionError(f"robot(s) {unknown} are not in the mission (its robots are 0 … {count - 1})",
                               str(p), lines.get(("robots", str(unknown[0]))), "robots")
        if missing:
            raise MissionError(f"no port for robot(s) {missing} of {count}", str(p), lines.get(("robots",)),
                               "robots")
    return config
