"""The multi-rate simulator of section IV: physics, pose measurements and the NSB controller.

Per control period T (default 200 ms) the controller reads the latest measured poses (every 60 ms,
with bounded noise), composes the task stack, turns the point velocities into wheel commands and
holds them (after an optional latency) while the true poses are integrated at the physics step
(default 5 ms). Every random draw comes from the generator passed in (by default one seeded with
the mission's seed): same mission + seed ⇒ bit-identical log.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import ArgumentError, NotBatchable
from ..mission.build import run_streams
from ..mission.schema import Mission
from .batched.planner import simulate_batch
from .result import SimulationResult
from .stepped import Progress, simulate_streams

Engine = Literal["auto", "loop", "batch"]
ENGINES = ("auto", "loop", "batch")


def simulate(mission: Mission, rng: np.random.Generator | None = None,
             progress: Progress | None = None, engine: Engine = "auto") -> SimulationResult:
    """Run ``mission``; ``rng`` defaults to ``np.random.default_rng(mission.seed)``.

    ``progress(t, duration)`` is called after every control period (once, at the end, for a
    batched run). ``engine``: ``"loop"`` steps the control loop in Python, the reference;
    ``"batch"`` runs the compiled loop of
    :mod:`nsbcontrol.sim.batched.planner`, equal to the loop to rounding, and raises
    :class:`~nsbcontrol.errors.NotBatchable` for a mission it does not run; ``"auto"`` the batch
    where it runs the mission, else the loop.
    """
    if not isinstance(mission, Mission):
        raise ArgumentError("mission", "a Mission (load_mission reads a file, load_example a shipped one)",
                            type(mission).__name__)
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ArgumentError("rng", "a numpy.random.Generator (np.random.default_rng(seed)) or None",
                            type(rng).__name__)
    if engine not in ENGINES:
        raise ArgumentError("engine", f"one of {ENGINES}", repr(engine))
    from .compiling import for_run

    steps = round(mission.duration / mission.timing.control_period)
    with for_run(mission.robots.count, steps, batched=engine != "loop"):
        return _simulate(mission, rng, progress, engine)


def _simulate(mission: Mission, rng: np.random.Generator | None, progress: Progress | None,
              engine: Engine) -> SimulationResult:
    if engine != "loop":
        try:
            result = simulate_batch(mission, [mission.seed], rngs=None if rng is None else [rng])[0]
        except NotBatchable:
            if engine == "batch":
                raise
        else:
            if progress is not None:
                progress(mission.duration, mission.duration)
            return result
    return simulate_streams(mission, run_streams(mission, rng), progress)
