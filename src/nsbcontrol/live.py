"""Run a mission on real robots: the same per-step code as the simulator, in real time, safely.

Every control period the runner reads the latest poses, runs :class:`~nsbcontrol.sim.loop.ControlLoop`
and sends each robot its wheel speeds; it measures its own period, jitter and missed deadlines.
Safety first: before anything moves every robot must answer and every pose be fresh; a robot
whose pose is older than ``stale_periods`` measurement periods, or whose link fails, is stopped
(``D,0,0``) and the run halts (``on_failure: halt``) or goes on without it as a failure event
(``on_failure: drop``); Ctrl-C and SIGTERM stop every robot before the runner exits. The log is
written as it goes (a crash loses at most about a second) in the format of ``nsb run``.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from . import __version__
from .errors import MissionError, RobotIOError
from .mission.build import build_model
from .mission.schema import EventSpec, Mission
from .rundir import make_run_dir, write_mission
from .sim.engine import summarize_loop
from .sim.loop import ControlLoop, run_loop
from .summary import RunSummary
from .world import Clock, RobotIO, WallClock


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RobotLink(_Strict):
    """A robot's link: a serial ``port``, or a ROS 2 ``topic`` namespace (``/robot0`` →
    ``/robot0/pose`` in, ``/robot0/cmd_vel`` out; needs the ``ros2`` extra)."""

    port: str | None = Field(None, description="Serial port of the robot (e.g. /dev/rfcomm0).")
    topic: str | None = Field(None, description="ROS 2 namespace of the robot (e.g. /robot0).")
    baud: int = Field(115200, description="Baud rate (9600 to 115200).")
    timeout: float = Field(0.1, gt=0, description="Answer timeout, s.")
    retries: int = Field(2, ge=0, description="Retries of a command before the link counts as failed.")


class UdpPoses(_Strict):
    host: str = Field("127.0.0.1", description="Address to bind (loopback by default).")
    port: int = Field(5600, ge=0, le=65535, description="UDP port of the pose datagrams.")


class RobotsFile(_Strict):
    """ROBOTS.yaml: which port drives which robot, where the poses come from, the safety policy."""

    robots: dict[int, RobotLink] = Field(description="Robot index (from 0) → its link.")
    poses: UdpPoses = Field(default_factory=UdpPoses, description="Pose source.")  # type: ignore[arg-type]
    stale_periods: float = Field(3.0, gt=0,
                                 description="A pose older than this many measurement periods is stale.")
    on_failure: Literal["halt", "drop"] = Field(
        "halt", description="Stop everything, or drop the robot as a failure event.")
    start_timeout: float = Field(5.0, gt=0, description="Time to wait for every pose at the start, s.")


    @model_validator(mode="after")
    def _one_transport(self) -> RobotsFile:
        for i, link in self.robots.items():
            if (link.port is None) == (link.topic is None):
                raise ValueError(f"robot {i}: give exactly one of port or topic")
        kinds = {link.port is None for link in self.robots.values()}
        if len(kinds) > 1:
            raise ValueError("all robots on serial ports, or all on ROS 2 topics, not a mix")
        return self

    @property
    def ros2(self) -> bool:
        return any(link.topic is not None for link in self.robots.values())


def load_robots_file(path: str | Path) -> RobotsFile:
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
        return RobotsFile.model_validate(data)
    except FileNotFoundError:
        raise MissionError("no such file", str(p)) from None
    except yaml.YAMLError as exc:
        raise MissionError(f"not valid YAML ({exc})", str(p)) from None
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(x) for x in err["loc"]) or None
        raise MissionError(err["msg"].removeprefix("Value error, "), str(p), field=field) from None


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """SIGINT/SIGTERM set the returned event (the loop then stops the robots and exits)."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum: int, frame: object) -> None:
        stop.set()

    for s in old:
        signal.signal(s, handler)
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class LiveRunner:
    """Runs ``mission`` on ``io`` (robots + poses) in real time, logging into ``out``."""

    def __init__(self, mission: Mission, io: RobotIO, config: RobotsFile, out: Path) -> None:
        self.mission, self.io, self.config, self.out = mission, io, config, Path(out)
        self.model = build_model(mission.robots)
        self.T = mission.timing.control_period
        self.stale_after = config.stale_periods * mission.timing.measurement_period
        self.halted: str | None = None

    def _wait_for_poses(self) -> None:
        end = time.monotonic() + self.config.start_timeout
        while time.monotonic() < end:
            if np.all(self.io.poses().age <= self.stale_after):
                return
            time.sleep(0.01)
        stale = np.flatnonzero(~(self.io.poses().age <= self.stale_after))
        raise RobotIOError(f"no fresh pose within {self.config.start_timeout:g} s for robot(s) "
                           f"{stale.tolist()}; nothing was moved")

    def run(self, duration: float | None = None, clock: Clock | None = None) -> RunSummary:
        """Run for ``duration`` s (default: the mission's) on ``clock`` (default: the wall clock,
        stopped by SIGINT/SIGTERM); returns the summary, also written to ``summary.json``."""
        duration = self.mission.duration if duration is None else min(duration, self.mission.duration)
        m = self.mission.model_copy(update={"duration": duration})
        steps = round(duration / self.T)
        make_run_dir(self.out)
        write_mission(self.mission, self.out / "mission.yaml",    # as given, not cut short
                      f"# Live run with nsbcontrol {__version__}: robots driven by ROBOTS.yaml.\n")
        self.io.check()                     # every robot answers before anything moves
        self._wait_for_poses()
        start = self.io.poses().poses.copy()
        loop = ControlLoop(m, self.model, steps, start, truth=False)
        loop.ctrl.compose(0.0, self.model.control_points(start))   # warm the kernels: no late first step
        monitor = loop.safety_monitor()
        log_path = self.out / "log.parquet"
        last_flush = time.monotonic()
        wall = time.perf_counter()
        done = 0

        def flush(count: int, t: float) -> None:
            nonlocal done, last_flush
            done = count
            if time.monotonic() - last_flush >= 1.0:       # incremental: lose ≤ ~1 s
                self._flush(loop, log_path, done)
                last_flush = time.monotonic()

        with stop_on_signals() as stop:
            if clock is None:
                clock = WallClock(self.T, stop)
            try:
                done = run_loop(loop, self.io, clock, monitor,
                                on_sample=lambda j, t, sample: self._check_fresh(sample.age, loop, t),
                                send=lambda cmd, t: self._send(cmd, loop, t), after_step=flush)
                if done < steps or stop.is_set():
                    self.halted = "stopped by a signal"
            except RobotIOError as exc:
                self.halted = str(exc)
            finally:
                failed = self.io.stop()
                self._flush(loop, log_path, done)
        loop.log = loop.log.rows(0, done)
        summary = summarize_loop(
            loop, monitor, start, wall, live=True,
            loop={**clock.report(), "steps": done} if isinstance(clock, WallClock) else None,
            halted=self.halted, stop_failures=[str(e) for e in failed])
        summary.save(self.out / "summary.json")
        return summary

    @staticmethod
    def _flush(loop: ControlLoop, path: Path, stop: int) -> None:
        """Rewrite log.parquet with the steps so far, atomically: a valid file at every moment, so
        a crash (even SIGKILL) loses only the steps since the last flush."""
        if stop:
            loop.log.save(path, stop)

    def _fail(self, robot: int, why: str, loop: ControlLoop, t: float) -> None:
        self.io.stop(np.array([robot]))
        if self.config.on_failure == "halt":
            raise RobotIOError(f"halted: {why}; every robot was stopped", robot)
        if robot not in loop.ctrl.failed:
            loop.ctrl.schedule(EventSpec.model_validate({"at": t, "failure": {"robot": robot}}))

    def _check_fresh(self, age: np.ndarray, loop: ControlLoop, t: float) -> None:
        for i in np.flatnonzero(~(age <= self.stale_after)):
            if int(i) not in loop.ctrl.failed:
                self._fail(int(i), f"the pose of robot {i} is stale ({age[i]:.2f} s old, "
                                   f"limit {self.stale_after:.2f} s)", loop, t)

    def _send(self, cmd: Any, loop: ControlLoop, t: float) -> None:
        working = np.array([i for i in range(loop.n) if i not in loop.ctrl.failed], dtype=np.intp)
        for i in working:
            try:
                self.io.send(cmd, np.array([i]))
            except RobotIOError as exc:
                self._fail(int(i), str(exc), loop, t)
