"""Run a mission on real robots: the same per-step code as the simulator, in real time, safely.

Every control period the runner reads the latest poses, runs :class:`~nsbcontrol.control.loop.ControlLoop`
and sends every robot its wheel speeds at once, waiting for the replies until a deadline; it
measures its own period, jitter and missed deadlines. Safety first: before anything moves every
robot must answer, every pose be fresh and every kernel be compiled; a robot whose pose is stale,
whose link fails or whose replies keep missing their deadline halts the run (``on_failure: halt``)
or is dropped as a failure event and sent zero speeds until one is confirmed (``on_failure:
drop``; a run with no robot left halts). On any halt — and on SIGINT, SIGTERM, SIGHUP (a closed
terminal, a dropped SSH session) or SIGQUIT — the healthy robots are stopped first, all at once,
then the failed links are retried; the summary says which robots were confirmed stopped and which
may still be moving. A Khepera II has no command watchdog: if this process dies without running
its stops (SIGKILL, a power cut, a crash of the PC), the robots keep their last speeds. The log is
written as it goes (a crash loses at most about a second) in the format of ``nsb run``.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .control.loop import ControlLoop, run_loop, summarize_loop
from .errors import RobotIOError
from .mission.build import build_model
from .mission.schema import EventSpec, Mission
from .numbering import robot, robots
from .robotio import Clock, RobotIO, WallClock
from .robots_file import RobotsFile
from .run.folder import make_run_dir, write_mission
from .run.summary import RunSummary
from .version import __version__

if TYPE_CHECKING:
    from .export.foxglove import Stream

#: Every signal that asks the process to end and can be caught: each stops the robots first.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                     if hasattr(signal, name))


class StopEvent(threading.Event):
    """Set by a stop signal; ``signal`` is its name ("a signal" until one came)."""

    signal = "a signal"


@contextmanager
def stop_on_signals() -> Iterator[StopEvent]:
    """SIGINT, SIGTERM, SIGHUP and SIGQUIT set the returned event (the loop then stops the robots
    and exits); the signal's name is kept in ``event.signal``."""
    stop = StopEvent()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    # The handler must not call stop.set() itself: it runs in the main thread between two
    # bytecodes, possibly while that thread holds the event's (non-reentrant) lock inside
    # stop.wait(), and would then wait for itself for ever. It writes a byte to a pipe; a watcher
    # thread sets the event.
    wake_r, wake_w = os.pipe()

    def handler(signum: int, frame: object) -> None:
        stop.signal = signal.Signals(signum).name
        os.write(wake_w, b"!")

    def watch() -> None:
        if os.read(wake_r, 1):         # b"" when the pipe is closed: no signal came
            stop.set()

    watcher = threading.Thread(target=watch, name="stop-signal watcher", daemon=True)
    watcher.start()
    for s in old:
        signal.signal(s, handler)
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        os.close(wake_w)
        watcher.join(timeout=1.0)
        os.close(wake_r)


