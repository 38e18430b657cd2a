"""The multi-rate simulator of section IV: physics, pose measurements and the NSB controller.

Per control period T (default 200 ms) the controller reads the latest measured poses (every 60 ms,
with bounded noise), composes the task stack, turns the point velocities into wheel commands and
holds them (after an optional latency) while the true poses are integrated at the physics step
(default 5 ms). Every random draw comes from the generator passed in (by default one seeded with
the mission's seed): same mission + seed ⇒ bit-identical log.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ArgumentError
from ..mission.build import build_model, initial_poses
from ..mission.schema import Mission
from ..robots import RobotModel
from ..summary import RunSummary, summarize
from .log import Log
from .loop import ControlLoop, run_loop
from .metrics import SafetyMonitor
from .world import SimulatedRobots

FloatArray = NDArray[np.float64]
Progress = Callable[[float, float], None]
Engine = Literal["auto", "loop", "batch"]
ENGINES = ("auto", "loop", "batch")


@dataclass
class SimulationResult:
    """A finished run: the mission, the control-rate log and the summary (metrics).

    In a notebook it shows its verdict, summary and paths inline; :meth:`to_pandas` gives the log
    as a DataFrame (one row per robot per control step, the columns of log.parquet). ``engine``
    says which simulator made it: "loop" or "batch".
    """

    mission: Mission
    log: Log
    summary: RunSummary
    engine: str = "loop"

    def to_pandas(self) -> Any:
        """The log as a pandas DataFrame (needs pandas)."""
        return self.log.table().to_pandas()

    def _repr_html_(self) -> str:
        from ..viz.inline import result_html

        return result_html(self)


def _streams(mission: Mission, rng: np.random.Generator | None) -> list[np.random.Generator]:
    """Independent streams of a run: [initial poses, measurement noise, message losses] (spawned
    in that order, so adding a stream leaves the earlier ones unchanged)."""
    return (np.random.default_rng(mission.seed) if rng is None else rng).spawn(3)


def start_poses(mission: Mission, rng: np.random.Generator | None = None) -> FloatArray:
    """The initial poses (n, 3) that ``simulate(mission, rng)`` starts from — for a dry run of
    emulated robots that matches the simulation."""
    return initial_poses(mission, _streams(mission, rng)[0])


def simulate(mission: Mission, rng: np.random.Generator | None = None,
             progress: Progress | None = None, engine: Engine = "auto") -> SimulationResult:
    """Run ``mission``; ``rng`` defaults to ``np.random.default_rng(mission.seed)``.

    ``progress(t, duration)`` is called after every control period (once, at the end, for a
    batched run). ``engine``: ``"loop"`` steps the control loop in Python, the reference;
    ``"batch"`` runs the compiled loop of
    :mod:`nsbcontrol.sim.batch`, equal to the loop to rounding, and raises
    :class:`~nsbcontrol.sim.batch.NotBatchable` for a mission it does not run; ``"auto"`` the batch
    where it runs the mission, else the loop.
    """
    if engine not in ENGINES:
        raise ArgumentError("engine", f"one of {ENGINES}", repr(engine))
    if engine != "loop":
        from .batch import NotBatchable, simulate_batch

        try:
            result = simulate_batch(mission, [mission.seed], rngs=None if rng is None else [rng])[0]
        except NotBatchable:
            if engine == "batch":
                raise
        else:
            if progress is not None:
                progress(mission.duration, mission.duration)
            return result
    return simulate_streams(mission, _streams(mission, rng), progress)


def simulate_streams(mission: Mission, streams: list[np.random.Generator],
                     progress: Progress | None = None) -> SimulationResult:
    """The Python loop of :func:`simulate` on a run's streams [initial poses, noise, network]."""
    wall = time.perf_counter()
    init_rng, noise_rng, network_rng = streams
    model: RobotModel = build_model(mission.robots)
    start = initial_poses(mission, init_rng)
    world = SimulatedRobots(mission, model, start.copy(), noise_rng)
    steps = -(-world.total // world.per_control)
    loop = ControlLoop(mission, model, steps, world.measured, rng=network_rng)
    monitor = loop.safety_monitor()

    def report(done: int, t: float) -> None:
        if progress is not None:
            progress(min(loop.time(done), mission.duration), mission.duration)

    run_loop(loop, world, world, monitor, after_step=report)
    return SimulationResult(mission, loop.log, summarize_loop(loop, monitor, start, wall))


def summarize_loop(control: ControlLoop, monitor: SafetyMonitor, start: FloatArray, wall: float,
                   **live: Any) -> RunSummary:
    """The :class:`~nsbcontrol.summary.RunSummary` of a loop that has run (simulated or live);
    ``live`` adds the live run's fields (live, loop, halted, stop_failures)."""
    obs = control.ctrl.observer
    return summarize(control.mission, control.log, monitor.report(), control.phase_starts,
                     [int(i) for i in control.ctrl.failed], control.model.kind, start, wall,
                     None if obs is None else obs.messages, **live)
