"""Sampled-data safety of the bodies: a barrier on the composed velocities and a check of the actual commands.

The paper's obstacle task keeps the *steered points* d apart and acts at the control rate; bodies can
still touch (a point 4 cm ahead of each axle, 0.2 m/s against T = 0.2 s and an 8 cm margin between d
and contact). Two layers make contact impossible between commands (``docs/safety.md`` derives them):

1. **Barrier** (above the task stack, per vehicle, every constraint at once): with σ the distance
   between body centres (robots) or from a centre to an obstacle, c the contact distance (2r, or r)
   and m the noise margin, the velocity u_i of vehicle i must satisfy
   ``r̂ᵀ u_i ≥ −(σ − c − m) / (k T)`` — a robot pair shares the allowed closing (k = 2), an obstacle
   takes it alone (k = 1). It only forbids approaching, never demands a push; the per-vehicle
   problem ``min ‖u_i − w_i‖²`` under these half-planes is solved exactly by a tiny active set in 2-D
   (single constraints, then pairs with their multipliers checked), with least violation when the
   constraints cannot all hold.
2. **Command check** (after the heading controller, on what the robots will really do): each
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

from .obstacles import Obstacle
from .robots import Command, RobotModel

FloatArray = NDArray[np.float64]

#: Linear-speed factors the command check tries, in order, before turning in place.
SLOWDOWN = (0.5, 0.25, 0.0)
#: Inside the margin a robot may only move away, by at least this much per period, m.
RETREAT = 0.001


@dataclass
class SafetyLayer:
    """The two layers for a team of ``n`` robots of ``model`` among ``obstacles``, control period ``T``."""

    obstacles: tuple[Obstacle, ...]
    model: RobotModel
    period: float
    margin: float
    avoid_robots: bool = True
    samples: int = 8
    barrier_enabled: bool = True
    check_enabled: bool = True
    #: How often each layer changed something (for reports).
    barrier_acted: int = 0
    check_acted: int = 0

    @property
    def radius(self) -> float:
        return float(self.model.body_radius)

    # -- 1. the barrier ---------------------------------------------------------------------------
    def constraints(self, centres: FloatArray, reach: float) -> list[list[tuple[FloatArray, float]]]:
        """Per vehicle, the half-planes ``(r̂, b)``: ``r̂ᵀu ≥ b``, for the robots and obstacles within
        ``reach`` of contact."""
        n = len(centres)
        rows: list[list[tuple[FloatArray, float]]] = [[] for _ in range(n)]
        r, m, T = self.radius, self.margin, self.period
        if self.avoid_robots and n > 1:
            diff = centres[:, None, :] - centres[None, :, :]
            dist = np.hypot(diff[..., 0], diff[..., 1])
            i_idx, j_idx = np.nonzero((dist - 2 * r < reach) & ~np.eye(n, dtype=bool))
            for i, j in zip(i_idx, j_idx, strict=True):
                s = dist[i, j]
                normal = diff[i, j] / s if s > 1e-12 else np.array([-1.0 if i < j else 1.0, 0.0])
                rows[i].append((normal, -(s - 2 * r - m) / (2 * T)))
        for ob in self.obstacles:
            od = ob.distance(centres)
            for i in np.flatnonzero(od.distance - r < reach):
                rows[i].append((od.normal[i], -(float(od.distance[i]) - r - m) / T))
        return rows

    def barrier(self, centres: FloatArray, u: FloatArray, max_speed: float,
                moving: NDArray[np.bool_] | None = None) -> FloatArray:
        """The velocities (n, 2) nearest to ``u`` that keep every body's closing speed within its
        allowance until the next command (robots not ``moving`` are left alone: they are stopped)."""
        fastest = float(np.hypot(u[:, 0], u[:, 1]).max()) if len(u) else 0.0
        reach = 2.0 * fastest * self.period + self.margin     # what two robots can close in a period
        out = np.array(u, dtype=np.float64, copy=True)
        for i, rows in enumerate(self.constraints(centres, reach)):
            if rows and (moving is None or moving[i]):
                new = project_halfplanes(out[i], rows, max_speed)
                if not np.array_equal(new, out[i]):
                    self.barrier_acted += 1
                    out[i] = new
        return out

    # -- 2. the command check ---------------------------------------------------------------------
    def _clearances(self, paths: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Minimum over the predicted samples of each pair's centre distance (n, n) and of each
        robot's obstacle distance (n,); ``paths`` (K, n, 2), sample 0 the present."""
        n = paths.shape[1]
        pair = np.full((n, n), np.inf)
        if self.avoid_robots and n > 1:
            d = paths[:, :, None, :] - paths[:, None, :, :]
            pair = np.hypot(d[..., 0], d[..., 1]).min(axis=0)
            np.fill_diagonal(pair, np.inf)
        obst = np.full(n, np.inf)
        flat = paths.reshape(-1, 2)
        for ob in self.obstacles:
            obst = np.minimum(obst, ob.distance(flat).distance.reshape(paths.shape[:2]).min(axis=0))
        return pair, obst

    def _paths(self, poses: FloatArray, cmd: Command) -> FloatArray:
        K = self.samples
        block = np.broadcast_to(cmd.actuators, (K,) + cmd.actuators.shape).copy()
        traj = self.model.integrate(poses, block, cmd.actuators.copy(), self.period / K)[0]
        return np.concatenate([poses[None, :, :2], traj[:, :, :2]])

    def unsafe(self, poses: FloatArray, cmd: Command) -> NDArray[np.bool_]:
        """Robots (n,) whose predicted body comes closer than contact + margin to another body or
        an obstacle during the next period. A robot already inside the margin (noise can put it
        there) may not approach at all, and in the inner half of the margin only retreat by more
        than the margin by the end of the period, so the noise cannot walk it in."""
        now_pair, now_obst = self._clearances(poses[None, :, :2])
        paths = self._paths(poses, cmd)
        pair, obst = self._clearances(paths)
        end_pair, end_obst = self._clearances(paths[-1:])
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
        out: NDArray[np.bool_] = bad_pair.any(axis=1) | bad_obst
        return out

    def present(self, measured: FloatArray, running: Command | None, age: float) -> FloatArray:
        """The poses ``age`` s after ``measured`` was taken (its age, plus the command latency: when
        the next command takes effect), moved on by the ``running`` command."""
        if running is None or age <= 0.0:
            return measured
        K = 4
        block = np.broadcast_to(running.actuators, (K,) + running.actuators.shape).copy()
        moved: FloatArray = self.model.integrate(measured, block, running.actuators.copy(), age / K)[0][-1]
        return moved

    def check(self, poses: FloatArray, cmd: Command) -> Command:
        """The command with the linear speed of robots about to touch scaled down (ω kept),
        re-quantized and re-checked, down to turning in place."""
        if not self.check_enabled:
            return cmd
        bad = self.unsafe(poses, cmd)
        if not bad.any():
            return cmd
        self.check_acted += 1
        factor = np.ones(len(poses))
        for f in SLOWDOWN:
            factor[bad] = f
            new = self.model.slowed(cmd, factor)
            now_bad = self.unsafe(poses, new)
            if not (now_bad & bad).any():
                return new
            bad = bad | now_bad
        return self.model.slowed(cmd, np.where(bad, 0.0, factor))


