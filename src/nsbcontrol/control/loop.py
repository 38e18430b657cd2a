"""One loop for every world: the per-step code of a mission and the driver that runs it on a clock.

:class:`ControlLoop` is the controller side of a step (due events, the NSB step on the newest
measured poses, the robots' commands, the log row); :func:`run_loop` drives it on any
:class:`~nsbcontrol.robotio.RobotIO` with any :class:`~nsbcontrol.robotio.Clock` — the simulator
(simulated time), real robots (wall time) or a fake clock in tests — on one time base,
``t_j = j · control_period``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mission.schema import EventSpec, Mission
from ..robotio import Clock, PoseSample, RobotIO
from ..robots import Command, RobotModel
from ..run.log import Log
from ..run.metrics import SafetyMonitor
from ..run.summary import RunSummary, summarize
from .controller import MissionController
from .guidance.feasibility import feasibility_record

FloatArray = NDArray[np.float64]


def monitor_args(ctrl: MissionController, model: RobotModel) -> tuple[Any, ...]:
    """The :class:`SafetyMonitor` of a mission whose controller is ``ctrl``, as its arguments: the
    clearance of its stack's first task that keeps one (as the stack stands: call it at the start)."""
    clear = next((c for t in ctrl.stack() if (c := t.clearance()) is not None), None)
    return (ctrl.obstacles, ctrl.n, model.body_radius, clear.distance if clear else None,
            ctrl.mission.metrics.intrusion_tolerance, bool(clear and clear.robots))


