"""Sampled-data safety of the bodies: the command check below the stack, and the noise margin.

The paper's obstacle task keeps the *steered points* d apart and acts at the control rate; bodies can
still touch (a point 4 cm ahead of each axle, 0.2 m/s against T = 0.2 s and an 8 cm margin between d
and contact). Two layers make contact impossible between commands (``docs/safety.md`` derives them):

1. **Barrier**, the top level of the stack: :class:`~nsbcontrol.control.safe.barrier.BodyBarrier`, a
   set-based task on the body centres that meets every constraint of a vehicle at once.
2. **Command check** (here; after the heading controller, on what the robots will really do): each
   robot's exact arc under its (quantized) wheel speeds over the next period is predicted with the
   robot model; where two predicted bodies (or a body and an obstacle) come closer than c + m and
   closer than they are now, the linear speed of the robots involved is scaled down, keeping ω, and
   the command re-quantized and re-checked, down to turning in place.

The margin covers the measurement noise: each centre is known within ε (the noise bound) in x and
y, so a distance within 2√2 ε; plus 2 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ... import _kernels
from ...obstacles import Obstacle, ObstacleField
from ...robots import Command, RobotModel

FloatArray = NDArray[np.float64]

#: Linear-speed factors the command check tries, in order, before turning in place.
SLOWDOWN = (0.5, 0.25, 0.0)
#: Inside the margin a robot may only move away, by at least this much per period, m.
RETREAT = 0.001


@dataclass
class SafetyLayer:
    """The command check for a team of robots of ``model`` among ``obstacles``, control period ``period``."""

    obstacles: tuple[Obstacle, ...]
    model: RobotModel
    period: float
    margin: float
    avoid_robots: bool = True
    samples: int = 8
    #: Below this many robots every robot's obstacle distance is taken at every sample; from it on,
    #: only the robots whose path can reach an obstacle (the judgement is the same).
    all_obstacle_samples_below: int = _kernels.GRID_MIN_PAIRS

    @property
    def radius(self) -> float:
        return float(self.model.body_radius)

    # -- the command check ---------------------------------------------------------------------
    def __post_init__(self) -> None:
        self._field = ObstacleField(self.obstacles)

    def _clearances(self, paths: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
        """The robot pairs (P, 2) that can come close, their centre distance (K, P) and each
        robot's obstacle distance (K, n) at every sample of ``paths`` (K, n, 2), sample 0 the
        present (inf where nothing is checked)."""
        K, n = paths.shape[:2]
        pairs = np.zeros((0, 2), dtype=np.intp)
        large = bool(len(self._field)) and n >= self.all_obstacle_samples_below
        # each robot's farthest travel along its path, for the pairs and a large team's obstacles
        travel = (np.hypot(*(paths - paths[:1]).transpose(2, 0, 1)).max(axis=0)
                  if (self.avoid_robots and n > 1) or large else np.zeros(n))
        if self.avoid_robots and n > 1:
            # only pairs that the paths' travel can bring within contact + margin
            pairs = _kernels.close_pairs(paths[0], 2 * self.radius + self.margin + 2 * float(travel.max())
                                         + RETREAT)
        d = paths[:, pairs[:, 0]] - paths[:, pairs[:, 1]]
        pair = np.hypot(d[..., 0], d[..., 1])
        obst = np.full((K, n), np.inf)
        if large:
            # a large team: along the paths only the robots whose travel can bring them within
            # contact + margin of an obstacle; the others keep their present distance, which
            # judges them exactly as their whole path would (never within reach: not unsafe)
            now = self._field.clearance(paths[0])
            near = np.flatnonzero(now < self.radius + self.margin + travel + 1e-9)
            obst = np.broadcast_to(now, (K, n)).copy()
            obst[:, near] = self._field.clearance(paths[:, near].reshape(-1, 2)).reshape(K, -1)
        elif len(self._field):
            obst = self._field.clearance(paths.reshape(-1, 2)).reshape(K, n)
        return pairs, pair, obst

    def _paths(self, poses: FloatArray, cmd: Command, wheels: FloatArray | None) -> FloatArray:
        K = self.samples
        block = np.broadcast_to(cmd.actuators, (K,) + cmd.actuators.shape).copy()
        # with a wheel lag the wheels start from what they run now, not from the new command
        start = cmd.actuators.copy() if wheels is None else np.array(wheels, dtype=np.float64)
        traj = self.model.integrate(poses, block, start, self.period / K)[0]
        return np.concatenate([poses[None, :, :2], traj[:, :, :2]])

    def unsafe(self, poses: FloatArray, cmd: Command, wheels: FloatArray | None = None) -> NDArray[np.bool_]:
        """Robots (n,) whose predicted body comes closer than contact + margin to another body or
        an obstacle during the next period. A robot already inside the margin (noise can put it
        there) may not approach at all, and in the inner half of the margin only retreat by more
        than the margin by the end of the period, so the noise cannot walk it in."""
        # one pass over the samples: the present (0), the lowest over the period, the end (−1)
        pairs, dists, obsts = self._clearances(self._paths(poses, cmd, wheels))
        now_pair, pair, end_pair = dists[0], dists.min(axis=0), dists[-1]
        now_obst, obst, end_obst = obsts[0], obsts.min(axis=0), obsts[-1]
        r, m = self.radius, self.margin
        # inside the margin: no approach; in its inner half, where the noise could walk a robot
        # in, only a retreat larger than what the noise can fake
        retreat = max(RETREAT, m)

        def bad(now: FloatArray, low: FloatArray, end: FloatArray, contact: float) -> NDArray[np.bool_]:
            inside, deep = now < contact + m, now < contact + 0.5 * m
            approach = low < now - 1e-12
            out: NDArray[np.bool_] = np.where(deep, approach | (end < now + retreat),
                                              np.where(inside, approach, low < contact + m))
            return out

        bad_pair = bad(now_pair, pair, end_pair, 2 * r)
        bad_obst = bad(now_obst, obst, end_obst, r)
        out: NDArray[np.bool_] = bad_obst.copy()
        out[pairs[bad_pair, 0]] = True
        out[pairs[bad_pair, 1]] = True
        return out

    def check(self, poses: FloatArray, cmd: Command, wheels: FloatArray | None = None) -> Command:
        """The command with the linear speed of robots about to touch scaled down (ω kept),
        re-quantized and re-checked, down to turning in place. ``wheels`` (n, 2): the actuators'
        values when the command takes effect (the running command), for a model with a wheel lag."""
        bad = self.unsafe(poses, cmd, wheels)
        if not bad.any():
            return cmd
        factor = np.ones(len(poses))
        for f in SLOWDOWN:
            factor[bad] = f
            new = self.model.slowed(cmd, factor)
            now_bad = self.unsafe(poses, new, wheels)
            if not (now_bad & bad).any():
                return new
            bad = bad | now_bad
        return self.model.slowed(cmd, np.where(bad, 0.0, factor))


def noise_margin(kind: str, position: float) -> float:
    """2√2 × the position-noise bound (a distance between two noisy centres), + 2 mm; for Gaussian
    noise the bound is taken as 3σ."""
    bound = 0.0 if kind == "none" else (3.0 * position if kind == "gaussian" else position)
    return float(2.0 * np.sqrt(2.0) * bound + 0.002)
