"""Benchmark (not a test): the live loop's period, jitter and missed deadlines, parallel links vs one by one.

Five emulated Khepera II at the paper's initial poses, their poses streamed over loopback UDP every
60 ms, the paper's mission driven by ``LiveRunner`` on the wall clock for ``--seconds``. Each link
delay (0 ms, and 45 ms per reply as over Bluetooth) is run twice in the same session: the shipped
transport (every link at once, replies awaited half a period) and the baseline that sends to the
robots one after another, waiting for each reply (``RobotIO.deliver``'s default). With ``--ros``,
the same loop over ROS 2 (Fast DDS on loopback) against the tests' fake robots in another process.
With ``--foxglove``, the shipped transport with no Foxglove stream (the baseline), a stream nobody
watches, a viewer that reads every message and one subscribed to every topic that reads none
(the foxglove extra; the viewers are websockets clients).
Usage: python bench/bench_live.py [--seconds 8] [--delays 0,0.045] [--ros] [--foxglove]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from nsbcontrol.io.emulator import KheperaEmulator
from nsbcontrol.io.khepera2 import Khepera2
from nsbcontrol.io.serial_robots import SerialRobots
from nsbcontrol.io.udp import PoseStreamer, UdpPoseSource
from nsbcontrol.live import LiveRunner, RobotsFile
from nsbcontrol.mission import load_example
from nsbcontrol.robotio import Delivery, RobotIO
from nsbcontrol.robots import Command
from nsbcontrol.sim.result import start_poses


class OneAfterAnother(SerialRobots):
    """The baseline: each robot's command sent and its reply awaited before the next robot's."""

    def deliver(self, command: Command, robots: np.ndarray, deadline: float) -> Delivery:
        return RobotIO.deliver(self, command, robots, deadline)


def run(delay: float, seconds: float, parallel: bool, viewer: str | None = None) -> dict[str, object]:
    """``viewer``: None (no stream), "none" (a stream nobody watches), "reading" or "stalled"."""
    mission = load_example("paper")
    stream, client = None, None
    if viewer is not None:
        from nsbcontrol.export.foxglove import Stream
        from nsbcontrol.export.scene import Scene

        stream = Stream(Scene.of_mission(mission), port=0)
        if viewer != "none":       # a viewer is another process, as Foxglove is
            client = subprocess.Popen([sys.executable, "-c", VIEWER, stream.url, viewer])
            stream.wait_for_viewer()
    emus = [KheperaEmulator(tuple(p), link_delay=delay) for p in start_poses(mission)]
    source = UdpPoseSource(5)
    streamer = PoseStreamer(lambda: {i: tuple(e.pose) for i, e in enumerate(emus)}, source.address, 0.06,
                            noise=0.005, rng=np.random.default_rng(1))
    links = [Khepera2(e.port, robot=i, timeout=0.3) for i, e in enumerate(emus)]
    io = (SerialRobots if parallel else OneAfterAnother)(links, source)
    config = RobotsFile.model_validate({"robots": {i: {"port": e.port} for i, e in enumerate(emus)},
                                        "max_missed": 10_000, "max_late": 10_000})
    try:
        runner = LiveRunner(mission, io, config, Path(tempfile.mkdtemp()) / "run", stream=stream)
        s = runner.run(duration=seconds)
    finally:
        streamer.close()
        io.close()
        for e in emus:
            e.close()
        if client is not None:
            client.kill()
            client.wait(timeout=20)
        if stream is not None:
            stream.close()
    return {**summary_row(s), "late replies": int(sum(s.io["late_replies"]))}


#: A viewer process: subscribes to every topic, then reads every message or (``stalled``) none.
VIEWER = """
import json, sys, threading
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"], open_timeout=30) as ws:
    channels = []
    while not any(c["topic"] == "/rosout" for c in channels):
        msg = ws.recv(timeout=30)
        if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
            channels += json.loads(msg)["channels"]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": k, "channelId": c["id"]}
                                                             for k, c in enumerate(channels)]}))
    if sys.argv[2] == "reading":
        while True:
            ws.recv()
    threading.Event().wait()
"""


def summary_row(s: Any) -> dict[str, object]:
    lp = s.loop
    assert lp is not None
    return {"mean period (ms)": 1e3 * (lp.mean_period or np.nan), "jitter (ms)": 1e3 * (lp.jitter or np.nan),
            "max period (ms)": 1e3 * (lp.max_period or np.nan), "missed": lp.missed_deadlines,
            "steps": lp.steps, "halted": s.halted}


def run_ros(seconds: float) -> dict[str, object]:
    """The paper's mission over ROS 2 against fake robots publishing PoseStamped every 60 ms."""
    from nsbcontrol.io.ros2 import Ros2Robots

    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOCALHOST_ONLY": "1",
           "ROS_DOMAIN_ID": "77"}
    for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "ROS_DOMAIN_ID"):
        os.environ[key] = env[key]
    mission = load_example("paper")
    tmp = Path(tempfile.mkdtemp())
    fake = subprocess.Popen([sys.executable, str(Path(__file__).parents[1] / "tests" / "ros_fake_robots.py"),
                             str(tmp / "fake.json"), json.dumps(start_poses(mission).tolist())], env=env)
    try:
        io = Ros2Robots(5)
        config = RobotsFile.model_validate({"robots": {i: {"topic": f"/robot{i}"} for i in range(5)},
                                            "start_timeout": 30.0, "max_missed": 10_000})
        try:
            s = LiveRunner(mission, io, config, tmp / "run").run(duration=seconds)
        finally:
            io.close()
    finally:
        fake.send_signal(signal.SIGTERM)
        fake.wait(timeout=20)
    return summary_row(s)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--delays", default="0,0.045")
    ap.add_argument("--ros", action="store_true", help="Also run over ROS 2 (needs the ros2 extra).")
    ap.add_argument("--foxglove", action="store_true", help="Also run with Foxglove streams and viewers.")
    args = ap.parse_args()
    if args.foxglove:
        rows = {label: run(0.0, args.seconds, True, viewer) for label, viewer in (
            ("no stream", None), ("nobody watching", "none"), ("a reading viewer", "reading"),
            ("a stalled viewer", "stalled"))}
        print(f"Foxglove, {args.seconds:g} s (target period 200 ms):")
        for mode, r in rows.items():
            print(f"  {mode:18s} " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                               for k, v in r.items()))
        base = rows["no stream"]["jitter (ms)"]
        print("  jitter / no stream: " + ", ".join(
            f"{mode} {float(r['jitter (ms)']) / float(base):.2f}" for mode, r in rows.items()))  # type: ignore[arg-type]
        return
    for delay in (float(d) for d in args.delays.split(",")):
        rows = {mode: run(delay, args.seconds, mode == "parallel")
                for mode in ("parallel", "one after another")}
        print(f"link delay {delay * 1e3:.0f} ms per reply, {args.seconds:g} s (target period 200 ms):")
        for mode, r in rows.items():
            print(f"  {mode:18s} " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                               for k, v in r.items()))
        a, b = rows["parallel"]["missed"], rows["one after another"]["missed"]
        print(f"  missed deadlines: parallel {a}, one after another {b}")
    if args.ros:
        r = run_ros(args.seconds)
        print(f"ROS 2 (Fast DDS, loopback), {args.seconds:g} s: " + ", ".join(
            f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()))


if __name__ == "__main__":
    main()
