"""The ROS 2 transport over a real middleware (Fast DDS from the ros2 extra, loopback only): fake robots
in another process publish poses and integrate the commands they get; `nsb live` drives them."""

from __future__ import annotations

import importlib.util
import itertools
import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml

from nsbcontrol.mission import load_example
from nsbcontrol.run.summary import RunSummary
from nsbcontrol.sim.result import start_poses

from .cases import wait_until

pytestmark = pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="needs the ros2 extra")

HERE = Path(__file__).parent
_domains = itertools.count()


def ros_env() -> dict[str, str]:
    """DDS on loopback, in a domain of its own: each test its own, and each pytest-xdist worker its
    own range of domains (its tests run beside the other workers', on the same topic names)."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    span = max(1, 90 // workers)
    domain = 5 + (worker % workers) * span + (os.getpid() + next(_domains)) % span
    return {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_LOCALHOST_ONLY": "1",
            "ROS_DOMAIN_ID": str(domain), "COLUMNS": "200", "MPLBACKEND": "Agg",
            "RCUTILS_LOGGING_SEVERITY": "ERROR"}


class Fake:
    def __init__(self, status: Path) -> None:
        self.status = status

    def read(self) -> dict[str, Any]:
        try:
            data: dict[str, Any] = json.loads(self.status.read_text())
            return data
        except (OSError, ValueError):
            return {"commands": [], "received": 0}

    def moving(self) -> bool:
        return any(abs(v) > 1e-9 or abs(w) > 1e-9 for v, w in self.read()["commands"])


@contextmanager
def fake_robots(tmp: Path, env: dict[str, str], *options: str) -> Iterator[Fake]:
    poses = start_poses(load_example("paper")).tolist()
    status = tmp / "fake.json"
    log = (tmp / "fake.log").open("w")
    proc = subprocess.Popen([sys.executable, str(HERE / "ros_fake_robots.py"), str(status), json.dumps(poses),
                             *options], env=env, stdout=log, stderr=log)
    try:
        assert wait_until(status.is_file, 60), (tmp / "fake.log").read_text()
        yield Fake(status)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def robots_file(tmp: Path, start_timeout: float = 10.0, **ros: Any) -> Path:
    """Five robots on /robot0 … /robot4. The start waits 10 s by default, room for discovery on a
    loaded machine; a start that can only fail (no fresh pose will come) needs less."""
    path = tmp / "robots.yaml"
    data: dict[str, Any] = {"robots": {i: {"topic": f"/robot{i}"} for i in range(5)},
                            "start_timeout": start_timeout}
    if ros:
        data["ros"] = ros
    path.write_text(yaml.safe_dump(data))
    return path


def live(tmp: Path, env: dict[str, str], robots: Path, *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "nsbcontrol", "live", "paper", "--robots", str(robots),
                             "--out", str(tmp / "run"), *extra], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen[str], timeout: float = 90) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_mid_run_stops_every_robot_and_exits_cleanly(tmp_path: Path, sig: int) -> None:
    """Best-effort PoseStamped in, Twist out: the robots move; a signal sends every robot a zero
    command (read back by the fake robots), the runner exits 1 — not an abort — with its summary."""
    env = ros_env()
    with fake_robots(tmp_path, env) as fake:
        proc = live(tmp_path, env, robots_file(tmp_path))
        moved = wait_until(lambda: fake.moving() or proc.poll() is not None, 60) and fake.moving()
        if not moved:
            code, _, err = finish(proc, 10)
            pytest.fail(f"the robots never moved: {code} {err}")
        proc.send_signal(sig)
        code, _, err = finish(proc)
        assert wait_until(lambda: not fake.moving(), 10)
    assert code == 1, err
    assert "terminate called" not in err and "Traceback" not in err
    assert f"stopped by {signal.Signals(sig).name}" in err
    s = RunSummary.load(tmp_path / "run" / "summary.json")
    assert s.stopped == [0, 1, 2, 3, 4] and s.loop is not None and s.loop.steps > 0


def test_odometry_in_and_twist_stamped_out_from_a_reliable_publisher(tmp_path: Path) -> None:
    """nav_msgs/Odometry poses from a reliable publisher (the best-effort subscription takes them),
    TwistStamped commands: a 3 s run ends normally, the robots got commands and a final zero."""
    env = ros_env()
    with fake_robots(tmp_path, env, "--pose-type", "odometry", "--cmd-type", "twist_stamped",
                     "--reliability", "reliable") as fake:
        code, _, err = finish(live(tmp_path, env, robots_file(tmp_path, pose_type="odometry",
                                                                 cmd_type="twist_stamped"), "--duration", "3"))
        assert wait_until(lambda: fake.read()["received"] >= 5 * 10, 10)
        assert not fake.moving()
    assert code == 0, err
    s = RunSummary.load(tmp_path / "run" / "summary.json")
    assert s.halted is None and s.loop is not None and s.loop.steps == 15 and s.duration == 3.0


@pytest.mark.parametrize("case, fake_opts, ros, expect", [
    ("incompatible QoS", ("--reliability", "best_effort"), {"pose_qos": {"reliability": "reliable", "depth": 5}},
     r"the publishers on /robot0/pose, .*/robot4/pose offer a QoS incompatible with this subscription's "
     r"\(reliability; pose_qos asks reliable, depth 5, volatile\)"),
    ("wrong frame", ("--frame", "odom"), {"frame_id": "world"},
     r"poses arrived in frame\(s\) \['odom'\], expected 'world'"),
    ("stale header stamps", ("--stamp-age", "100"), {"start_timeout": 3.0},
     r"no fresh pose within 3 s for robots 1, 2, 3, 4 and 5 \(ROBOTS.yaml \[0, 1, 2, 3, 4\]\)"),
    ("no pose at all", ("--no-poses",), {"start_timeout": 3.0}, r"no fresh pose within 3 s"),
], ids=["incompatible-qos", "wrong-frame", "stale-stamps", "no-poses"])
def test_start_failures_say_why_and_write_the_summary(tmp_path: Path, case: str, fake_opts: tuple[str, ...],
                                                     ros: dict[str, Any], expect: str) -> None:
    import re

    env = ros_env()
    with fake_robots(tmp_path, env, *fake_opts) as fake:
        code, _, err = finish(live(tmp_path, env, robots_file(tmp_path, **ros)))
        assert not fake.moving()
    assert code == 1, err
    assert "terminate called" not in err and "Traceback" not in err
    assert re.search(expect, err), err
    s = RunSummary.load(tmp_path / "run" / "summary.json")
    assert s.halted is not None and "nothing was moved" in s.halted and s.stopped == [0, 1, 2, 3, 4]


def test_a_signal_during_the_start_wait_ends_at_once(tmp_path: Path) -> None:
    """SIGINT while the runner waits for the first poses (rclpy's own handler is not installed):
    it stops at once, says so, writes its summary, and does not blame the robots."""
    env = ros_env()
    with fake_robots(tmp_path, env, "--no-poses"):
        proc = live(tmp_path, env, robots_file(tmp_path))
        assert wait_until(lambda: (tmp_path / "run" / "mission.yaml").is_file() or proc.poll() is not None, 60)
        proc.send_signal(signal.SIGINT)
        code, _, err = finish(proc, 30)
    assert code == 1 and "stopped by SIGINT before anything moved" in err, err
    assert "no fresh pose" not in err and "Traceback" not in err and "terminate called" not in err
    assert RunSummary.load(tmp_path / "run" / "summary.json").halted == "stopped by SIGINT before anything moved"


def test_sim_time_follows_the_clock_topic(tmp_path: Path) -> None:
    """The fake robots publish /clock from 1000 s and stamp their poses on it: without
    use_sim_time those stamps are decades old and the start fails; with it the run goes through."""
    env = ros_env()
    with fake_robots(tmp_path, env, "--clock"):
        code, _, err = finish(live(tmp_path, env, robots_file(tmp_path, start_timeout=3.0), "--duration", "2"))
        assert code == 1 and "no fresh pose" in err, err
        (tmp_path / "run").rename(tmp_path / "wall")
        code, _, err = finish(live(tmp_path, env, robots_file(tmp_path, use_sim_time=True), "--duration", "2"))
    assert code == 0, err
    s = RunSummary.load(tmp_path / "run" / "summary.json")
    assert s.halted is None and s.loop is not None and s.loop.steps == 10


def test_ros_arguments_are_passed_through(tmp_path: Path) -> None:
    """`-- --ros-args -r __node:=lab_runner` reaches rclpy (a bad one is rclpy's error, in one line)."""
    env = ros_env()
    code, _, err = finish(live(tmp_path, env, robots_file(tmp_path), "--", "--ros-args", "-r"), 60)
    assert code == 2 and "cannot start ROS 2" in err and "Traceback" not in err, err
