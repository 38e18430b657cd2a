"""The obstacle- and collision-avoidance task of section III-C, one per vehicle, nested closest first."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from .. import _kernels
from .. import _validate as v
from ..errors import TaskDefinitionError
from ..linalg import Damping
from ..obstacles import Obstacle, pack
from ..registry import register_task
from ..spec import Clearance, Positive, TaskSpecBase
from .base import ActiveObstacle, DenseLevel, Desired, FoldOp, Level, LevelDetails, TaskContext
from .set_based import ACTIVATIONS, Activation, SetBasedTask

if TYPE_CHECKING:
    from ..control.safe.escape import Escape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["ACTIVATIONS", "Activation", "Candidates", "ObstacleAvoidance", "ObstacleAvoidanceSpec"]

#: The numpy reference finds robot pairs with a KD-tree from this many robots on.
KDTREE_MIN_ROBOTS = 128
#: From this many robots on, the compiled path finds robot neighbours on a cell grid instead of
#: checking all pairs (measured in ``bench/bench_nsb_velocity.py --neighbours``).
GRID_MIN_ROBOTS = 32

_SOURCE_NAMES = ("obstacle", "robot")


@dataclass(frozen=True, slots=True)
class Candidates:
    """Obstacle tasks whose distance is below the safety distance, sorted by vehicle then priority.

    One row per candidate: ``ints`` (c, 5) = [vehicle, source (0 environment obstacle, 1 other
    robot), index (obstacle or robot), order (0 = closest = highest priority in its vehicle),
    active (0/1)] and ``floats`` (c, 3) = [distance sigma_o (m), r̂x, r̂y]. (Two arrays, the layout
    the compiled kernels share.)
    """

    ints: IntArray
    floats: FloatArray

    @property
    def vehicle(self) -> IntArray:
        return self.ints[:, 0]

    @property
    def source(self) -> IntArray:
        return self.ints[:, 1]

    @property
    def index(self) -> IntArray:
        return self.ints[:, 2]

    @property
    def order(self) -> IntArray:
        return self.ints[:, 3]

    @property
    def active(self) -> NDArray[np.bool_]:
        return self.ints[:, 4].astype(bool)

    @property
    def distance(self) -> FloatArray:
        return self.floats[:, 0]

    @property
    def normal(self) -> FloatArray:
        return self.floats[:, 1:3]

    def __len__(self) -> int:
        return len(self.ints)


class ObstacleAvoidanceSpec(TaskSpecBase):
    """The obstacle- and collision-avoidance task in a mission file (section III-C)."""

    reads_references: ClassVar[bool] = False

    safety_distance: Positive = Field(0.16, description="d = σ_o,d, m.")
    gain: Positive = Field(0.5, description="λ_o, 1/s.")
    avoid_robots: bool = Field(True, description="Also avoid the other robots.")
    activation: Literal["advancing", "distance"] = Field(
        "advancing", description="Activation rule (see the library).")

    def clearance(self) -> Clearance:
        return Clearance(self.safety_distance, self.avoid_robots)


@register_task
class ObstacleAvoidance(SetBasedTask):
    """Obstacle and collision avoidance, section III-C — a task per vehicle and obstacle.

    For vehicle i and an obstacle with closest point p_o:
    ``sigma_o = ‖p_i − p_o‖`` (m), ``sigma_o,d = d``, ``J_o = r̂ᵀ`` (1, 2) on vehicle i's columns,
    ``r̂ = (p_i − p_o)/‖p_i − p_o‖``, so (eq. 9) ``v_o = lambda_o (d − sigma_o) r̂`` and
    ``N_o = I₂ − r̂ r̂ᵀ`` on vehicle i's 2×2 block (identity elsewhere). Solid obstacles give a
    negative sigma_o inside, which pushes the vehicle out (see :mod:`nsbcontrol.obstacles`).

    A (vehicle, obstacle) pair is a *candidate* while ``sigma_o < d`` (strictly). A vehicle's
    candidates are ordered closest first (ties: environment obstacles in listing order, then other
    robots by index) and nested as eq. (6) nests tasks: the closest has the highest priority.
    Vehicles never interact inside this task (their blocks are disjoint), so other robots count as
    obstacles frozen at their current position — the paper's per-vehicle, non-aggregate task.

    Activation, chosen by ``activation``:

    * ``"distance"`` — every candidate is active (the formula read literally). A robot that the
      lower tasks want to take out of the safety area is then held on its rim, since ``N_o``
      removes the outward motion as well.
    * ``"advancing"`` (default) — "an obstacle in the advancing direction": examining candidates
      from the farthest to the closest, a candidate is dropped when the velocity ``w`` composed so
      far for that vehicle (lower levels and the farther candidates kept) already leaves the safety
      area at least as fast as the task would, ``J_o w ≥ lambda_o (d − sigma_o)``; otherwise it is
      applied, ``w ← v_o + N_o w``. This is the one-sided, set-based reading of Moe et al. (2016).

    Degenerate geometry gives finite outputs: a robot exactly on a point obstacle is pushed along
    ``+x``; two coincident robots i < j are pushed apart along ``−x`` (i) and ``+x`` (j).

    Args:
        obstacles: static obstacles (:mod:`nsbcontrol.obstacles`).
        safety_distance: ``d`` = sigma_o,d, m (the paper: 0.16).
        gain: ``lambda_o``, 1/s (the paper: 0.5).
        avoid_robots: also avoid the other robots, as point obstacles.
        activation: ``"advancing"`` or ``"distance"``.
        compiled: use the compiled kernel (default); ``False`` runs the numpy reference
            implementation, which gives the same results more slowly.
    """

    kind = "obstacle_avoidance"
    Spec = ObstacleAvoidanceSpec

    @classmethod
    def from_spec(cls, spec: ObstacleAvoidanceSpec, ctx: TaskContext) -> ObstacleAvoidance:
        return cls(ctx.obstacles, spec.safety_distance, spec.gain, spec.avoid_robots, spec.activation,
                   name=spec.name, compiled=ctx.compiled, escape=ctx.escape, ids=ctx.active)

    def __init__(self, obstacles: Sequence[Obstacle] = (), safety_distance: float = 0.16,
                 gain: float = 0.5, avoid_robots: bool = False,
                 activation: Activation = "advancing", name: str | None = None,
                 compiled: bool = True, escape: Escape | None = None,
                 ids: IntArray | None = None) -> None:
        super().__init__(gain, activation, name)
        self.lambda_o = float(self.Lambda)
        self.d = v.positive_scalar(safety_distance, "ObstacleAvoidance.safety_distance",
                                   TaskDefinitionError)
        obstacles = tuple(obstacles)
        for k, ob in enumerate(obstacles):
            if not isinstance(ob, Obstacle):
                raise TaskDefinitionError(f"ObstacleAvoidance.obstacles[{k}]",
                                          "an Obstacle (Point, Circle, Segment, Polyline, Polygon)",
                                          v.describe(ob))
        self.obstacles: tuple[Obstacle, ...] = obstacles
        if not isinstance(avoid_robots, bool):
            raise TaskDefinitionError("ObstacleAvoidance.avoid_robots", "True or False",
                                      v.describe(avoid_robots))
        self.avoid_robots = avoid_robots
        #: The trap escape (its latches outlive this object) and the team index of each vehicle.
        self.escape, self.ids = escape, ids
        # None selects the numpy reference path (user-defined obstacle types, or compiled=False)
        self._packed = pack(self.obstacles) if compiled else None
        self._op: FoldOp | None = None      # the fold's op without damping

    # -- candidates ------------------------------------------------------------------------------
    def _robot_pairs(self, p: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
        """Pairs i < j with ‖p_i − p_j‖ < d: indices and distances (numpy reference)."""
        n = len(p)
        if n < 2 or not self.avoid_robots:
            empty = np.zeros(0, dtype=np.intp)
            return empty, empty, np.zeros(0)
        if n < KDTREE_MIN_ROBOTS:
            i, j = np.triu_indices(n, 1)
        else:
            # imported here, where it is needed: at import it would slow every `nsb` process
            from scipy.spatial import cKDTree

            pairs = cKDTree(p).query_pairs(self.d, output_type="ndarray")
            i, j = pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)  # any order: sorted later
        dist = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
        close = dist < self.d
        return i[close], j[close], dist[close]

    def reference_candidates(self, p: FloatArray) -> Candidates:
        """Every (vehicle, obstacle) pair with ``sigma_o < d``, sorted for nesting (numpy).

        The definition the compiled :meth:`candidates` is tested against.
        """
        veh, src, idx, dist, nrm = [], [], [], [], []
        for k, ob in enumerate(self.obstacles):
            od = ob.distance(p)
            near = np.flatnonzero(od.distance < self.d)
            if near.size:
                veh.append(near)
                src.append(np.zeros(near.size, dtype=np.intp))
                idx.append(np.full(near.size, k, dtype=np.intp))
                dist.append(od.distance[near])
                nrm.append(od.normal[near])
        i, j, dij = self._robot_pairs(p)
        if i.size:
            diff = p[i] - p[j]
            with np.errstate(divide="ignore", invalid="ignore"):
                r_ij = diff / dij[:, None]
            r_ij[dij <= 1e-12] = (-1.0, 0.0)      # coincident, i < j: i goes −x, j goes +x
            veh += [i, j]
            src += [np.ones(i.size, dtype=np.intp)] * 2
            idx += [j, i]
            dist += [dij, dij]
            nrm += [r_ij, -r_ij]
        if not veh:
            return Candidates(np.zeros((0, 5), dtype=np.intp), np.zeros((0, 3)))
        vehicle, source, index = np.concatenate(veh), np.concatenate(src), np.concatenate(idx)
        distance, normal = np.concatenate(dist), np.concatenate(nrm)
        tie = index + source * len(self.obstacles)   # environment in listing order, then robots
        order = np.lexsort((tie, distance, vehicle))
        vehicle, source, index = vehicle[order], source[order], index[order]
        distance, normal = distance[order], normal[order]
        first = np.flatnonzero(np.r_[True, vehicle[1:] != vehicle[:-1]])
        counts = np.diff(np.r_[first, len(vehicle)])
        rank = np.arange(len(vehicle)) - np.repeat(first, counts)
        ints = np.stack([vehicle, source, index, rank, np.ones_like(rank)], axis=1)
        return Candidates(ints.astype(np.intp), np.column_stack([distance, normal]))

    def candidates(self, p: FloatArray) -> Candidates:
        """As :meth:`reference_candidates`, computed by the compiled kernel (O(n·edges + pairs))."""
        pk = self._packed
        if pk is None:
            return self.reference_candidates(p)
        q = v.kernel_array(p)
        ints, flts, _ = _kernels.candidates(q, self.d, pk.shapes, pk.params, pk.edges, *self._neighbours(q))
        return Candidates(ints, flts)

    def _neighbours(self, p: FloatArray) -> tuple[bool, IntArray, IntArray, bool]:
        """Kernel arguments for robot neighbours: (avoid_robots, CSR pointers, indices, all_pairs).

        Below GRID_MIN_ROBOTS the kernel checks all pairs (cheaper than building a grid); above,
        a hashed cell grid gives the pairs within d in O(n + pairs).
        """
        if not self.avoid_robots or len(p) < GRID_MIN_ROBOTS:
            return self.avoid_robots, _NO_NEIGHBOURS, _NO_NEIGHBOURS, True
        ptr, idx = _kernels.neighbours(p, self.d)
        return True, ptr, idx, False

    # -- the task function (the contract) -------------------------------------------------------
    def sigma(self, p: FloatArray) -> FloatArray:
        """Distances of the current candidates (c,), in nesting order."""
        return self.reference_candidates(p).distance

    def jacobian(self, p: FloatArray) -> FloatArray:
        """Rows ``r̂ᵀ`` of the current candidates (c, 2n), each on its vehicle's columns."""
        return self._rows(self.reference_candidates(p), len(p))

    @staticmethod
    def _rows(c: Candidates, n: int) -> FloatArray:
        J = np.zeros((len(c.vehicle), 2 * n))
        rows = np.arange(len(c.vehicle))
        J[rows, 2 * c.vehicle] = c.normal[:, 0]
        J[rows, 2 * c.vehicle + 1] = c.normal[:, 1]
        return J

    def desired(self, t: float) -> Desired:
        return Desired(np.array([self.d]), np.zeros(1))

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        """The set-based form: every candidate row keeps ``sigma_o ≥ d`` (no upper bound)."""
        m = len(self.reference_candidates(p))
        return np.full(m, self.d), np.full(m, np.inf)

    def sigma_tilde(self, p: FloatArray, t: float = 0.0) -> FloatArray:
        """``d − sigma_o`` of the candidates, in nesting order."""
        return self.d - self.sigma(p)

    def frozen(self, p0: FloatArray) -> Callable[[FloatArray], FloatArray]:
        c = self.reference_candidates(p0)
        others = p0[np.where(c.source == 1, c.index, 0)]   # the other robots, frozen at p0

        def sigma_frozen(p: FloatArray) -> FloatArray:
            out = np.empty(len(c.vehicle))
            for k in range(len(out)):
                q = p[c.vehicle[k]]
                if c.source[k] == 0:
                    out[k] = self.obstacles[c.index[k]].distance(q[None, :]).distance[0]
                else:
                    out[k] = float(np.linalg.norm(q - others[k]))
            return out

        return sigma_frozen

    # -- nesting (fast path) ---------------------------------------------------------------------
    def _speed(self, damping: Damping | None) -> float:
        """lambda_o, shrunk by damping (every J_o has the single singular value 1)."""
        return self.lambda_o if damping is None else self.lambda_o * damping.factor(1.0)

    def _nest(self, c: Candidates, w: FloatArray, speed: float, advancing: bool = False,
              use_active: bool = False, with_task: bool = True) -> FloatArray:
        """Nest the candidates onto ``w`` (n, 2), farthest first (kernel ``nest``).

        With ``use_active`` only the rows flagged active are applied; otherwise all are, or those
        the advancing rule keeps (the flags are then updated).
        """
        out: FloatArray = _kernels.nest(v.kernel_array(w), c.ints, c.floats, self.d,
                                        self.lambda_o, speed, advancing, use_active, with_task)
        return out

    def demand(self, p: FloatArray, w_below: FloatArray) -> FloatArray:
        """With an escape, the demand of trapped vehicles replaced by motion along their obstacle."""
        if self.escape is None:
            return w_below
        return self._escaped(p, self.candidates(p), w_below.reshape(len(p), 2)).reshape(-1)

    def _escaped(self, p: FloatArray, c: Candidates, w: FloatArray) -> FloatArray:
        """The demands ``w`` (n, 2) after the escape, from the candidates ``c`` at ``p``."""
        if self.escape is None or not (len(c) or self.escape.latched):
            return w
        ids = self.ids if self.ids is not None else np.arange(len(p))
        out: FloatArray = self.escape.apply(w, c.vehicle, c.source, c.index, c.order, c.distance,
                                            c.normal, p, ids, self.obstacles, self.d)
        return out

    def report_active(self, c: Candidates) -> tuple[ActiveObstacle, ...]:
        """The active candidates as report records."""
        return tuple(ActiveObstacle(int(row[0]), _SOURCE_NAMES[row[1]], int(row[2]),
                                    float(c.floats[k, 0]), int(row[3]))
                     for k, row in enumerate(c.ints) if row[4])

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        n = len(p)
        speed = self._speed(damping)
        advancing = self.activation == "advancing"
        pk = self._packed
        w = w_below.reshape(n, 2)
        if pk is None or self.escape is not None:
            # the escape needs the candidates before nesting: find them once, then nest
            c = self.candidates(p)
            w = self._escaped(p, c, w)
            out = self._nest(c, w, speed, advancing)
        else:
            q = v.kernel_array(p)
            ints, flts, out = _kernels.avoid(
                q, v.kernel_array(w), self.d, self.lambda_o, speed,
                advancing, pk.shapes, pk.params, pk.edges, *self._neighbours(q))
            c = Candidates(ints, flts)
        escaped = not np.array_equal(w, w_below.reshape(n, 2))
        if len(c) == 0:     # nothing to avoid; a latched escape still follows its boundary
            own = (w - w_below.reshape(n, 2)).reshape(-1)
            return Level(self, w.reshape(-1), lambda: LevelDetails(own, _identity, np.zeros(0), 0, ()))

        def details() -> LevelDetails:
            def velocity() -> FloatArray:
                if escaped:  # the escape's change of the demand counts as this level's own velocity
                    return out.reshape(-1) - self._nest(c, w_below.reshape(n, 2), speed, use_active=True,
                                                        with_task=False).reshape(-1)
                return self._nest(c, np.zeros((n, 2)), speed, use_active=True).reshape(-1)

            def project(w: FloatArray) -> FloatArray:
                return self._nest(c, w.reshape(n, 2), speed, use_active=True,
                                  with_task=False).reshape(-1)

            active = c.active
            return LevelDetails(velocity, project, self.d - c.distance[active],
                                lambda: vehicle_rank(c.vehicle[active], c.normal[active]),
                                self.report_active(c))

        return Level(self, out.reshape(-1), details)

    def fold_op(self, p: FloatArray, t: float, damping: Damping | None = None) -> FoldOp | None:
        if self.escape is not None:    # the escape reshapes the demand in Python
            return None
        return self._kernel_op(damping)

    def escape_op(self, damping: Damping | None = None) -> FoldOp | None:
        return None if self.escape is None else self._kernel_op(damping)

    def _kernel_op(self, damping: Damping | None) -> FoldOp | None:
        pk = self._packed
        if pk is None:
            return None
        if damping is None and self._op is not None:
            return self._op
        # the fold finds the robot neighbours on its own grid: without damping, the same op at
        # every step
        op = FoldOp(_kernels.FOLD_AVOID, avoid=(
            self.d, self.lambda_o, self._speed(damping), self.activation == "advancing", pk.shapes,
            pk.params, pk.edges, self.avoid_robots), fixed=damping is None)
        if damping is None:
            self._op = op
        return op

    def clearance(self) -> Clearance:
        return Clearance(self.d, self.avoid_robots)

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        """Eq. (9) for every candidate, nested closest first (all candidates active)."""
        c = self.candidates(p)
        return self._nest(c, np.zeros_like(p), self._speed(damping)).reshape(-1)

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        """Product of the candidates' ``N_o = I − r̂ r̂ᵀ`` per vehicle block (all candidates)."""
        c = self.candidates(p)
        return self._nest(c, w.reshape(-1, 2), 0.0, with_task=False).reshape(-1)

    def rank(self, p: FloatArray) -> int:
        """Rank of the candidates' stacked rows: per vehicle, the rank of its normals (≤ 2)."""
        c = self.candidates(p)
        return vehicle_rank(c.vehicle, c.normal)

    # -- dense form ------------------------------------------------------------------------------
    def dense_levels(self, p: FloatArray, t: float,
                     damping: Damping | None = None) -> list[DenseLevel]:
        """One dense level per candidate, closest of every vehicle first, then the next closest.

        With ``activation="advancing"`` each level is one-sided: the composer skips it when the
        velocity composed below already satisfies ``J_o w ≥ lambda_o (d − sigma_o)``.
        """
        c = self.reference_candidates(p)
        J = self._rows(c, len(p))
        err = self.d - c.distance
        rhs = self.lambda_o * err
        sense = 1 if self.activation == "advancing" else 0     # σ_o ≥ d: a lower bound
        info = self.report_active(c)
        order = np.lexsort((c.vehicle, c.order))
        return [DenseLevel(J[k:k + 1], rhs[k:k + 1], err[k:k + 1], sense, info[k])
                for k in order]


    def robot_errors(self, sigma_tilde: FloatArray, active: tuple[ActiveObstacle, ...],
                     n: int) -> FloatArray:
        """Per robot, the largest d − σ_o of its active obstacle tasks (m); NaN when none is active."""
        out = np.full(n, np.nan)
        for k, a in enumerate(active):
            out[a.vehicle] = np.fmax(out[a.vehicle], sigma_tilde[k])
        return out


def vehicle_rank(vehicle: IntArray, normal: FloatArray, tol: float = 1e-9) -> int:
    """Rank of rows ``r̂ᵀ`` on their vehicles' columns: per vehicle 1 if all its normals are parallel,
    2 if two of them are not (the rows of different vehicles are independent)."""
    if len(vehicle) == 0:
        return 0
    return int(_kernels.vehicle_rank(v.kernel_array(vehicle, np.intp),
                                     v.kernel_array(normal), float(tol)))


def _identity(w: FloatArray) -> FloatArray:
    return w


_NO_NEIGHBOURS = np.zeros(1, dtype=np.intp)