def control_steps(mission: Mission) -> int:
    """How many control periods ``mission`` lasts (the last one may end early, at its end)."""
    tm = mission.timing
    return -(-round(mission.duration / tm.physics_step) // round(tm.control_period / tm.physics_step))


def control_time(mission: Mission, j: int) -> float:
    """Time of control step ``j`` of ``mission``, s: a whole number of physics steps, in every world."""
    tm = mission.timing
    return j * round(tm.control_period / tm.physics_step) * tm.physics_step


class ControlLoop:
    """One mission's controller side: call :meth:`step` once per control period.

    ``log`` holds one row per step; ``phase_starts`` lists (time, event kinds) of every phase.
    """

    def __init__(self, mission: Mission, model: RobotModel, steps: int, measured: FloatArray,
                 truth: bool = True, rng: np.random.Generator | None = None) -> None:
        self.mission = mission
        self.model = model
        self.ctrl = MissionController(mission, model, rng)
        self.n = mission.robots.count
        self.steps = steps
        self.log = Log.empty(steps, self.n, with_units=model.has_units, truth=truth,
                             levels=Log.levels_for(self.ctrl.stack(), steps, self.n),
                             estimates=mission.controller.decentralized is not None)
        self.phase = 0
        self.phase_starts: list[tuple[float, str | None]] = [(0.0, None)]
        self.reference = model.control_points(measured).copy()   # p_d of the CLIK mode
        self._phase_step = 0                    # the first step of the current phase
        #: The formation task whose errors tell the guide who stalls (the task offering slots).
        self._formation = next((t.name for t in mission.tasks if t.spec.formation() is not None), None)
        self._last: Command | None = None       # the command the robots are running

    def time(self, j: int) -> float:
        """Time of control step ``j``, s: a whole number of physics steps, in every world."""
        return control_time(self.mission, j)

    def schedule(self, event: EventSpec) -> None:
        """Add an event found while running (a robot lost by the live runner)."""
        self.ctrl.schedule(event)

    def safety_monitor(self) -> SafetyMonitor:
        """A monitor of this mission's contacts and intrusions (safety distance from its stack)."""
        return SafetyMonitor(*monitor_args(self.ctrl, self.model))

    def step(self, j: int, t: float, measured: FloatArray, true_poses: FloatArray | None = None,
             age: FloatArray | None = None) -> Command:
        """Control step ``j`` at time ``t`` (s) on ``measured`` poses (n, 3), ``age`` (n,) s old;
        returns the command, zero for failed robots. ``true_poses`` (simulation only) go to the log
        beside them; without them the log's true columns stay empty (NaN)."""
        ctrl, model = self.ctrl, self.model
        points = model.control_points(measured)
        ctrl.observe_poses(measured)
        due = ctrl.due_events(t)
        for ev in due:
            ctrl.apply(ev, points)
        while (fired := ctrl.supervise(t, points)) is not None:   # each fires once: this ends
            ctrl.apply(fired, points)
            due.append(fired)
        if due:     # every event starts a phase; simultaneous events share one
            self.phase += 1
            self.phase_starts.append((t, "+".join(ev.kind for ev in due)))
            self._phase_step = j
        if due or j == 0:
            ctrl.assign_slots(t, points)
        if ctrl.guide is not None and self._formation is not None:
            rows = slice(self._phase_step, j)
            ctrl.guide_step(t, points, self.log.levels[self._formation].robot_error[rows],
                            self.log.measured[rows, :, :2], bool(due))
        present = measured
        if ctrl.command_check is not None or ctrl.barrier is not None:
            # where the robots will be when this command takes effect: the measurement moved on by
            # the command they still run, for its age and the command latency
            known = age[np.isfinite(age)] if age is not None else np.zeros(0)
            ahead = (float(known.max()) if known.size else 0.0) + self.mission.timing.command_latency
            present = model.advance(measured, self._last, ahead)
        if ctrl.barrier is not None:
            moving = np.ones(self.n, dtype=bool)
            moving[list(ctrl.failed)] = False
            act = ctrl.active
            ctrl.barrier.observe((points - present[:, :2])[act], moving[act])
        if self.mission.sensing.feedback == "reference":
            u_d, result = ctrl.compose(t, self.reference)
            u = u_d + self.mission.sensing.tracking_gain * (self.reference - points)
            self.reference = self.reference + self.mission.timing.control_period * u_d
        else:
            u, result = ctrl.compose(t, points)
        cmd = model.command(measured, u)
        if ctrl.command_check is not None:
            cmd = ctrl.command_check.check(present, cmd, None if self._last is None else self._last.actuators)
        failed = np.zeros(self.n, dtype=bool)
        failed[list(ctrl.failed)] = True
        cmd.actuators[failed] = 0.0
        if cmd.units is not None:
            cmd.units[failed] = 0
        self._last = cmd
        true_points = None if true_poses is None else model.control_points(true_poses)
        self.log.record(j, t, true_poses, measured, u, cmd, failed, result, ctrl, self.phase,
                        true_points, age)
        if ctrl.observer is not None and self.log.estimate_error is not None:
            self.log.estimate_error[j] = ctrl.observer.errors(points if true_points is None else true_points)
        return cmd


def run_loop(loop: ControlLoop, world: RobotIO, clock: Clock, monitor: SafetyMonitor,
             on_sample: Callable[[int, float, PoseSample], None] | None = None,
             send: Callable[[Command, float], None] | None = None,
             after_step: Callable[[int, float], None] | None = None) -> int:
    """Run ``loop.steps`` control steps of ``loop`` on ``world``, timed by ``clock``; returns the
    number of steps done (fewer when the clock was asked to stop).

    Every step j, at ``t = loop.time(j)``: wait for t, give the safety monitor what happened since
    the last step (the world's true trajectory, or the measured poses where it has no truth),
    read the poses, ``on_sample(j, t, sample)`` (a watchdog may raise or schedule a failure), step
    the controller and ``send`` the command (default ``world.send``). After the last step the
    clock runs to the end of its period, so the last command acts for a whole period too.
    """
    T = loop.mission.timing.control_period
    clock.start()
    done = 0
    monitor.physical = world.contacts() is not None     # a world that detects contacts counts them

    def observe(t: float, sample: PoseSample | None) -> None:
        if not monitor.watch(world) and sample is not None:     # real robots: the measured poses at t
            monitor.observe(t - T, T, sample.poses[None, :, :2])

    for j in range(loop.steps):
        t = loop.time(j)
        if not clock.wait_until(t):
            return done
        observe(t, None)
        sample = world.poses()
        if on_sample is not None:
            on_sample(j, t, sample)
        if world.truth() is None:
            observe(t, sample)
        cmd = loop.step(j, t, sample.poses, world.truth(), sample.age)
        if send is None:
            world.send(cmd)
        else:
            send(cmd, t)
        done = j + 1
        if after_step is not None:
            after_step(done, t)
    end = min(loop.time(loop.steps), loop.mission.duration)
    if clock.wait_until(end):
        observe(end, None)
    return done


def summarize_loop(control: ControlLoop, monitor: SafetyMonitor, start: FloatArray, wall: float,
                   **live: Any) -> RunSummary:
    """The :class:`~nsbcontrol.run.summary.RunSummary` of a loop that has run (simulated or live);
    ``live`` adds the live run's fields (live, loop, halted, stop_failures)."""
    obs = control.ctrl.observer
    return summarize(control.mission, control.log, monitor.report(), control.phase_starts,
                     [int(i) for i in control.ctrl.failed], control.model.kind, start, wall,
                     None if obs is None else obs.messages,
                     feasibility=feasibility_record(control.mission, start), **live)


def observe_measured(monitor: SafetyMonitor, log: Log, steps: int, period: float) -> None:
    """Give ``monitor`` the measured poses of a log's first ``steps`` steps, each for the control
    ``period`` before it, as :func:`run_loop` does for a world without ground truth."""
    for j in range(steps):
        monitor.observe(float(log.t[j]) - period, period, log.measured[j][None, :, :2])


def summarize_cut_log(mission: Mission, log: Log, model: RobotModel) -> RunSummary:
    """The summary of a live run that was killed before it wrote one (SIGKILL, a power cut), from
    the log it flushed as it went: the safety monitor replayed on the measured poses, as it saw
    them, and the run marked cut at its last logged step, with every robot possibly still moving
    (nobody confirmed that they stopped)."""
    T = mission.timing.control_period
    done = log.steps
    cut = mission.model_copy(update={"duration": round(max(done, 1) * T, 9)})
    ctrl = MissionController(cut, model)
    monitor = SafetyMonitor(*monitor_args(ctrl, model))
    observe_measured(monitor, log, done, T)
    phase_starts: list[tuple[float, str | None]] = [(0.0, None)]
    for j in (np.flatnonzero(np.diff(log.phase) > 0) + 1).tolist():
        t = float(log.t[j])
        kinds = [e.kind for e in mission.events if e.at is not None and abs(e.at - t) < T / 2]
        phase_starts.append((t, "+".join(kinds) or "supervised"))
    start = log.measured[0] if done else np.full((mission.robots.count, 3), np.nan)
    failed = [int(i) for i in np.flatnonzero(log.failed[-1])] if done else []
    t_cut = float(log.t[-1]) if done else 0.0
    return summarize(cut, log, monitor.report(), phase_starts, failed, model.kind, start, 0.0,
                     feasibility=feasibility_record(cut, start), live=True,
                     halted=f"cut at t = {t_cut:g} s: the run was killed before it wrote its summary, "
                            "rebuilt from its log",
                     may_be_moving=list(range(mission.robots.count)))
