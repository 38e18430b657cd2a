"""Safety and convergence metrics of a run, accumulated at the physics rate and at the control rate."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import _kernels
from .._validate import kernel_array
from ..obstacles import Obstacle, ObstacleField

if TYPE_CHECKING:
    from ..robotio import RobotIO

FloatArray = NDArray[np.float64]

_NO_CODES = np.zeros(0, dtype=np.intp)
#: Up to this many robots, every pair is watched; beyond, the pairs a cell grid finds for each block.
DENSE_PAIRS_MAX = _kernels.GRID_MIN_PAIRS
#: Samples per window whose obstacle distances a bound may skip: longer windows skip more of a
#: far robot's samples, shorter ones measure less of a near robot's (``bench_simulation.py``).
OBSTACLE_WINDOW = 32
#: The same for robot pairs, whose distances change with both robots' motion, so sooner.
PAIR_WINDOW = 8


class _Episodes:
    """Intervals during which a condition holds for a key (a robot pair, a robot and an obstacle).

    Fed whole blocks of physics steps at once: values (S, K) for K keys, which may differ from
    block to block (the pairs that come close); a key that held at the end of the previous block
    and holds at the start of this one continues its episode.
    """

    def __init__(self, label: str, span: int = 1) -> None:
        self.label = label
        self._span = max(1, span)        # every key entry is < span: one integer code per key
        self.prev_codes = _NO_CODES      # the keys holding at the last step seen
        self.count = 0
        self.total_time = 0.0
        self.deepest = 0.0
        self.first: list[dict[str, Any]] = []

    def block(self, t0: float, dt: float, keys: NDArray[np.intp], x: FloatArray, below: float,
              edge: float) -> None:
        """``keys`` (K, 2) and their values ``x`` (S, K) at t0 + (s+1)·dt: a key holds where
        ``x < below``, as deep as ``edge − x`` (one compiled pass,
        :func:`~nsbcontrol._kernels.episode_block`: numpy's masks and set tests of a block cost
        half of ``circle_100``'s run)."""
        started, held, deepest, self.prev_codes, first = _kernels.episode_block(
            keys, self._span, self.prev_codes, kernel_array(x), float(below),
            float(edge), max(0, 20 - len(self.first)))
        if not held:            # the usual case: nothing holds, nothing to count
            return
        self.count += started
        self.total_time += float(held) * dt
        self.deepest = max(self.deepest, float(deepest))
        for s, k in first:
            self.first.append({self.label: [int(x) for x in keys[k]],
                               "t": round(float(t0 + (s + 1) * dt), 6)})

    def report(self) -> dict[str, Any]:
        return {"count": self.count, "total_time": self.total_time, "deepest": self.deepest,
                "first": self.first}


class SafetyMonitor:
    """Contacts, minimum distances and safety-area intrusions at every physics step.

    A contact is two bodies overlapping (centre distance < 2 r, or clearance from the rim < 0);
    an intrusion is a centre closer than ``d − tolerance`` to an obstacle or another robot, where d
    is the avoidance task's safety distance.
    """

    def __init__(self, obstacles: list[Obstacle], n: int, body_radius: float,
                 safety_distance: float | None, intrusion_tolerance: float,
                 avoid_robots: bool) -> None:
        self.obstacles = obstacles
        self.n = n
        self.r = body_radius
        self.d = safety_distance
        self.tol = intrusion_tolerance
        self.avoid_robots = avoid_robots and safety_distance is not None
        self.min_robot: tuple[float, tuple[int, int], float] = (np.inf, (-1, -1), 0.0)
        self.min_clear: tuple[float, int, int, float] = (np.inf, -1, -1, 0.0)
        self.robot_contacts = _Episodes("robots", n)
        self.obstacle_contacts = _Episodes("robot_obstacle", max(n, len(obstacles)))
        self.robot_intrusions = _Episodes("robots", n)
        self.obstacle_intrusions = _Episodes("robot_obstacle", max(n, len(obstacles)))
        # writable: the compiled passes take the same array type as the grid's pairs
        self._pairs = _kernels.all_pairs(n).copy() if n <= DENSE_PAIRS_MAX else None
        #: Watch every (robot, obstacle) pair at every step (a small team), or only those in reach.
        self.all_obstacle_pairs = n <= DENSE_PAIRS_MAX
        self._field = ObstacleField(obstacles)
        self._robots = np.arange(n)
        #: Contacts come from the world (:meth:`observe_contacts`: MuJoCo's), not from distances.
        self.physical = False

    def observe_contacts(self, t0: float, dt: float, pairs: FloatArray, walls: FloatArray) -> None:
        """A world's physical contacts at t0 + (s+1)·dt: how deep each robot pair's contact is
        (S, n, n; the upper triangle) and each robot's with each obstacle (S, n, m), m, NaN where
        they are not in contact."""
        n, m = pairs.shape[1], walls.shape[2]
        i, j = np.triu_indices(n, 1)
        # as the distance test's values: minus the depth in contact (zero or below), one outside
        self.robot_contacts.block(t0, dt, np.column_stack([i, j]).astype(np.intp),
                                  np.where(np.isnan(pairs[:, i, j]), 1.0, -pairs[:, i, j]), 0.5, 0.0)
        if m:
            rob, ob = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(m), indexing="ij"))
            flat = walls.reshape(walls.shape[0], -1)
            self.obstacle_contacts.block(t0, dt, np.column_stack([rob, ob]).astype(np.intp),
                                         np.where(np.isnan(flat), 1.0, -flat), 0.5, 0.0)

    def watch(self, world: RobotIO) -> bool:
        """Observe what ``world`` did since the last call: its true trajectory and, where it
        detects them, its contacts; False when it has no ground truth (real robots)."""
        traj = world.trajectory()
        if traj is None:
            return False
        self.observe(traj.t0, traj.dt, traj.xy)
        for t0, pairs, walls in world.contacts() or ():
            self.observe_contacts(t0, traj.dt, pairs, walls)
        return True

    def observe(self, t0: float, dt: float, xy: FloatArray) -> None:
        """Positions ``xy`` (S, n, 2) at times t0 + (s+1)·dt."""
        n = xy.shape[1]
        # the farthest any robot moves from the block's first sample: what a large team's pairs
        # and obstacle pairs are found with (one pass, shared)
        travel = (float(_kernels.block_travel(kernel_array(xy)))
                  if (n > 1 and self._pairs is None) or (self.obstacles and not self.all_obstacle_pairs)
                  else 0.0)
        if n > 1:
            self._observe_robots(t0, dt, xy, travel)
        if self.obstacles:
            keys, dist, (closest, s, pair) = self._obstacle_block(xy, travel)   # (K, 2), (S, K)
            if closest - self.r < self.min_clear[0]:
                rob, ob = pair
                self.min_clear = (float(closest - self.r), int(rob), int(ob), t0 + (s + 1) * dt)
            if not self.physical:
                self.obstacle_contacts.block(t0, dt, keys, dist - self.r, 0.0, 0.0)
            if self.d is not None:
                d = self.d
                self.obstacle_intrusions.block(t0, dt, keys, dist, d - self.tol, d)

    def _obstacle_block(self, xy: FloatArray, travel: float
                        ) -> tuple[NDArray[np.intp], FloatArray, tuple[float, int, NDArray[np.intp]]]:
        """The (robot, obstacle) keys worth watching in a block, their distances (S, K) and the
        closest sample (distance, s, key): the robots of a small team; of a large one, those that
        can come within reach of an obstacle, or be the closest to one, during the block (each moves
        at most ``travel`` from its first sample). Keys are robot-major, so the same first closest
        pair is found whichever robots are asked. Packed obstacles are measured only in the windows
        of samples that can come within reach (:func:`~nsbcontrol._kernels.obstacle_block`: every
        sample's distance was a fifth of a batched paper run); keys that never can are left out,
        as they add nothing to the episodes."""
        S = xy.shape[0]
        m = len(self.obstacles)
        if self.all_obstacle_pairs:
            near = self._robots
        else:
            first = self._field.clearance(xy[0])            # (n,)
            reach = max(self.r, self.d or 0.0)
            near = np.flatnonzero((first < reach + travel) | (first <= first.min() + 2.0 * travel))
        pk = self._field.packed
        if pk is not None:
            watch = max(self.r, self.d - self.tol if self.d is not None else 0.0)
            closest, s, k, keys, dist = _kernels.obstacle_block(
                kernel_array(xy), near, pk.shapes, pk.params, pk.edges,
                watch, OBSTACLE_WINDOW)
            pair = np.array([near[k // m], k % m] if k >= 0 else [-1, -1])    # none: an empty block
            return keys, dist, (float(closest), int(s), pair)
        keys = np.stack([np.repeat(near, m), np.tile(np.arange(m), len(near))], axis=1)
        dist = self._field.distances(xy[:, near].reshape(-1, 2)).reshape(S, -1)
        s, k = np.unravel_index(int(np.argmin(dist)), dist.shape)
        return keys, dist, (float(dist[s, k]), int(s), keys[k])

    def _observe_robots(self, t0: float, dt: float, xy: FloatArray, travel: float) -> None:
        """A block's robot pairs: every pair of a small team; of a large one, the pairs that can
        come within reach during the block, from one cell grid at its first sample grown by twice
        the farthest ``travel`` in it. Either way only the windows of samples in which a pair can
        come close are measured (:func:`~nsbcontrol._kernels.pair_block`), since measuring every
        pair at every sample would cost more than the run it watches."""
        reach = max(2 * self.r, self.d or 0.0)
        xy = kernel_array(xy)
        pairs, every = self._pairs, self._pairs is not None
        if pairs is None:
            pairs = _kernels.close_pairs(xy[0], reach + 2 * travel)
        closest, pair, t = np.inf, (-1, -1), t0
        # the pairs watched are all that may hold anything: one that holds nothing in a block adds
        # nothing to the episodes, and ends no episode that its absence would not end
        watch = max(2 * self.r, self.d - self.tol if self.avoid_robots and self.d is not None else 0.0)
        at, k, watched, dist = _kernels.pair_block(xy, pairs, watch, PAIR_WINDOW)
        near = np.hypot(*(xy[at, pairs[k, 0]] - xy[at, pairs[k, 1]])) if k >= 0 else np.inf
        if every or near <= reach:      # then the closest pair is among these
            closest, pair, t = float(near), (int(pairs[k, 0]), int(pairs[k, 1])), t0 + (at + 1) * dt
        else:                                        # everybody far apart: ask a tree per sample
            # imported here, where it is needed: at import it would slow every `nsb` process
            from scipy.spatial import cKDTree

            for at in range(xy.shape[0]):
                dd, nn = (np.asarray(a) for a in cKDTree(xy[at]).query(xy[at], k=2))
                k = int(np.argmin(dd[:, 1]))
                if dd[k, 1] < closest:
                    a, b = min(k, int(nn[k, 1])), max(k, int(nn[k, 1]))
                    closest, pair, t = float(dd[k, 1]), (a, b), t0 + (at + 1) * dt
        if closest < self.min_robot[0]:
            self.min_robot = (closest, pair, t)
        self._robot_blocks(t0, dt, watched, dist)

    def _robot_blocks(self, t0: float, dt: float, pairs: NDArray[np.intp], dist: FloatArray) -> None:
        """The robot pairs' contacts and intrusions of a block, from their distances (S, P)."""
        contact = 2 * self.r
        if not self.physical:
            self.robot_contacts.block(t0, dt, pairs, dist, contact, contact)
        if self.avoid_robots and self.d is not None:
            d = self.d
            self.robot_intrusions.block(t0, dt, pairs, dist, d - self.tol, d)

    def report(self) -> dict[str, Any]:
        rc, oc = self.robot_contacts.report(), self.obstacle_contacts.report()
        ri, oi = self.robot_intrusions.report(), self.obstacle_intrusions.report()
        mr, mc = self.min_robot, self.min_clear
        return {
            "min_robot_distance": None if not np.isfinite(mr[0]) else
            {"value": mr[0], "robots": list(mr[1]), "t": mr[2]},
            "min_obstacle_clearance": None if not np.isfinite(mc[0]) else
            {"value": mc[0], "robot": mc[1], "obstacle": mc[2], "t": mc[3]},
            "contacts": {"count": rc["count"] + oc["count"], "robot_robot": rc, "robot_obstacle": oc},
            "intrusions": {"count": ri["count"] + oi["count"],
                           "total_time": ri["total_time"] + oi["total_time"],
                           "deepest": max(ri["deepest"], oi["deepest"]),
                           "robot_robot": ri, "robot_obstacle": oi},
        }
