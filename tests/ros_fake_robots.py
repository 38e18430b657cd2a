"""Fake ROS 2 robots for the tests (a separate process): publish poses, integrate the commands received.

Each robot i publishes its pose on /robot<i>/pose (PoseStamped or Odometry, best effort or
reliable, in a given frame, stamped now or some seconds ago, or not at all) every 60 ms and
integrates the unicycle commands it receives on /robot<i>/cmd_vel (Twist or TwistStamped). With
--clock it also publishes /clock, starting at 1000 s, and stamps its poses on that clock. Its last
command per robot and the number of commands received are written atomically to --status as JSON
every 50 ms. Usage: python ros_fake_robots.py STATUS POSES_JSON [options]; SIGTERM ends it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import threading
import time

import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("status")
    ap.add_argument("poses")
    ap.add_argument("--reliability", default="best_effort")
    ap.add_argument("--pose-type", default="pose_stamped")
    ap.add_argument("--cmd-type", default="twist")
    ap.add_argument("--frame", default="world")
    ap.add_argument("--stamp-age", type=float, default=0.0)
    ap.add_argument("--no-poses", action="store_true")
    ap.add_argument("--clock", action="store_true")
    args = ap.parse_args()
    poses = [list(p) for p in json.loads(args.poses)]
    n = len(poses)
    rclpy.init()
    node = rclpy.create_node("fake_robots")
    rel = ReliabilityPolicy.BEST_EFFORT if args.reliability == "best_effort" else ReliabilityPolicy.RELIABLE
    pose_qos = QoSProfile(depth=5, reliability=rel)
    msg_type = Odometry if args.pose_type == "odometry" else PoseStamped
    pubs = [node.create_publisher(msg_type, f"/robot{i}/pose", pose_qos) for i in range(n)]
    commands = [[0.0, 0.0] for _ in range(n)]
    count = [0]
    lock = threading.Lock()

    def on_cmd(i: int, msg: object) -> None:
        body = msg.twist if hasattr(msg, "twist") else msg  # type: ignore[attr-defined]
        with lock:
            commands[i] = [float(body.linear.x), float(body.angular.z)]
            count[0] += 1

    cmd_type = TwistStamped if args.cmd_type == "twist_stamped" else Twist
    for i in range(n):
        node.create_subscription(cmd_type, f"/robot{i}/cmd_vel", lambda m, i=i: on_cmd(i, m),
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    clock_pub = node.create_publisher(Clock, "/clock", 10) if args.clock else None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def spin() -> None:
        while not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)

    spinner = threading.Thread(target=spin)
    spinner.start()
    t0 = time.monotonic()
    dt = 0.06
    last_status = 0.0
    while not stop.is_set():
        now = time.monotonic()
        sim = 1000.0 + (now - t0)
        stamp = (sim if args.clock else time.time()) - args.stamp_age
        if clock_pub is not None:
            c = Clock()
            c.clock.sec, c.clock.nanosec = int(sim), int((sim % 1) * 1e9)
            clock_pub.publish(c)
        with lock:
            for i, p in enumerate(poses):
                v, w = commands[i]
                p[0] += v * math.cos(p[2]) * dt
                p[1] += v * math.sin(p[2]) * dt
                p[2] += w * dt
            snapshot = {"commands": [list(c) for c in commands], "received": count[0]}
        if not args.no_poses:
            for i, (x, y, th) in enumerate(poses):
                msg = msg_type()
                msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int((stamp % 1) * 1e9)
                msg.header.frame_id = args.frame
                pose = msg.pose.pose if args.pose_type == "odometry" else msg.pose
                pose.position.x, pose.position.y = x, y
                pose.orientation.z, pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
                pubs[i].publish(msg)
        if now - last_status > 0.05:
            tmp = args.status + ".tmp"
            with open(tmp, "w") as fh:
                json.dump(snapshot, fh)
            os.replace(tmp, args.status)
            last_status = now
        stop.wait(dt)
    spinner.join()                  # a node destroyed while it spins aborts the process
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
