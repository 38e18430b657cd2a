"""A mission as a Gymnasium environment (the ``gym`` extra): observe the poses, act with the commands.

:class:`MissionEnv` is a :class:`~nsbcontrol.World` behind Gymnasium's ``reset`` / ``step``: a
step is one control period. The observation is the measured poses (n, 3) [x, y, θ] (m, m, rad);
the action each robot's command (n, 2) in its model's terms, [v, ω] (m/s, rad/s) for a
differential drive or [vx, vy] (m/s) for a point robot, within the robots' limits (the action
space's bounds). The reward is the negative sum of the mission's goal-task errors (m) after the
step, times the control period — the quantity the NSB law drives to zero, judged by the mission's
own stack as its timed events change it — and an episode terminates at a contact (two bodies, or a
body and an obstacle, overlapping) and is truncated at the mission's end. ``info`` gives the time,
each goal task's error and the contacts so far. The observation space spans how far the robots'
top speed can take them from their start region in the mission's time.

>>> from nsbcontrol.learning import MissionEnv
>>> env = MissionEnv("paper")
>>> observation, info = env.reset(seed=0)
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .control.controller import MissionController
from .errors import ArgumentError
from .mission import Mission, load_mission
from .mission.build import build_model
from .sim.world import World

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:     # pragma: no cover - the extra is missing
    raise ImportError("nsbcontrol.learning needs Gymnasium: pip install 'nsbcontrol[gym]' "
                      "(or pip install gymnasium)") from exc

FloatArray = NDArray[np.float64]


class MissionEnv(gymnasium.Env[FloatArray, FloatArray]):
    """``mission`` (a Mission, a file or a shipped mission's name) as a Gymnasium environment;
    ``reset(seed=s)`` starts the world of seed s (its start poses, layout and noise, as ``nsb run
    --seed s``), ``reset()`` one drawn from the environment's generator."""

    metadata = {"render_modes": []}  # noqa: RUF012 - Gymnasium's own attribute, read by its checker

    def __init__(self, mission: Mission | str) -> None:
        super().__init__()
        self.mission = load_mission(mission) if isinstance(mission, str) else mission
        if not isinstance(self.mission, Mission):
            raise ArgumentError("mission", "a Mission or a mission file's path or shipped name",
                                type(mission).__name__)
        model = build_model(self.mission.robots)
        n = self.mission.robots.count
        speed = float(getattr(model, "max_speed", np.inf))
        turn = speed if model.kind == "point" else float(getattr(model, "max_turn_rate", np.inf))
        top = np.array([speed, turn])
        if not np.isfinite(top).all():
            raise ArgumentError("robots", "a robot model with finite speed limits (the action space's "
                                "bounds)", f"limits {top.tolist()}")
        self._top = np.tile(top, (n, 1))
        self.action_space = spaces.Box(-self._top, self._top, dtype=np.float64)
        # no robot gets farther from where it may start than its top speed takes it in the mission
        init = self.mission.robots.initial
        corners = init.random.region if init.random is not None else [q[:2] for q in init.poses or []]
        start = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
        reach = float(np.abs(start).max(initial=0.0)) + speed * self.mission.duration + 1.0
        low = np.tile([-reach, -reach, -np.pi], (n, 1))
        self.observation_space = spaces.Box(low, -low, dtype=np.float64)
        self._world: World | None = None
        self._referee: MissionController | None = None

    @property
    def world(self) -> World:
        """The episode's world (after :meth:`reset`)."""
        if self._world is None:
            raise ArgumentError("MissionEnv.world", "a reset() first", "no episode yet")
        return self._world

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[FloatArray, dict[str, Any]]:
        """A new episode: the world of ``seed`` (one drawn from the environment's generator without
        it); returns the first measured poses (n, 3) and ``info``. ``options`` are not used."""
        super().reset(seed=seed)
        world_seed = seed if seed is not None else int(self.np_random.integers(2**31))
        self._world = World(self.mission, seed=world_seed)
        self._referee = MissionController(self._world.mission, self._world.model)
        self._apply_due(0.0)
        return self._world.poses(), self._info()

    def step(self, action: FloatArray) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """One control period of ``action`` (n, 2), clipped to the robots' limits: the measured poses
        after it, the reward, whether a contact ended the episode, whether the mission's time did,
        and ``info``."""
        world = self.world
        if world.done:
            raise ArgumentError("MissionEnv.step", "a reset() after the episode's end", "a step past it")
        world.step(np.clip(np.asarray(action, dtype=np.float64), -self._top, self._top))
        self._apply_due(world.t)
        info = self._info()
        reward = -float(sum(info["errors"].values())) * world.period
        return world.poses(), reward, world.contacts > 0, world.done, info

    @property
    def referee(self) -> MissionController:
        """The mission's controller that judges the episode: its stack, as the events change it."""
        if self._referee is None:
            raise ArgumentError("MissionEnv.referee", "a reset() first", "no episode yet")
        return self._referee

    def _apply_due(self, t: float) -> None:
        """The mission's events due at ``t`` (timed, and supervised ones whose conditions hold),
        applied to the referee's stack as the control loop applies them."""
        referee = self.referee
        points = self.world.model.control_points(self.world.poses())
        for event in referee.due_events(t):
            referee.apply(event, points)
        while (fired := referee.supervise(t, points)) is not None:
            referee.apply(fired, points)

    def _info(self) -> dict[str, Any]:
        """The time, each goal task's error ‖σ̃‖ (m) at the measured poses, the contacts so far."""
        world, referee = self.world, self.referee
        points = world.model.control_points(world.poses())[referee.active]
        errors = {task.name: float(np.linalg.norm(task.sigma_tilde(points, world.t)))
                  for task in referee.stack() if not task.set_based and task.clearance() is None}
        return {"t": world.t, "errors": errors, "contacts": world.contacts}
