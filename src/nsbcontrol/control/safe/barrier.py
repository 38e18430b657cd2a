"""The safe law's top level: a discrete-time barrier on the bodies, every constraint of a vehicle at once.

A set-based task (σ ≥ lower) whose rows are the distances between *body centres* — not the steered
points the stack is composed on — and from each centre to each obstacle. With c the contact
distance (2r between robots, r to an obstacle), m the noise margin and T the control period, the
discrete-time barrier condition (``docs/safety.md``) is

    J u ≥ (c + m − σ) / (k T),    i.e.  λ = 1/(k T), lower = c + m,

so that σ stays above c + m over the next period whatever the lower levels ask: a robot pair shares
its allowed closing (k = 2, each robot treats the other as an obstacle frozen where it is), an
obstacle takes it alone (k = 1). A row is a candidate while it can bind within one period: σ − c − m
below what the fastest demand can close in T.

Unlike the paper's obstacle task (one row at a time, closest first), the candidates of a vehicle are
met *simultaneously*: per vehicle a 2-D problem ``min ‖u_i − w_i‖² s.t. a_kᵀ u_i ≥ b_k`` solved
exactly by a tiny active set (single rows, then pairs with their multipliers checked). Its solution
is eq. (6) with the active set S as an equality level, ``u_i = A_S⁺ b_S + (I − A_S⁺ A_S) w_i``, so
the level is an ordinary NSB level once S is known (the dense and strict paths nest exactly that).
When the rows cannot all hold (a robot squeezed from opposite sides), the violated rows are met in
least squares — the least violation; the command check below the stack then stops what still
cannot be made safe. The demand is first limited to the robots' top speed, so that the allowance
is spent on the speed the robots can actually drive.

The body centres come from outside the stack: the control loop calls :meth:`BodyBarrier.observe`
each step with the offsets from each body centre (where it will be when the command takes effect)
to its steered point. Damping is never applied to these rows: a barrier is a hard constraint.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import pairwise
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ... import _kernels
from ..._validate import kernel_array
from ...errors import TaskDefinitionError
from ...linalg import Damping, pinv
from ...obstacles import Circle, Obstacle, ObstacleField, Segment
from ...tasks.base import DenseLevel, Level, LevelDetails
from ...tasks.set_based import SetBasedTask

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


class Rows(NamedTuple):
    """The candidate rows, one per (vehicle, other body): ``vehicle`` (c,), outward normals ``a``
    (c, 2), ``b`` (c,) the bound on ``aᵀ u_vehicle``, ``sigma`` (c,) and ``lower`` (c,)."""

    vehicle: NDArray[np.intp]
    a: FloatArray
    b: FloatArray
    sigma: FloatArray
    lower: FloatArray


class BodyBarrier(SetBasedTask):
    """Keep every body ``margin`` (m) clear of contact until the next command (period ``period``, s).

    ``radius`` is the robots' body radius (m), ``obstacles`` the environment (failed robots as
    circles of the body radius), ``max_speed`` the robots' top speed (m/s), ``avoid_robots`` whether
    robot pairs are constrained too.
    """

    kind = "body_barrier"

    def __init__(self, radius: float, margin: float, period: float, obstacles: tuple[Obstacle, ...] = (),
                 avoid_robots: bool = True, max_speed: float = np.inf, name: str | None = None) -> None:
        super().__init__(gain=1.0 / period, activation="advancing", name=name)
        for what, value in (("radius", radius), ("margin", margin)):
            if not (np.isfinite(value) and value >= 0.0):
                raise TaskDefinitionError(f"BodyBarrier.{what}", "a finite number ≥ 0", repr(value))
        if not max_speed > 0.0:
            raise TaskDefinitionError("BodyBarrier.max_speed", "a number > 0", repr(max_speed))
        self.radius, self.margin, self.period = float(radius), float(margin), float(period)
        self.obstacles = obstacles
        self.avoid_robots = avoid_robots
        self.max_speed = float(max_speed)
        self.offsets: FloatArray | None = None
        self.moving: BoolArray | None = None

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[BodyBarrier, FloatArray]:
        """A random instance: robots and a segment, some bodies inside the margin (contract tests)."""
        n = int(rng.integers(1, 8))
        task = cls(0.03, float(rng.uniform(0.0, 0.02)), float(rng.uniform(0.05, 0.3)),
                   (Segment((0.0, 0.5), (0.6, 0.5)), Circle((0.3, 0.1), 0.05)), max_speed=0.5)
        p = rng.uniform(0.0, 0.6, (n, 2))
        task.observe(rng.uniform(-0.04, 0.04, (n, 2)))
        return task, p

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The environment (failed robots as circles of the body radius)."""
        return self._field.obstacles

    @obstacles.setter
    def obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        self._field = ObstacleField(obstacles)

    # -- the bodies ------------------------------------------------------------------------------
    def observe(self, offsets: FloatArray | None, moving: BoolArray | None = None) -> None:
        """Set, for this step, each steered point's offset (n, 2) from its body centre (None: the
        steered points are the centres) and which robots move (the others are left alone)."""
        self.offsets = None if offsets is None else np.asarray(offsets, dtype=np.float64)
        self.moving = moving

    def centres(self, p: FloatArray) -> FloatArray:
        return p if self.offsets is None else p - self.offsets

    def rows(self, p: FloatArray, reach: float = np.inf, frozen: FloatArray | None = None) -> Rows:
        """The rows of the bodies within ``reach`` (m) of their bound; other robots taken at
        ``frozen`` (default: where they are)."""
        c = self.centres(p)
        others = c if frozen is None else self.centres(frozen)
        n, r, m = len(c), self.radius, self.margin
        vehicle: list[NDArray[np.intp]] = []
        a: list[FloatArray] = []
        sigma: list[FloatArray] = []
        lower: list[FloatArray] = []
        share: list[FloatArray] = []
        if self.avoid_robots and n > 1:
            i_idx, j_idx, diff, s = _robot_pairs(c, others, 2 * r + m + reach)
            coincident = s <= 1e-12      # a direction all the same: by index, as the obstacle task does
            safe_s = np.where(coincident, 1.0, s)
            normal = diff / safe_s[:, None]
            normal[coincident] = np.column_stack([np.where(i_idx[coincident] < j_idx[coincident], -1.0, 1.0),
                                                  np.zeros(int(coincident.sum()))])
            vehicle.append(i_idx)
            a.append(normal)
            sigma.append(s)
            lower.append(np.full(len(s), 2 * r + m))
            share.append(np.full(len(s), 2.0))
        if len(self._field):
            dist, nrm = self._field.distances_normals(c)        # (n, m), (n, m, 2)
            near_v, near_k = np.nonzero(dist - r - m < reach)   # by vehicle, then listing order
            vehicle.append(near_v)
            a.append(nrm[near_v, near_k])
            sigma.append(dist[near_v, near_k])
            lower.append(np.full(len(near_v), r + m))
            share.append(np.ones(len(near_v)))
        if not vehicle:
            return Rows(np.zeros(0, dtype=np.intp), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))
        veh = np.concatenate(vehicle).astype(np.intp)
        sig, low, k = np.concatenate(sigma), np.concatenate(lower), np.concatenate(share)
        order = np.argsort(veh, kind="stable")
        b = (low - sig) / (k * self.period)
        return Rows(veh[order], np.concatenate(a)[order], b[order], sig[order], low[order])

    # -- the task function (every row; other robots frozen, as each vehicle sees them) ----------
    def sigma(self, p: FloatArray) -> FloatArray:
        return self.rows(p).sigma

    def frozen(self, p0: FloatArray) -> Callable[[FloatArray], FloatArray]:
        def f(p: FloatArray) -> FloatArray:
            return self.rows(p, frozen=p0).sigma
        return f

    def jacobian(self, p: FloatArray) -> FloatArray:
        rows = self.rows(p)
        J = np.zeros((len(rows.b), 2 * len(p)))
        k = np.arange(len(rows.b))
        J[k, 2 * rows.vehicle] = rows.a[:, 0]
        J[k, 2 * rows.vehicle + 1] = rows.a[:, 1]
        return J

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        rows = self.rows(p)
        return rows.lower, np.full(len(rows.lower), np.inf)

    # -- the level -------------------------------------------------------------------------------
    def demand(self, p: FloatArray, w_below: FloatArray) -> FloatArray:
        """The lower levels' velocity limited to the robots' top speed (per vehicle, direction kept)."""
        w = w_below.reshape(-1, 2)
        speed = np.hypot(w[:, 0], w[:, 1])
        over = speed > self.max_speed
        if not over.any():
            return w_below
        out = w.copy()
        out[over] *= (self.max_speed / speed[over])[:, None]
        return out.reshape(-1)

    def _reach(self, w: FloatArray) -> float:
        fastest = float(np.hypot(w[:, 0], w[:, 1]).max()) if len(w) else 0.0
        return 2.0 * fastest * self.period + self.margin

    def _selection(self, p: FloatArray, w: FloatArray) -> tuple[Rows, IntArray, BoolArray]:
        """The candidate rows for demand ``w`` (n, 2), each vehicle's first row (n + 1,) and the
        rows of the active sets (flags, compiled :func:`~nsbcontrol._kernels.barrier_sets`)."""
        rows = self.rows(p, self._reach(w))
        starts = np.searchsorted(rows.vehicle, np.arange(len(p) + 1))
        # a vehicle whose rows all hold with room to spare has an empty active set: only the rest
        # are solved, the solver's own test (to within its tolerance) deciding
        slack = np.einsum("kc,kc->k", rows.a, w[rows.vehicle]) - rows.b
        unsure = np.zeros(len(p), dtype=bool)
        unsure[rows.vehicle[slack < SURELY_FEASIBLE]] = True
        if self.moving is not None:
            unsure &= self.moving
        w = kernel_array(w)
        sel = _kernels.barrier_sets(w, kernel_array(rows.a), rows.b, starts, unsure, FEASIBLE_TOL)
        return rows, starts, sel

    def active_sets(self, p: FloatArray, w: FloatArray) -> tuple[Rows, list[NDArray[np.intp]]]:
        """The candidate rows for demand ``w`` (n, 2) and, per vehicle, the rows (indices into
        them) of its active set: empty when the demand is safe as it is."""
        rows, starts, sel = self._selection(p, w)
        return rows, _sets(sel, starts, len(p))

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        n = len(p)
        w = self.demand(p, w_below).reshape(n, 2)
        rows, starts, sel = self._selection(p, w)
        out = _kernels.barrier_meet(kernel_array(w), kernel_array(rows.a),
                                    rows.b, starts, sel)
        change = (w - w_below.reshape(n, 2)).reshape(-1)

        def details() -> LevelDetails:
            sets = _sets(sel, starts, n)

            def velocity() -> FloatArray:
                vel: FloatArray = _kernels.barrier_meet(np.zeros((n, 2)), kernel_array(rows.a),
                                                        rows.b, starts, sel)
                return vel.reshape(-1) + _project_sets(rows, sets, change.reshape(n, 2)).reshape(-1)

            def project(x: FloatArray) -> FloatArray:
                return _project_sets(rows, sets, x.reshape(n, 2)).reshape(-1)

            kept = np.concatenate(sets) if sets else np.zeros(0, dtype=np.intp)
            # the violation of the rows applied (zero while a body is outside its margin)
            return LevelDetails(velocity, project, np.maximum(0.0, rows.lower[kept] - rows.sigma[kept]),
                                lambda: sum(int(np.linalg.matrix_rank(rows.a[S])) for S in sets if len(S)),
                                ())

        return Level(self, out.reshape(-1), details)

    def dense_levels_on(self, p: FloatArray, t: float, w_below: FloatArray,
                        damping: Damping | None = None) -> list[DenseLevel]:
        """Per vehicle, its active set for the demand ``w_below`` as one equality level."""
        n = len(p)
        rows, sets = self.active_sets(p, w_below.reshape(n, 2))
        return [self._dense(rows, S, n) for S in sets if len(S)]

    def dense_levels(self, p: FloatArray, t: float, damping: Damping | None = None) -> list[DenseLevel]:
        """Per vehicle, every candidate row (within any reach) as one equality level."""
        rows = self.rows(p)
        starts = np.searchsorted(rows.vehicle, np.arange(len(p) + 1))
        return [self._dense(rows, np.arange(lo, hi), len(p)) for lo, hi in pairwise(starts) if hi > lo]

    def _dense(self, rows: Rows, S: NDArray[np.intp], n: int) -> DenseLevel:
        J = np.zeros((len(S), 2 * n))
        i = int(rows.vehicle[S[0]])
        J[:, 2 * i:2 * i + 2] = rows.a[S]
        return DenseLevel(J, rows.b[S], rows.lower[S] - rows.sigma[S])

    # -- every candidate as an equality (the contract's velocity and projector) ------------------
    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        out = np.zeros(2 * len(p))
        for lv in self.dense_levels(p, t):
            out = out + pinv(lv.J, damping).J_pinv @ lv.rhs
        return out

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        out = np.array(w, dtype=np.float64, copy=True)
        for lv in self.dense_levels(p, 0.0):
            out = out - pinv(lv.J).exact @ (lv.J @ out)
        return out

    def rank(self, p: FloatArray) -> int:
        return sum(int(np.linalg.matrix_rank(lv.J)) for lv in self.dense_levels(p, 0.0))

    def sigma_tilde(self, p: FloatArray, t: float = 0.0) -> FloatArray:
        """lower − σ of the rows beyond their bound (zero inside the set)."""
        rows = self.rows(p)
        err = rows.lower - rows.sigma
        return err[err > 0.0]


