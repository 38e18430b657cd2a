"""Optional ROS 2 transport (``pip install 'nsbcontrol[ros2]'`` or a sourced ROS 2 install).

Per robot, poses in on its pose topic (geometry_msgs/PoseStamped or nav_msgs/Odometry) and commands
out on its command topic (geometry_msgs/Twist or TwistStamped: linear.x = v, angular.z = ω, body
frame, REP 103), each with its own QoS (poses best effort by default, as sensor drivers publish;
commands reliable, depth 1). The core never imports ROS: rclpy is imported here, when a
:class:`Ros2Robots` is made.

Lifecycle: the transport owns its rclpy context, initialised without rclpy's signal handlers (the
runner's own handlers stop the robots on SIGINT/SIGTERM/SIGHUP/SIGQUIT), spins its node in a
thread it joins on :meth:`Ros2Robots.close`, then destroys the node and shuts the context down.
A pose's age is the larger of its age on arrival and its age by its header stamp on the node's
clock (which follows ``/clock`` with ``use_sim_time``); a pose in another frame than the expected
one, or from a publisher whose QoS does not match, is counted and named in the start failure.
For tests on a machine with ROS, keep DDS on loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
"""

from __future__ import annotations

import math
import threading
import time
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..export.ros_msgs import twist
from ..robotio import PoseSample, RobotIO
from ..robots import Command

if TYPE_CHECKING:
    from ..robots_file import QosSpec, RosOptions


def pose_from_msg(msg: Any) -> tuple[float, float, float, float]:
    """(x, y, θ, stamp) of a PoseStamped or an Odometry (a ROS message, or anything with the same
    attributes)."""
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    p, q = pose.position, pose.orientation
    theta = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return float(p.x), float(p.y), theta, stamp


def twist_fields(v: float, omega: float) -> dict[str, Any]:
    """The fields of the Twist sent for (v, ω)."""
    return twist(v, omega)


def _qos(spec: QosSpec) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if spec.reliability == "best_effort"
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local"
                      else DurabilityPolicy.VOLATILE)


