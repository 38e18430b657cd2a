"""Trap escape for the obstacle task: motion along the obstacle, in its null space, in a latched direction.

Section III-C's local minimum: when the lower tasks push a vehicle straight into an obstacle, the
projector ``I − r̂ r̂ᵀ`` removes all of the push and the vehicle stops on its safety area. The paper
counts on noise to leave that unstable point; in front of a flat or concave obstacle (a segment's
interior, a wall) the push always points the same way and noise never frees the vehicle. The escape
replaces such a vehicle's demand by motion along the obstacle — the tangent ``t̂ = rot90(r̂)``, the
obstacle task's own null space, at the demand's speed — so the priorities of NSB are kept (the
obstacle task still holds σ_o ≥ d, the lower tasks only lose the part that was blocked).

* It triggers when the demand ``w`` points into the obstacle and its sideways part is small,
  ``|t̂·w| < 0.3 (−r̂·w)``, and releases when the demand points clearly away from the obstacle
  (``r̂·w > 0.3 ‖w‖``) or strongly the other way along it (``s t̂·w < −0.6 (−r̂·w)``), or when the
  obstacle is no longer within d. Until then the vehicle follows the obstacle's boundary (as a
  bug algorithm does), so it also leaves concave pockets: along the ceiling, down the wall, around
  its end. The hysteresis keeps pairs from chattering.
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
    from ..obstacles import Obstacle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

TRIGGER = 0.3
RELEASE = 0.6
#: An escape ends when the demand points clearly away from the obstacle: r̂·w > LEAVE ‖w‖.
LEAVE = 0.3


@dataclass
class Escape:
    """The latched escapes of a team: robot → (source 0/1, index in the team or obstacle list, s)."""

    latched: dict[int, tuple[int, int, int]] = field(default_factory=dict)
    #: How many escapes were triggered (for reports).
    triggered: int = 0

    def apply(self, w: FloatArray, vehicle: IntArray, source: IntArray, index: IntArray,
              order: IntArray, normal: FloatArray, p: FloatArray, ids: IntArray,
              obstacles: tuple[Obstacle, ...], reach: float) -> FloatArray:
        """The demands ``w`` (n, 2) with trapped vehicles' replaced by their escape.

        The candidates (vehicle, source, index, order, normal r̂) are the obstacle task's, indices in
        the working robots' numbering; ``ids`` (n,) maps them to robot indices in the team;
        ``reach`` (m, 3 d) is how far ahead along the demand an obstacle still blocks the way.
        """
        out = w.copy()
        seen: set[int] = set()
        for k in range(len(vehicle)):
            i = int(vehicle[k])
            robot = int(ids[i])
            key = (int(source[k]), int(ids[index[k]]) if source[k] == 1 else int(index[k]))
            latch = self.latched.get(robot)
            if latch is not None and latch[:2] != key:
                continue                 # this vehicle escapes around another of its obstacles
            if latch is None and order[k] != 0:
                continue                 # a new escape starts from the closest obstacle only
            seen.add(robot)
            r = normal[k]
            t = np.array([-r[1], r[0]])
            wi = w[i]
            inward = -float(r @ wi)
            side = float(t @ wi)
            speed = float(np.hypot(wi[0], wi[1]))
            if latch is not None:
                s = latch[2]
                away = -inward > LEAVE * speed and (key[0] == 1 or not _blocked(obstacles[key[1]], p[i], wi,
                                                                                  reach))
                if away or (inward > 0.0 and s * side < -RELEASE * inward):
                    del self.latched[robot]
                    continue
            elif inward > 0.0 and abs(side) < TRIGGER * inward:
                s = 1 if key[0] == 1 else _shorter_side(obstacles[key[1]], p[i], t, side)
                self.latched[robot] = (*key, s)
                self.triggered += 1
            else:
                continue
            out[i] = s * speed * t
        for robot in [r for r in self.latched if r not in seen]:
            del self.latched[robot]      # its obstacle is no longer a candidate: the escape is over
        return out


def _blocked(obstacle: Obstacle, p: FloatArray, w: FloatArray, reach: float) -> bool:
    """Whether moving from ``p`` along ``w`` meets ``obstacle`` within ``reach`` (m): the way out of
    a concave pocket is not open yet even where the demand points away from the nearest wall."""
    speed = float(np.hypot(w[0], w[1]))
    if speed <= 1e-12:
        return False
    ahead = p + np.outer(np.linspace(0.05, 1.0, 12) * reach, w / speed)
    return bool((obstacle.distance(ahead).distance < reach / 3.0).any())


def _shorter_side(obstacle: Obstacle, p: FloatArray, t: FloatArray, side: float) -> int:
    """+1 or −1: the way along ``t`` around the obstacle's shorter extent from ``p`` (ties: the
    demand's own sideways part, then +1)."""
    proj = (obstacle.vertices - p) @ t
    plus, minus = float(proj.max()), float(-proj.min())
    if abs(plus - minus) > 1e-9:
        return 1 if plus < minus else -1
    return 1 if side >= 0.0 else -1