def _robot_pairs(c: FloatArray, others: FloatArray, reach: float) -> tuple[
        NDArray[np.intp], NDArray[np.intp], FloatArray, FloatArray]:
    """Ordered pairs (i, j ≠ i) of centres ``c`` (n, 2) with ``others[j]`` closer than ``reach``
    (m), by i then j: indices, ``c[i] − others[j]`` and its norm."""
    n = len(c)
    if n >= _kernels.GRID_MIN_PAIRS and others is c and np.isfinite(reach):
        ptr, idx = _kernels.neighbours(c, reach)
        i_idx = np.repeat(np.arange(n, dtype=np.intp), np.diff(ptr))    # lists ascending: by i, j
        j_idx = idx.astype(np.intp)
        diff = c[i_idx] - c[j_idx]
        dist = np.hypot(diff[:, 0], diff[:, 1])
        keep = dist < reach
        return i_idx[keep], j_idx[keep], diff[keep], dist[keep]
    diff = c[:, None, :] - others[None, :, :]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    np.fill_diagonal(dist, np.inf)
    i_idx, j_idx = np.nonzero(dist < reach)
    return i_idx, j_idx, diff[i_idx, j_idx], dist[i_idx, j_idx]


def meet_rows(A: FloatArray, b: FloatArray, w: FloatArray) -> FloatArray:
    """``A⁺ b + (I − A⁺A) w``: the rows ``A`` (k, 2) met as equalities (least squares, minimum
    change, when k > 2 or they are dependent); one vehicle of :func:`~nsbcontrol._kernels.barrier_meet`."""
    k = len(b)
    out: FloatArray = _kernels.barrier_meet(
        kernel_array(w).reshape(1, 2), kernel_array(A),
        np.asarray(b, dtype=np.float64), np.array([0, k], dtype=np.intp), np.ones(k, dtype=np.bool_))[0]
    return out