class LiveRunner:
    """Runs ``mission`` on ``io`` (robots + poses) in real time, logging into ``out``."""

    def __init__(self, mission: Mission, io: RobotIO, config: RobotsFile, out: Path,
                 stream: Stream | None = None) -> None:
        self.mission, self.io, self.config, self.out = mission, io, config, Path(out)
        #: A Foxglove stream each control step goes to as it is taken (never waited for).
        self.stream = stream
        self.model = build_model(mission.robots)
        self.T = mission.timing.control_period
        self.stale_after = config.stale_periods * mission.timing.measurement_period
        self.halted: str | None = None
        #: Links that failed (stopped last, after the healthy ones).
        self.suspect: set[int] = set()
        #: Dropped robots whose zero speeds are not confirmed yet.
        self.unconfirmed: set[int] = set()
        #: Late replies per robot: in all, and in a row.
        self._late = np.zeros(io.n, dtype=np.int64)
        self._streak = np.zeros(io.n, dtype=np.int64)

    def _wait_for_poses(self, stop: threading.Event) -> None:
        end = time.monotonic() + self.config.start_timeout
        while time.monotonic() < end:
            if np.all(self.io.poses().age <= self.stale_after):
                return
            if stop.wait(0.01):
                return
        stale = np.flatnonzero(~(self.io.poses().age <= self.stale_after)).tolist()
        why = self.io.missing_poses(stale)
        raise RobotIOError(f"no fresh pose within {self.config.start_timeout:g} s for {robots(stale)} "
                           f"(ROBOTS.yaml {stale}){f' ({why})' if why else ''}; nothing was moved")

    def _warm_up(self, m: Mission, start: np.ndarray) -> None:
        """One step of a throwaway loop and one log write, so that the real loop never compiles a
        kernel or imports a module while the robots move."""
        from ._kernels import load_distances

        load_distances()        # what the safety monitor and checks call, threaded ones too
        warm = ControlLoop(m, self.model, 2, start, truth=False)
        warm.step(0, 0.0, start, None, np.zeros(len(start)))
        scratch = self.out / ".warm-up.parquet"
        warm.log.save(scratch, 1)
        scratch.unlink(missing_ok=True)
        json.dumps(self.io.report())

    def run(self, duration: float | None = None, clock: Clock | None = None) -> RunSummary:
        """Run for ``duration`` s (default: the mission's) on ``clock`` (default: the wall clock,
        stopped by the signals of :data:`STOP_SIGNALS`); returns the summary, also written to
        ``summary.json``."""
        duration = self.mission.duration if duration is None else min(duration, self.mission.duration)
        m = self.mission.model_copy(update={"duration": duration})
        steps = round(duration / self.T)
        log_path = self.out / "log.parquet"
        wall = time.perf_counter()
        done = 0
        last_flush = time.monotonic()

        phases = 1
        if self.stream is not None:
            from .export.foxglove import loop_step
            from .export.scene import INFO, phase_line, verdict_line

        def after_step(count: int, t: float) -> None:
            nonlocal done, last_flush, phases
            done = count
            if self.stream is not None:
                if self.stream.watched():       # nobody subscribes: nothing is even gathered
                    self.stream.publish_step(loop_step(loop, count - 1))
                if len(loop.phase_starts) > phases:
                    phases = len(loop.phase_starts)
                    start, event = loop.phase_starts[-1]
                    self.stream.line(start, phase_line(phases - 1, start, event), INFO)
            if isinstance(clock, WallClock) and clock.missed > self.config.max_missed:
                raise RobotIOError(f"the control loop missed {clock.missed} deadlines (more than "
                                   f"max_missed = {self.config.max_missed}): the machine is too slow "
                                   "or too busy for this control period")
            if time.monotonic() - last_flush >= 1.0:       # incremental: lose ≤ ~1 s
                self._flush(loop, log_path, done)
                last_flush = time.monotonic()

        failures: list[RobotIOError] = []
        # the runner's handlers from the first word to a robot on: a signal during the start
        # checks ends the run as cleanly as one while the robots move
        with stop_on_signals() as stop:
            # the folder once the handlers are in place: a signal from whoever saw it appear is
            # the runner's to handle
            make_run_dir(self.out)
            write_mission(self.mission, self.out / "mission.yaml",    # as given, not cut short
                          f"# Live run with nsbcontrol {__version__}: robots driven by ROBOTS.yaml.\n")
            if clock is None:
                clock = WallClock(self.T, stop, source=self.io.time_source())
            try:
                self.io.check()                     # every robot answers before anything moves
                self._wait_for_poses(stop)
                start = self.io.poses().poses.copy()
                if not stop.is_set():
                    self._warm_up(m, start)
            except RobotIOError as exc:
                start = self.io.poses().poses.copy()
                self.halted = str(exc)
            loop = ControlLoop(m, self.model, steps, np.nan_to_num(start), truth=False)
            monitor = loop.safety_monitor()
            try:
                if self.halted is None and not stop.is_set():
                    done = run_loop(loop, self.io, clock, monitor,
                                    on_sample=lambda j, t, sample: self._check_fresh(sample.age, loop, t),
                                    send=lambda cmd, t: self._send(cmd, loop, t), after_step=after_step)
                if self.halted is None and (done < steps or stop.is_set()):
                    self.halted = f"stopped by {stop.signal}" + ("" if done else " before anything moved")
            except RobotIOError as exc:
                self.halted = str(exc)
            finally:
                failures = self.io.stop(suspect=frozenset(self.suspect))
                self._flush(loop, log_path, done)
        moving = sorted({e.robot for e in failures if e.robot is not None})
        if any(e.robot is None for e in failures):
            moving = list(range(self.io.n))
        loop.log = loop.log.rows(0, done)
        loop.mission = m.model_copy(update={"duration": round(done * self.T, 9)})   # what was run
        summary = summarize_loop(
            loop, monitor, start, wall, live=True,
            loop={**clock.report(), "steps": done} if isinstance(clock, WallClock) else None,
            halted=self.halted, stop_failures=[str(e) for e in failures],
            stopped=[i for i in range(self.io.n) if i not in moving], may_be_moving=moving,
            io={**self.io.report(), "late_replies": self._late.tolist()})
        summary.save(self.out / "summary.json")
        if self.stream is not None:
            self.stream.line(done * self.T, *verdict_line(summary))
        return summary

    @staticmethod
    def _flush(loop: ControlLoop, path: Path, stop: int) -> None:
        """Rewrite log.parquet with the steps so far, atomically: a valid file at every moment, so
        a crash (even SIGKILL) loses only the steps since the last flush."""
        if stop:
            loop.log.save(path, stop)

    def _fail(self, robot: int, why: str, loop: ControlLoop, t: float, link: bool = False) -> None:
        """Robot ``robot`` cannot be driven (``why`` names it; ``link``: its link failed)."""
        if link:
            self.suspect.add(robot)
        if self.config.on_failure == "halt":
            raise RobotIOError(why)
        if robot in loop.ctrl.failed or robot in self.unconfirmed:
            return
        self.unconfirmed.add(robot)          # zero speeds until a stop is confirmed
        loop.ctrl.schedule(EventSpec.model_validate({"at": t, "failure": {"robot": robot}}))
        dropped = set(loop.ctrl.failed) | self.unconfirmed
        if len(dropped) >= loop.n:
            raise RobotIOError(f"no robot left to drive (the last one: {why})")

    def _check_fresh(self, age: np.ndarray, loop: ControlLoop, t: float) -> None:
        for i in np.flatnonzero(~(age <= self.stale_after)):
            if int(i) not in loop.ctrl.failed:
                self._fail(int(i), f"the pose of {robot(int(i))} is stale ({age[i]:.2f} s old, "
                                   f"limit {self.stale_after:.2f} s)", loop, t)

    def _send(self, cmd: Any, loop: ControlLoop, t: float) -> None:
        """The period's commands to every robot still driven and to the dropped ones whose stop is
        not confirmed yet (their command is zero once the failure event is applied)."""
        targets = np.array(sorted({i for i in range(loop.n) if i not in loop.ctrl.failed} | self.unconfirmed),
                           dtype=np.intp)
        delivery = self.io.deliver(cmd, targets, self.config.reply_deadline * self.T)
        for i in targets.tolist():
            ok = i not in delivery.failed and i not in delivery.late
            if ok and i in self.unconfirmed and i in loop.ctrl.failed:
                self.unconfirmed.discard(i)       # its zero speeds were acknowledged
        late_now = np.zeros(loop.n, dtype=bool)
        late_now[delivery.late] = True
        self._streak = np.where(late_now, self._streak + 1, 0)
        self._late += late_now
        for i, exc in delivery.failed.items():
            if i not in loop.ctrl.failed:
                self._fail(i, str(exc), loop, t, link=True)
            self.suspect.add(i)
        for i in np.flatnonzero(self._streak >= self.config.max_late).tolist():
            if i not in loop.ctrl.failed:
                self._fail(i, f"{robot(i)}: no reply within the deadline "
                              f"({self.config.reply_deadline * self.T * 1e3:.0f} ms) "
                              f"{int(self._streak[i])} periods in a row", loop, t, link=True)
