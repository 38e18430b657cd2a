"""Trap escape for the obstacle task: motion along the obstacle, in its null space, in a latched direction.

Section III-C's local minimum: when the lower tasks push a vehicle straight into an obstacle, the
projector ``I − r̂ r̂ᵀ`` removes all of the push and the vehicle stops on its safety area. The paper
counts on noise to leave that unstable point; in front of a flat or concave obstacle (a segment's
interior, a wall) the push always points the same way and noise never frees the vehicle. The escape
replaces such a vehicle's demand by motion along the obstacle — the tangent ``t̂ = rot90(r̂)``, the
obstacle task's own null space, at the demand's speed — so the priorities of NSB are kept (the
obstacle task still holds σ_o ≥ d, the lower tasks only lose the part that was blocked).

* It triggers when the demand ``w`` points into the obstacle and its sideways part is small,
  ``|t̂·w| < 0.3 (−r̂·w)``, or when sliding along the obstacle the way the demand goes closes on
  an obstacle within d (a concave corner: the inner corner of an L, a cup, a ∧), and then goes
  the other way. It releases when the demand points clearly away from the obstacle
  (``r̂·w > 0.3 ‖w‖``) and the way along it is open, or, for an escape not started in a corner,
  on a strong demand the other way along the obstacle (``s t̂·w < −0.6 (−r̂·w)``) that does not
  lead back into a corner (looking 3 d ahead); or when the obstacle is farther than 2 d. Until
  then the vehicle follows the obstacle's boundary, as a bug algorithm does, held at d from it
  (turned out inside d, back in beyond it, so it goes round convex ends instead of drifting off
  its tangent), so it leaves concave pockets: along the ceiling, down the wall, around its end.
  The hysteresis keeps pairs from chattering.
* The direction is latched as a sense of rotation ``s`` around the obstacle, not as a target, so it
  keeps working around rounded ends and corners: around an environment obstacle, the side whose
  extent along ``t̂`` is shorter (the nearer end of a segment, generically any shape's vertices);
  around another robot, always keeping it on the left, so two robots face to face turn around each
  other instead of waiting for each other.

The latch outlives the task object (the controller rebuilds its stack at every event), so it lives
in an :class:`Escape` the controller owns, keyed by robot index in the team.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from ...obstacles import Obstacle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

TRIGGER = 0.3
RELEASE = 0.6
#: An escape ends when the demand points clearly away from the obstacle: r̂·w > LEAVE ‖w‖.
LEAVE = 0.3
#: A latched escape lasts while its obstacle is within KEEP · d (or until released).
KEEP = 2.0
#: The escape holds its vehicle at d from the obstacle: it turns out (in) by HOLD (σ − d)/d rad-ish.
HOLD = 1.0
#: A slide counts as running into a corner when it closes on an obstacle by more than this, m.
CLOSING = 0.005
#: Where the look-aheads sample their way, as fractions of their reach: a slide (``_closing``) and
#: the way out of a pocket (``_blocked``).
CLOSING_AT = np.linspace(0.1, 1.0, 10)
BLOCKED_AT = np.linspace(0.05, 1.0, 12)


@dataclass
class Escape:
    """The latched escapes of a team: robot → (source 0/1, index in the team or obstacle list, s,
    corner 0/1); ``exempt``: robots whose demand follows a free way round the environment's
    obstacles already (guidance leads them, :mod:`~nsbcontrol.control.guidance.geodesic`): they
    escape no environment obstacle, as an escape latched along one could turn them back against
    that way, but still turn round other robots."""

    latched: dict[int, tuple[int, int, int, int]] = field(default_factory=dict)
    exempt: frozenset[int] = frozenset()

    def apply(self, w: FloatArray, vehicle: IntArray, source: IntArray, index: IntArray,
              order: IntArray, distance: FloatArray, normal: FloatArray, p: FloatArray, ids: IntArray,
              obstacles: tuple[Obstacle, ...], d: float) -> FloatArray:
        """The demands ``w`` (n, 2) with trapped vehicles' replaced by their escape.

        The candidates (vehicle, source, index, order, distance σ_o, normal r̂) are the obstacle
        task's, indices in the working robots' numbering; ``ids`` (n,) maps them to robot indices in
        the team; ``d`` is the task's safety distance.
        """
        out = w.copy()
        seen: set[int] = set()
        for robot in [r for r in self.exempt & self.latched.keys() if self.latched[r][0] == 0]:
            del self.latched[robot]
        for k in self._worth_a_look(w, vehicle, source, distance, normal, ids, d):
            i = int(vehicle[k])
            robot = int(ids[i])
            if source[k] == 0 and robot in self.exempt:
                continue
            key = (int(source[k]), int(ids[index[k]]) if source[k] == 1 else int(index[k]))
            latch = self.latched.get(robot)
            if latch is not None and latch[:2] != key:
                continue                 # this vehicle escapes around another of its obstacles
            if latch is None and order[k] != 0:
                continue                 # a new escape starts from the closest obstacle only
            seen.add(robot)
            self._vehicle(out, i, robot, key, float(distance[k]), normal[k], p, obstacles, d)
        for robot in [r for r in self.latched if r not in seen]:
            # beyond d of its obstacle the vehicle keeps following the boundary (around a convex end
            # the tangent leaves it) until released, or until it is far from it
            source_, idx = self.latched[robot][:2]
            i = _place(ids, robot)
            found = _separation(source_, idx, i, p, ids, obstacles)
            if found is None or found[0] > KEEP * d:
                del self.latched[robot]
                continue
            self._vehicle(out, i, robot, (source_, idx), found[0], found[1], p, obstacles, d)
        return out

    def _worth_a_look(self, w: FloatArray, vehicle: IntArray, source: IntArray, distance: FloatArray,
                      normal: FloatArray, ids: IntArray, d: float) -> IntArray:
        """The candidates :meth:`_vehicle` may act on, in order. A vehicle with no latch acts only
        on a closest obstacle within d that its demand points into, and on another robot only when
        the demand's sideways part is small; the rest would return untouched, so they are found
        here in one pass (with a slack, so that _vehicle's own test decides every case near its
        thresholds). Every candidate of a latched vehicle is looked at."""
        wk = w[vehicle]
        slack = 1e-9 * (1.0 + np.abs(wk).sum(axis=1))
        inward = -(normal * wk).sum(axis=1)
        side = np.abs(normal[:, 0] * wk[:, 1] - normal[:, 1] * wk[:, 0])
        maybe = (distance < d) & (inward > -slack) & ((source == 0) | (side < TRIGGER * inward + slack))
        latched = np.fromiter(self.latched, dtype=np.intp, count=len(self.latched))
        return np.flatnonzero(maybe | np.isin(ids[vehicle], latched))

    def _vehicle(self, out: FloatArray, i: int, robot: int, key: tuple[int, int], sigma: float,
                 r: FloatArray, p: FloatArray, obstacles: tuple[Obstacle, ...], d: float) -> None:
        """Trigger, follow or release the escape of vehicle ``i`` (robot ``robot``) from the
        obstacle ``key`` at distance ``sigma`` with outward normal ``r``; writes ``out[i]``."""
        t = np.array([-r[1], r[0]])
        wi = out[i]
        inward = -float(r @ wi)
        side = float(t @ wi)
        speed = float(np.hypot(wi[0], wi[1]))
        latch = self.latched.get(robot)
        if latch is not None:
            s, corner = latch[2], latch[3]
            away = -inward > LEAVE * speed and (key[0] == 1 or not _blocked(obstacles[key[1]], p[i], wi,
                                                                              3.0 * d))
            # a corner escape goes against the demand's sideways part by design: it ends only
            # where the way to the demand is open, as a bug algorithm leaves a boundary; nor
            # does any escape turn back into a corner it has left (looking 3 d ahead)
            back = (not corner and inward > 0.0 and s * side < -RELEASE * inward
                    and (key[0] == 1 or not _closing(obstacles, p[i], np.sign(side) * t, d, 3.0 * d)))
            if away or back:
                del self.latched[robot]
                return
        elif inward <= 0.0 or sigma >= d:
            return
        elif abs(side) < TRIGGER * inward:
            s = 1 if key[0] == 1 else _shorter_side(obstacles[key[1]], p[i], t, side)
            self.latched[robot] = (*key, s, 0)
        elif key[0] == 0 and _closing(obstacles, p[i], np.sign(side) * t, d):
            # sliding along the obstacle leads into a concave corner (of it or another
            # obstacle): leave along it the other way
            s = -1 if side > 0.0 else 1
            self.latched[robot] = (*key, s, 1)
        else:
            return
        # along the boundary at the demand's speed, held at d from it: drawn back beyond d (the
        # tangent leaves a convex end) and pushed out inside (a slide at full speed outruns the
        # task's λ_o push and would graze the obstacle, where the command check freezes it)
        direction = s * t + HOLD * (d - sigma) / d * r
        out[i] = speed * direction / float(np.hypot(direction[0], direction[1]))


def _place(ids: IntArray, robot: int) -> int:
    """The place of team robot ``robot`` among the working robots ``ids`` (ascending), −1 if it is
    not one of them."""
    k = int(np.searchsorted(ids, robot))
    return k if k < len(ids) and int(ids[k]) == robot else -1


def _separation(source: int, idx: int, vehicle: int, p: FloatArray, ids: IntArray,
                obstacles: tuple[Obstacle, ...]) -> tuple[float, FloatArray] | None:
    """Distance and outward normal from a latched obstacle (or robot ``idx`` of the team) to its
    ``vehicle`` (its place among the working robots ``ids``, −1 if none), or None when either is
    no longer working."""
    if vehicle < 0:
        return None
    q = p[vehicle]
    if source == 0:
        od = obstacles[idx].distance(q[None, :])
        return float(od.distance[0]), od.normal[0]
    other = _place(ids, idx)
    if other < 0:
        return None
    diff = q - p[other]
    s = float(np.hypot(diff[0], diff[1]))
    return (s, diff / s) if s > 1e-12 else None


def _closing(obstacles: tuple[Obstacle, ...], p: FloatArray, direction: FloatArray, d: float,
             reach: float | None = None) -> bool:
    """Whether moving from ``p`` along the unit ``direction`` for ``reach`` (default d) brings
    ``p`` closer to some obstacle than it is now (and than d): the slide runs into a concave corner."""
    ahead = p + np.outer(CLOSING_AT * (d if reach is None else reach), direction)
    for ob in obstacles:
        now = min(float(ob.distance(p[None, :]).distance[0]), d)
        if (ob.distance(ahead).distance < now - CLOSING).any():
            return True
    return False


def _blocked(obstacle: Obstacle, p: FloatArray, w: FloatArray, reach: float) -> bool:
    """Whether moving from ``p`` along ``w`` meets ``obstacle`` within ``reach`` (m): the way out of
    a concave pocket is not open yet even where the demand points away from the nearest wall."""
    speed = float(np.hypot(w[0], w[1]))
    if speed <= 1e-12:
        return False
    ahead = p + np.outer(BLOCKED_AT * reach, w / speed)
    return bool((obstacle.distance(ahead).distance < reach / 3.0).any())


def _shorter_side(obstacle: Obstacle, p: FloatArray, t: FloatArray, side: float) -> int:
    """+1 or −1: the way along ``t`` around the obstacle's shorter extent from ``p`` (ties: the
    demand's own sideways part, then +1)."""
    proj = (obstacle.vertices - p) @ t
    plus, minus = float(proj.max()), float(-proj.min())
    if abs(plus - minus) > 1e-9:
        return 1 if plus < minus else -1
    return 1 if side >= 0.0 else -1
