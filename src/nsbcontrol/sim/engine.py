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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..mission.build import build_model, initial_poses
from ..mission.schema import Mission
from ..robots import RobotModel
from .log import Log
from .loop import ControlLoop, run_loop
from .metrics import SafetyMonitor, reached_at, stall_episodes
from .world import SimulatedRobots

FloatArray = NDArray[np.float64]
Progress = Callable[[float, float], None]


@dataclass
class SimulationResult:
    """A finished run: the mission, the control-rate log and the summary (metrics)."""

    mission: Mission
    log: Log
    summary: dict[str, Any]


def _streams(mission: Mission, rng: np.random.Generator | None) -> list[np.random.Generator]:
    """Independent streams of a run: [initial poses, measurement noise]."""
    return (np.random.default_rng(mission.seed) if rng is None else rng).spawn(2)


def start_poses(mission: Mission, rng: np.random.Generator | None = None) -> FloatArray:
    """The initial poses (n, 3) that ``simulate(mission, rng)`` starts from — for a dry run of
    emulated robots that matches the simulation."""
    return initial_poses(mission, _streams(mission, rng)[0])


def simulate(mission: Mission, rng: np.random.Generator | None = None,
             progress: Progress | None = None) -> SimulationResult:
    """Run ``mission``; ``rng`` defaults to ``np.random.default_rng(mission.seed)``.

    ``progress(t, duration)`` is called after every control period.
    """
    wall = time.perf_counter()
    init_rng, noise_rng = _streams(mission, rng)
    model: RobotModel = build_model(mission.robots)
    start = initial_poses(mission, init_rng)
    world = SimulatedRobots(mission, model, start.copy(), noise_rng)
    steps = -(-world.total // world.per_control)
    loop = ControlLoop(mission, model, steps, world.measured)
    monitor = loop.safety_monitor()

    def report(done: int, t: float) -> None:
        if progress is not None:
            progress(min(loop.time(done), mission.duration), mission.duration)

    run_loop(loop, world, world, monitor, after_step=report)
    summary = summarize(mission, loop, monitor, start, wall)
    return SimulationResult(mission, loop.log, summary)


def summarize(mission: Mission, loop: ControlLoop, monitor: SafetyMonitor, start: FloatArray,
              wall: float) -> dict[str, Any]:
    """The run's metrics from its log and safety monitor (the keys of summary.json)."""
    log, ctrl, model, phase_starts = loop.log, loop.ctrl, loop.model, loop.phase_starts
    m = mission.metrics
    times = log.t
    # convergence on the true poses where the world knows them, else on the measured ones
    formation_error = log.true_formation_error if log.truth else log.formation_error
    barycenter_error = (log.true_barycenter_error if log.truth
                        else np.linalg.norm(log.barycenter_error, axis=1))
    ok = np.ones(len(times), dtype=bool)
    if np.isfinite(formation_error).any():
        ok &= np.nanmax(np.nan_to_num(formation_error, nan=0.0), axis=1) < m.tolerance
    if np.isfinite(barycenter_error).any():
        ok &= np.nan_to_num(barycenter_error, nan=0.0) < m.tolerance
    phases = []
    bounds = [s for s, _ in phase_starts] + [mission.duration]
    for k, (t0, why) in enumerate(phase_starts):
        sel = (times >= t0 - 1e-9) & (times < bounds[k + 1] - 1e-9)
        r = reached_at(times[sel], ok[sel])
        phases.append({"start": t0, "end": bounds[k + 1], "event": why, "reached_at": r,
                       "settling_time": None if r is None else r - t0})
    speed = np.abs(log.v)
    err = np.nan_to_num(formation_error, nan=0.0)
    slow = (speed < m.stall_speed) & (err > m.stall_error) & ~log.failed
    stalls = stall_episodes(times, slow, m.stall_time)
    avoid: dict[tuple[int, str, int], float] = {}
    T = mission.timing.control_period
    for row in log.active_obstacles:
        for r, items in enumerate(row):
            for item in items:
                src, idx = item.split(":")
                key = (r, src, int(idx))
                avoid[key] = avoid.get(key, 0.0) + T
    fe = formation_error[-1]
    summary: dict[str, Any] = {
        "mission": mission.name, "seed": mission.seed, "nsbcontrol": __version__,
        "duration": mission.duration, "robots": mission.robots.count, "model": model.kind,
        "initial_poses": start.round(6).tolist(),
        "phases": phases,
        **monitor.report(),
        "stalls": {"count": len(stalls), "episodes": stalls},
        "saturations": {"v": int(log.saturated_v.sum()), "omega": int(log.saturated_omega.sum()),
                        "samples": int(log.saturated_v.size)},
        "avoidance": [{"robot": r, "source": s, "index": i, "time": round(v, 6)}
                      for (r, s, i), v in sorted(avoid.items())],
        "failed": sorted(int(i) for i in ctrl.failed),
        "final_formation_error": None if not np.isfinite(fe).any() else float(np.nanmax(fe)),
        "final_formation_errors": [None if not np.isfinite(x) else float(x) for x in fe],
        "final_barycenter_error": None if not np.isfinite(barycenter_error[-1])
        else float(barycenter_error[-1]),
        "wall_time": time.perf_counter() - wall,
    }
    return summary
