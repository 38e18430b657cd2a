"""A mission's whole controller as an object for a loop of your own: poses in, each robot's command out.

:class:`Controller` is what ``nsb run`` runs each control period — guidance, the safe law's
barrier, escape and command check, the mission's events and supervisor, the log — behind one call,
``controller.commands(poses)``, for a simulator or a robot stack that is not this project's (IR-SIM,
a ROS node, the Robotarium). It keeps its own state between calls and says when the mission is
over (:attr:`Controller.done`); :meth:`Controller.summary` judges the run as ``nsb run`` does.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ArgumentError
from ..mission.build import build_model, run_streams
from ..mission.schema import Mission
from ..robots import Command, RobotModel
from .loop import ControlLoop, control_steps, control_time, observe_measured, summarize_loop

if TYPE_CHECKING:
    from ..run.log import Log
    from ..run.metrics import SafetyMonitor
    from ..run.summary import RunSummary

FloatArray = NDArray[np.float64]


class Controller:
    """The controller of ``mission`` for a loop of your own, one call per control period.

    ``mission`` is a Mission, a mission file or a shipped mission's name. ``commands(poses)``
    takes the measured poses (n, 3) [x, y, θ] (m, m, rad, REP 103) of the
    mission's robots and returns each robot's command (n, 2): [v, ω] (m/s, rad/s) for a
    differential drive, the velocity [vx, vy] (m/s) for a point robot. Call it every
    :attr:`period` seconds, with the time ``t`` of the call if your loop keeps one (it must be the
    next control time: ``k · period``), until :attr:`done`. ``rng`` draws a decentralized
    mission's message losses (default: from the mission's seed, as ``simulate`` does).

    >>> from nsbcontrol import Controller, load_mission
    >>> controller = Controller(load_mission("paper"))
    >>> u = controller.commands(poses)          # doctest: +SKIP
    """

    def __init__(self, mission: Mission | str, rng: np.random.Generator | None = None,
                 model: RobotModel | None = None) -> None:
        if isinstance(mission, str):
            from ..mission import load_mission

            mission = load_mission(mission)
        if not isinstance(mission, Mission):
            raise ArgumentError("mission", "a Mission (load_mission reads a file or a shipped "
                                "mission's name)", type(mission).__name__)
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ArgumentError("rng", "a numpy.random.Generator or None", type(rng).__name__)
        self.mission = mission
        self.model = model if model is not None else build_model(mission.robots)
        self.n = mission.robots.count
        #: How many control periods the mission lasts.
        self.steps = control_steps(mission)
        self._rng = rng if rng is not None else run_streams(mission, None)[2]
        self._loop: ControlLoop | None = None
        self._truth = False
        self._start: FloatArray | None = None
        self._done = 0
        self._wall = time.perf_counter()
        #: The last call's command as the robots' model gives it (wheel speeds, units, saturation).
        self.command: Command | None = None
        #: The :class:`~nsbcontrol.World` that made this controller: it gives the measurements'
        #: ages and the true poses.
        self._world: Any = None

    @property
    def period(self) -> float:
        """The control period, s."""
        return float(self.mission.timing.control_period)

    @property
    def step_index(self) -> int:
        """How many control periods have been commanded."""
        return self._done

    @property
    def t(self) -> float:
        """The time of the next call, s from the start."""
        return self._time(self.step_index)

    @property
    def done(self) -> bool:
        """Whether the mission is over (every control period has been commanded)."""
        return self.step_index >= self.steps

    def _time(self, j: int) -> float:
        return control_time(self.mission, j)

    def commands(self, poses: ArrayLike, t: float | None = None, age: ArrayLike | None = None,
                 true_poses: ArrayLike | None = None) -> FloatArray:
        """Each robot's command (n, 2) for the coming control period from its measured pose
        ``poses`` (n, 3); ``age`` (n,) how old each measurement is, s (the safe law predicts where
        the robots will be when the command acts; default 0); ``true_poses`` (n, 3) only where the
        world knows them (a simulator), for the log."""
        j = self.step_index
        if self._world is not None:
            if age is None:
                age = self._world.sample().age
            if true_poses is None:
                true_poses = self._world.truth()
        if j >= self.steps:
            raise ArgumentError("Controller.commands", f"a call before the mission's end ({self.steps} "
                                f"control periods of {self.period:g} s)", f"call {j + 1}")
        p = self._poses(poses, "poses")
        if t is not None:
            expected = self._time(j)
            if not (isinstance(t, (int, float)) and abs(float(t) - expected) <= 0.5 * self.period):
                raise ArgumentError("t", f"the next control time, {expected:g} s (one call per control "
                                    f"period of {self.period:g} s)", repr(t))
        ages = np.zeros(self.n) if age is None else np.asarray(age, dtype=np.float64).reshape(-1)
        if ages.shape != (self.n,) or not np.all(ages >= 0):
            raise ArgumentError("age", f"{self.n} ages of the measurements, s (≥ 0)", repr(age))
        truth = None if true_poses is None else self._poses(true_poses, "true_poses")
        if self._loop is None:
            self._truth = truth is not None
            self._loop = ControlLoop(self.mission, self.model, self.steps, p, truth=self._truth,
                                     rng=self._rng)
            self._start = (truth if truth is not None else p).copy()
        cmd = self._loop.step(j, self._time(j), p, truth if self._truth else None, ages)
        self._done = j + 1
        self.command = cmd
        if self.model.kind == "point":
            return np.asarray(cmd.actuators, dtype=np.float64).copy()
        return np.column_stack([cmd.v, cmd.omega])

    def _poses(self, poses: ArrayLike, name: str) -> FloatArray:
        try:
            p = np.asarray(poses, dtype=np.float64)
        except (TypeError, ValueError):
            raise ArgumentError(name, f"an array ({self.n}, 3) of poses [x, y, θ] (m, m, rad)",
                                type(poses).__name__) from None
        if p.shape != (self.n, 3) or not np.isfinite(p).all():
            got = f"shape {p.shape}" if p.shape != (self.n, 3) else "a value that is not finite"
            raise ArgumentError(name, f"an array ({self.n}, 3) of finite poses [x, y, θ] (m, m, rad)", got)
        return p

    @property
    def log(self) -> Log:
        """The run's log so far (the columns of ``log.parquet``)."""
        if self._loop is None:
            raise ArgumentError("Controller.log", "a call of commands() first", "no call yet")
        return self._loop.log

    def summary(self, monitor: SafetyMonitor | None = None) -> RunSummary:
        """The run judged as ``nsb run`` judges it: phases, task errors, effort, stalls, and the
        contacts the ``monitor`` saw (a :class:`~nsbcontrol.World` passes its own; without one the
        contacts come from the measured poses, as on real robots)."""
        if self._loop is None or self._start is None:
            raise ArgumentError("Controller.summary", "a call of commands() first", "no call yet")
        if monitor is None:
            monitor = self._loop.safety_monitor()
            observe_measured(monitor, self._loop.log, self._done, self.period)
        return summarize_loop(self._loop, monitor, self._start, time.perf_counter() - self._wall)