def _project_sets(rows: Rows, sets: list[NDArray[np.intp]], x: FloatArray) -> FloatArray:
    out = x.copy()
    for i, S in enumerate(sets):
        if len(S):
            A = rows.a[S]
            out[i] = x[i] - np.linalg.lstsq(A, A @ x[i], rcond=None)[0]
    return out


#: The tolerance of :func:`active_set`'s feasibility test.
FEASIBLE_TOL = 1e-10
#: A row whose slack is at least this holds under that test whatever the rounding of its product.
SURELY_FEASIBLE = -FEASIBLE_TOL + 1e-9


def active_set(w: FloatArray, A: FloatArray, b: FloatArray) -> NDArray[np.intp]:
    """The active set (row indices) of ``argmin ‖u − w‖ s.t. A u ≥ b`` in 2-D (unit rows): none if
    w is feasible; else the best feasible projection on one row (the optimum of its relaxation, so
    optimal outright when it satisfies the others), or on the corner of two (both multipliers ≥ 0);
    if nothing is feasible, the violated rows (met in least squares). One vehicle of
    :func:`~nsbcontrol._kernels.barrier_sets`, which every path uses."""
    sel = _kernels.barrier_sets(kernel_array(w).reshape(1, 2),
                                kernel_array(A), kernel_array(b),
                                np.array([0, len(b)], dtype=np.intp), np.ones(1, dtype=np.bool_),
                                FEASIBLE_TOL)
    return np.flatnonzero(sel).astype(np.intp)


def _sets(sel: BoolArray, starts: IntArray, n: int) -> list[NDArray[np.intp]]:
    """Per vehicle, the indices of its selected rows (rows ordered by vehicle)."""
    sets: list[NDArray[np.intp]] = [np.zeros(0, dtype=np.intp)] * n
    chosen = np.flatnonzero(sel)
    if len(chosen):
        owner = np.searchsorted(starts, chosen, side="right") - 1
        cut = np.flatnonzero(np.diff(owner)) + 1
        for i, part in zip(owner[np.r_[0, cut]].tolist(), np.split(chosen, cut), strict=True):
            sets[i] = part
    return sets
