"""The reference engine: the control loop stepped in Python on the kinematic world, period by period."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..control.loop import ControlLoop, control_steps, run_loop, summarize_loop
from ..mission.build import build_model, initial_poses, resolve_layout
from ..mission.schema import Mission
from ..robots import RobotModel
from .physics import world_for
from .result import SimulationResult

Progress = Callable[[float, float], None]


def simulate_streams(mission: Mission, streams: list[np.random.Generator],
                     progress: Progress | None = None) -> SimulationResult:
    """The Python loop of :func:`simulate` on a run's streams [initial poses, noise, network,
    layout] (a layout is drawn here: the result's mission lists its obstacles)."""
    wall = time.perf_counter()
    init_rng, noise_rng, network_rng, layout_rng = streams
    mission = resolve_layout(mission, layout_rng)
    model: RobotModel = build_model(mission.robots)
    start = initial_poses(mission, init_rng)
    world = world_for(mission, model, start.copy(), noise_rng)
    steps = control_steps(mission)
    loop = ControlLoop(mission, model, steps, world.measured, rng=network_rng)
    monitor = loop.safety_monitor()

    def report(done: int, t: float) -> None:
        if progress is not None:
            progress(min(loop.time(done), mission.duration), mission.duration)

    run_loop(loop, world, world, monitor, after_step=report)
    return SimulationResult(mission, loop.log, summarize_loop(loop, monitor, start, wall))