def project_halfplanes(w: FloatArray, rows: list[tuple[FloatArray, float]], cap: float) -> FloatArray:
    """``argmin ‖u − w‖`` subject to ``aₖᵀu ≥ bₖ`` (unit aₖ) in 2-D: w itself, the best feasible
    projection on one line, or on the corner of two (both multipliers ≥ 0); if nothing is feasible,
    the least-squares solution of the violated constraints as equalities. Speed capped at ``cap``
    when the constraints allow."""
    A = np.array([a for a, _ in rows])
    b = np.array([bk for _, bk in rows])
    tol = 1e-12

    def feasible(u: FloatArray) -> bool:
        return bool(np.all(A @ u >= b - 1e-10))

    if feasible(w):
        return w
    best, best_cost = None, np.inf
    # one active constraint: the projection on a violated one (the optimum of its relaxation, so
    # optimal outright when it satisfies the others)
    for v in np.flatnonzero(A @ w < b):
        u = w + (b[v] - A[v] @ w) * A[v]
        cost = float((u - w) @ (u - w))
        if cost < best_cost and feasible(u):
            best, best_cost = u, cost
    if best is None:
        for k in range(len(b)):
            for j in range(k + 1, len(b)):
                M = np.array([A[k], A[j]])
                det = float(np.linalg.det(M))
                if abs(det) < tol:
                    continue
                u = np.linalg.solve(M, np.array([b[k], b[j]]))
                # KKT: u − w = λₖ aₖ + λⱼ aⱼ with λ ≥ 0
                lam = np.linalg.solve(M.T, u - w)
                if np.any(lam < -1e-10) or not feasible(u):
                    continue
                cost = float((u - w) @ (u - w))
                if cost < best_cost:
                    best, best_cost = u, cost
    if best is None:        # the constraints cannot all hold (squeezed): violate them least
        viol = A @ w < b
        best = w + np.linalg.lstsq(A[viol], b[viol] - A[viol] @ w, rcond=None)[0]
    speed = float(np.hypot(best[0], best[1]))
    if speed > cap > 0.0:
        capped = best * (cap / speed)
        if feasible(capped):
            best = capped
    return np.asarray(best, dtype=np.float64)


def noise_margin(kind: str, position: float) -> float:
    """2√2 × the position-noise bound (a distance between two noisy centres), + 2 mm; for Gaussian
    noise the bound is taken as 3σ."""
    bound = 0.0 if kind == "none" else (3.0 * position if kind == "gaussian" else position)
    return float(2.0 * np.sqrt(2.0) * bound + 0.002)