class Ros2Robots(RobotIO):
    """Robots behind ROS 2 topics: ``topics[i]`` = (pose topic, command topic) of robot i
    (default ``/robot<i>/pose`` and ``/robot<i>/cmd_vel``); ``options`` as in ROBOTS.yaml's
    ``ros``; ``ros_args`` are passed to rclpy (``--ros-args -r …``)."""

    def __init__(self, n: int, topics: list[tuple[str, str]] | None = None, options: RosOptions | None = None,
                 ros_args: list[str] | None = None) -> None:
        from ..robots_file import RosOptions

        try:
            import rclpy
            from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
            from nav_msgs.msg import Odometry
            from rclpy.context import Context
            from rclpy.event_handler import SubscriptionEventCallbacks
            from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
            from rclpy.parameter import Parameter
            from rclpy.signals import SignalHandlerOptions
        except ImportError as exc:
            raise RobotIOError(f"the ROS 2 transport needs rclpy and its messages ({exc}): pip install "
                               "'nsbcontrol[ros2]' or source a ROS 2 installation") from None
        self.n = n
        self.options = opts = options if options is not None else RosOptions.model_validate({})
        self.topics = topics if topics is not None else [(f"/robot{i}/pose", f"/robot{i}/cmd_vel")
                                                         for i in range(n)]
        self._stamped = opts.cmd_type == "twist_stamped"
        self._Cmd = TwistStamped if self._stamped else Twist
        self._context = Context()
        try:
            rclpy.init(args=["nsb", *(ros_args or [])], context=self._context,
                       signal_handler_options=SignalHandlerOptions.NO)
            overrides = [Parameter("use_sim_time", Parameter.Type.BOOL, True)] if opts.use_sim_time else []
            self._node = rclpy.create_node(opts.node_name, context=self._context,
                                           parameter_overrides=overrides)
        except Exception as exc:   # rclpy's own errors (a missing RMW library, bad --ros-args)
            self._context.try_shutdown()
            raise RobotIOError(f"cannot start ROS 2 ({type(exc).__name__}: {exc})") from None
        self._poses = np.full((n, 3), np.nan)
        self._stamps = np.full(n, np.nan)
        self._received = np.full(n, -np.inf)
        self.wrong_frame: dict[str, int] = {}
        self.incompatible: dict[int, str] = {}
        self.unstamped = 0
        self._lock = threading.Lock()
        self._pubs = [self._node.create_publisher(self._Cmd, cmd, _qos(opts.cmd_qos))
                      for _, cmd in self.topics]
        msg_type = Odometry if opts.pose_type == "odometry" else PoseStamped
        for i, (pose, _) in enumerate(self.topics):
            events = SubscriptionEventCallbacks(incompatible_qos=partial(self._on_incompatible, i))
            self._node.create_subscription(msg_type, pose, partial(self._on_pose, i), _qos(opts.pose_qos),
                                           event_callbacks=events)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._shutdown_error = ExternalShutdownException

        def spin() -> None:
            while not self._stop.is_set() and self._context.ok():
                try:
                    self._executor.spin_once(timeout_sec=0.05)
                except (self._shutdown_error, KeyboardInterrupt):
                    return

        self._thread = threading.Thread(target=spin, name="ros2-spin", daemon=True)
        self._thread.start()

    # -- poses -----------------------------------------------------------------------------------
    def _now(self) -> float:
        """The node's clock, s (ROS time: the wall clock, or /clock with use_sim_time)."""
        return float(self._node.get_clock().now().nanoseconds) * 1e-9

    def _on_pose(self, i: int, msg: Any) -> None:
        frame = str(msg.header.frame_id)
        want = self.options.frame_id
        with self._lock:
            if want is not None and frame != want:
                self.wrong_frame[frame] = self.wrong_frame.get(frame, 0) + 1
                return
            x, y, th, st = pose_from_msg(msg)
            if st == 0.0:
                self.unstamped += 1
            self._poses[i] = (x, y, th)
            self._stamps[i] = st
            self._received[i] = time.monotonic()

    def _on_incompatible(self, i: int, info: Any) -> None:
        kind = str(getattr(info.last_policy_kind, "name", info.last_policy_kind))
        policy = kind.upper().removeprefix("RMW_QOS_POLICY_").removesuffix("_QOS_POLICY").lower()
        with self._lock:
            self.incompatible[i] = policy

    def poses(self) -> PoseSample:
        now = self._now()
        with self._lock:
            age = time.monotonic() - self._received
            stamped = np.isfinite(self._stamps) & (self._stamps > 0.0)
            by_stamp = np.where(stamped, now - np.where(stamped, self._stamps, 0.0), -np.inf)
            return PoseSample(self._poses.copy(), self._stamps.copy(), np.fmax(age, by_stamp))

    def missing_poses(self, robots: list[int]) -> str:
        """Why these robots have no fresh pose, as far as the transport knows (for the start failure)."""
        with self._lock:
            why = []
            for policy in sorted({self.incompatible[i] for i in robots if i in self.incompatible}):
                topics = [self.topics[i][0] for i in robots if self.incompatible.get(i) == policy]
                why.append(f"the publishers on {', '.join(topics)} offer a QoS incompatible with this "
                           f"subscription's ({policy}; pose_qos asks {self.options.pose_qos.reliability}, "
                           f"depth {self.options.pose_qos.depth}, {self.options.pose_qos.durability})")
            if self.wrong_frame:
                why.append(f"poses arrived in frame(s) {sorted(self.wrong_frame)}, expected "
                           f"{self.options.frame_id!r}")
        return "; ".join(why)

    def time_source(self) -> Any:
        return self._now if self.options.use_sim_time else None

    # -- commands --------------------------------------------------------------------------------
    def _publish(self, i: int, v: float, omega: float) -> None:
        msg = self._Cmd()
        body = msg.twist if self._stamped else msg
        if self._stamped:
            msg.header.stamp = self._node.get_clock().now().to_msg()
            msg.header.frame_id = "base_link"
        body.linear.x, body.angular.z = float(v), float(omega)
        self._pubs[i].publish(msg)

    def send(self, command: Command, robots: NDArray[np.intp] | None = None) -> None:
        for i in (range(self.n) if robots is None else robots):
            self._publish(int(i), command.v[i], command.omega[i])

    def stop(self, robots: NDArray[np.intp] | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        failed = []
        for i in (range(self.n) if robots is None else robots):
            try:
                self._publish(int(i), 0.0, 0.0)
            except Exception as exc:          # a context already shut down, a destroyed publisher
                failed.append(RobotIOError(f"the zero command could not be published ({exc})", int(i)))
        return failed

    def report(self) -> dict[str, Any]:
        with self._lock:
            return {"ros": {"wrong_frame": dict(self.wrong_frame), "unstamped": self.unstamped,
                            "incompatible_qos": {str(k): v for k, v in self.incompatible.items()}}}

    def close(self) -> None:
        """Join the spin thread, destroy the node, shut the context down (idempotent)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        self._context.try_shutdown()
