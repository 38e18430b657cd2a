"""Optional ROS 2 transport (``pip install 'nsbcontrol[ros2]'`` or a sourced ROS 2 install).

Poses in from ``/robot<i>/pose`` (geometry_msgs/msg/PoseStamped), commands out on
``/robot<i>/cmd_vel`` (geometry_msgs/msg/Twist: linear.x = v, angular.z = ω, body frame, REP 103).
The core never imports ROS: rclpy is imported here, when a :class:`Ros2Robots` is made. For tests
on a machine with ROS, keep DDS on loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (Iron+)
or ``ROS_LOCALHOST_ONLY=1``.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..export.ros_msgs import twist
from ..robots import Command
from ..world import PoseSample, RobotIO


def pose_from_msg(msg: Any) -> tuple[float, float, float, float]:
    """(x, y, θ, stamp) of a PoseStamped (a ROS message, or anything with the same attributes)."""
    p, q = msg.pose.position, msg.pose.orientation
    theta = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return float(p.x), float(p.y), theta, stamp


def twist_fields(v: float, omega: float) -> dict[str, Any]:
    """The fields of the Twist sent for (v, ω)."""
    return twist(v, omega)


class Ros2Robots(RobotIO):
    """Robots behind ROS 2 topics ``{namespace}/pose`` and ``{namespace}/cmd_vel``, one namespace
    per robot (default ``/robot0``, ``/robot1``, …)."""

    def __init__(self, n: int, namespaces: list[str] | None = None, node_name: str = "nsbcontrol") -> None:
        try:
            import rclpy
            from geometry_msgs.msg import PoseStamped, Twist
            from rclpy.executors import SingleThreadedExecutor
        except ImportError:
            raise RobotIOError("the ROS 2 transport needs rclpy: pip install 'nsbcontrol[ros2]' "
                               "or source a ROS 2 installation") from None
        self.n = n
        names = [f"/robot{i}" for i in range(n)] if namespaces is None else list(namespaces)
        self._Twist = Twist
        if not rclpy.ok():
            rclpy.init()
        self._node = rclpy.create_node(node_name)
        self._poses = np.full((n, 3), np.nan)
        self._stamps = np.full(n, np.nan)
        self._received = np.full(n, -np.inf)
        self._lock = threading.Lock()
        self._pubs = [self._node.create_publisher(Twist, f"{ns}/cmd_vel", 10) for ns in names]
        for i, ns in enumerate(names):
            self._node.create_subscription(PoseStamped, f"{ns}/pose",
                                           lambda msg, i=i: self._on_pose(i, msg), 10)
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    def _on_pose(self, i: int, msg: Any) -> None:
        x, y, th, st = pose_from_msg(msg)
        with self._lock:
            self._poses[i] = (x, y, th)
            self._stamps[i] = st
            self._received[i] = time.monotonic()

    def poses(self) -> PoseSample:
        with self._lock:
            return PoseSample(self._poses.copy(), self._stamps.copy(), time.monotonic() - self._received)

    def _publish(self, i: int, v: float, omega: float) -> None:
        msg = self._Twist()
        msg.linear.x, msg.angular.z = float(v), float(omega)
        self._pubs[i].publish(msg)

    def send(self, command: Command, robots: NDArray[np.intp] | None = None) -> None:
        for i in (range(self.n) if robots is None else robots):
            self._publish(int(i), command.v[i], command.omega[i])

    def stop(self, robots: NDArray[np.intp] | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        for i in (range(self.n) if robots is None else robots):
            self._publish(int(i), 0.0, 0.0)
        return []

    def close(self) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
