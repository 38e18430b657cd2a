"""The kinematic simulator as a world you step in a loop of your own: poses out, commands in, a period a step.

:class:`World` is the simulator of :func:`~nsbcontrol.simulate` — the same start poses, layout,
noise, latency and physics from the same seed — with the loop turned inside out, as in the
Robotarium (``get_poses`` / ``set_velocities`` / ``step``) or IR-SIM (``env.step()``). Driven by a
:class:`~nsbcontrol.Controller` it runs what ``simulate`` runs, step for step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import MissionController
from ..control.loop import control_steps, control_time, monitor_args
from ..control.own_loop import Controller
from ..errors import ArgumentError
from ..mission.build import build_model, initial_poses, resolve_layout, run_streams
from ..mission.schema import Mission
from ..robotio import Clock, PoseSample, RobotIO
from ..robots import Command, RobotModel
from ..run.metrics import SafetyMonitor
from ..run.summary import RunSummary
from .physics import world_for

FloatArray = NDArray[np.float64]


class World:
    """The simulated world of ``mission`` (``seed`` in place of the mission's; ``rng`` a generator
    to draw from instead, as ``simulate`` takes one), stepped one control period at a time.

    >>> from nsbcontrol import World
    >>> world = World("paper", seed=0)
    >>> controller = world.controller()
    >>> while not world.done:
    ...     world.step(controller.commands(world.poses()))
    >>> world.summary(controller).contacts.count
    0
    """

    def __init__(self, mission: Mission | str, seed: int | None = None,
                 rng: np.random.Generator | None = None) -> None:
        if isinstance(mission, str):
            from ..mission import load_mission

            mission = load_mission(mission)
        if not isinstance(mission, Mission):
            raise ArgumentError("mission", "a Mission or a mission file's path or shipped name",
                                type(mission).__name__)
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ArgumentError("seed", "a whole number ≥ 0", repr(seed))
            mission = mission.model_copy(update={"seed": int(seed)})
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ArgumentError("rng", "a numpy.random.Generator or None", type(rng).__name__)
        init_rng, noise_rng, network_rng, layout_rng = run_streams(mission, rng)
        drawn = resolve_layout(mission, layout_rng)
        model = build_model(drawn.robots)
        start = initial_poses(drawn, init_rng)
        robots = world_for(drawn, model, start.copy(), noise_rng)
        self._attach(drawn, model, robots, robots, network_rng)

    @classmethod
    def of(cls, mission: Mission, robots: RobotIO, clock: Clock, model: RobotModel | None = None) -> World:
        """A world of the robots behind ``robots`` — another simulator, emulated or real robots
        (:class:`~nsbcontrol.robotio.RobotIO`) — on ``clock`` (their time: a
        :class:`~nsbcontrol.robotio.WallClock` for real robots), stepped as this simulator is."""
        if not isinstance(mission, Mission):
            raise ArgumentError("mission", "a Mission", type(mission).__name__)
        if not isinstance(robots, RobotIO) or not isinstance(clock, Clock):
            raise ArgumentError("robots, clock", "a RobotIO and a Clock (nsbcontrol.robotio)",
                                f"{type(robots).__name__}, {type(clock).__name__}")
        if getattr(robots, "n", mission.robots.count) != mission.robots.count:
            raise ArgumentError("robots", f"{mission.robots.count} robots, as the mission has", f"{robots.n}")
        world = cls.__new__(cls)
        world._attach(mission, model if model is not None else build_model(mission.robots), robots, clock,
                      run_streams(mission, None)[2])
        return world

    def _attach(self, mission: Mission, model: RobotModel, robots: RobotIO, clock: Clock,
                network_rng: np.random.Generator) -> None:
        #: The mission as this world runs it (a layout drawn from the seed, its obstacles listed).
        self.mission = mission
        self.model = model
        self.n = mission.robots.count
        self._robots, self._clock, self._network_rng = robots, clock, network_rng
        #: How many control periods the mission lasts.
        self.steps = control_steps(mission)
        self._j = 0
        self._monitor = SafetyMonitor(*monitor_args(MissionController(mission, model), model))
        self._monitor.physical = robots.contacts() is not None      # MuJoCo's contacts, where it runs
        self._controllers: list[Controller] = []
        self._stopped = False
        clock.start()
        truth = robots.truth()
        #: The initial poses (n, 3): the true ones where the world knows them, else the first measurement.
        self.start = np.array(truth if truth is not None else robots.poses().poses, dtype=np.float64)

    # -- what a loop reads --------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """The world's time now, s from the start (a whole number of control periods, the last
        one ending at the mission's end)."""
        return float(min(control_time(self.mission, self._j), self.mission.duration))

    @property
    def period(self) -> float:
        """The control period, s: each :meth:`step` moves time on by it."""
        return float(self.mission.timing.control_period)

    @property
    def done(self) -> bool:
        """Whether the mission's time is over (or the clock was asked to stop)."""
        return self._j >= self.steps or self._stopped

    @property
    def contacts(self) -> int:
        """How many contacts (bodies overlapping: robot-robot or robot-obstacle episodes) so far."""
        return int(self._monitor.robot_contacts.count + self._monitor.obstacle_contacts.count)

    def poses(self) -> FloatArray:
        """The newest measured poses (n, 3) [x, y, θ], with the mission's noise (a copy)."""
        return np.array(self._robots.poses().poses, dtype=np.float64)

    def sample(self) -> PoseSample:
        """The newest measurement with its stamps and ages (n,), s."""
        return self._robots.poses()

    def truth(self) -> FloatArray | None:
        """The true poses (n, 3) now (a copy), where the world knows them (a simulator)."""
        truth = self._robots.truth()
        return None if truth is None else np.array(truth, dtype=np.float64)

    # -- what a loop does ---------------------------------------------------------------------------
    def controller(self) -> Controller:
        """The mission's :class:`~nsbcontrol.Controller` for this world, on the run's own stream
        of message losses; it reads each measurement's age and, for its log, the true poses from
        this world, as ``simulate`` does."""
        made = Controller(self.mission, self._network_rng, self.model)
        made._world = self          # the pair runs as simulate's loop does
        self._controllers.append(made)
        return made

    def step(self, commands: ArrayLike | Command) -> None:
        """Hold ``commands`` for one control period and run the world to the next control time:
        (n, 2) [v, ω] (m/s, rad/s) for a differential drive or [vx, vy] (m/s) for a point robot,
        within the robots' limits (:meth:`~nsbcontrol.robots.RobotModel.take`), or a
        :class:`~nsbcontrol.robots.Command`."""
        if self.done:
            raise ArgumentError("World.step", f"a step before the mission's end ({self.steps} control "
                                "periods)", f"step {self._j + 1}")
        if isinstance(commands, Command):
            cmd = commands
            shape = np.shape(cmd.actuators)
        else:
            try:
                u = np.asarray(commands, dtype=np.float64)
            except (TypeError, ValueError):
                raise ArgumentError("commands", f"an array ({self.n}, 2) of commands",
                                    type(commands).__name__) from None
            shape = u.shape
            if shape == (self.n, 2) and not np.isfinite(u).all():
                raise ArgumentError("commands", f"an array ({self.n}, 2) of finite commands",
                                    "a value that is not finite")
            cmd = self.model.take(u) if shape == (self.n, 2) else self.model.stop(self.n)
        if shape != (self.n, 2):
            raise ArgumentError("commands", f"an array ({self.n}, 2) of commands", f"shape {shape}")
        if self._robots.truth() is None:    # no ground truth (real robots): the measured poses at t
            self._monitor.observe(self.t - self.period, self.period, self._robots.poses().poses[None, :, :2])
        self._robots.send(cmd)
        self._j += 1
        if not self._clock.wait_until(self.t):
            self._stopped = True
        self._monitor.watch(self._robots)

    def summary(self, controller: Controller | None = None) -> RunSummary:
        """The run judged as ``nsb run`` judges it, with the contacts this world saw: by
        ``controller`` (default: the last one made by :meth:`controller`), whose log holds the
        phases and task errors."""
        if controller is None:
            if not self._controllers:
                raise ArgumentError("World.summary", "a Controller (world.controller()) that drove the world",
                                    "none")
            controller = self._controllers[-1]
        return controller.summary(self._monitor)
