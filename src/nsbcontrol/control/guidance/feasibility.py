"""Whether a mission can be done: a way with clearance d from every start to every slot, or why not.

The slots of a phase are the barycenter target plus the formation's offsets, phase by phase as
the mission's timed events (and then its supervised ones, in file order) change them. The check
is geometric: on a grid of the environment (:class:`~.free_space.FreeSpace`), every start must
reach free space (clearance ≥ d) and every slot must lie in it, all in one connected part. Where a
slot cannot be reached the report names it, says why, and where the narrowest way is. A formation
wider than a gap can still pass it (narrowed, in a column), so the way of a single robot is the
test: a gap is passable when it leaves d on both sides of a robot's centre. Clearances are
measured at the centres of a grid of d/16 (by default), so a gap within d/16 of 2d may be judged
too narrow, never too wide.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ...mission.build import build_obstacles
from ...mission.schema import Mission
from ...obstacles import ObstacleField
from ..controller import phase_slots
from .free_space import FreeSpace

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Unreachable:
    """A ``slot`` of robot ``robot`` in phase ``phase`` (0-based), or its ``start``, at ``point``,
    that cannot be reached (or left) with clearance d, and why."""

    robot: int
    phase: int
    what: str
    point: tuple[float, float]
    why: str


@dataclass
class Feasibility:
    """The answer: ``feasible``, the clearance ``d`` checked (m), the narrowest clearance on the
    widest ways to the slots (m) and where it is, the grid's resolution (m), the slots that
    cannot be reached."""

    feasible: bool
    d: float | None
    narrowest: float | None = None
    narrowest_at: tuple[float, float] | None = None
    resolution: float | None = None
    unreachable: list[Unreachable] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return {"feasible": self.feasible, "message": self.message(), "d": self.d,
                "narrowest": self.narrowest,
                "narrowest_at": None if self.narrowest_at is None else list(self.narrowest_at),
                "resolution": self.resolution,
                "unreachable": [{"robot": u.robot, "phase": u.phase, "what": u.what, "point": list(u.point),
                                 "why": u.why} for u in self.unreachable]}

    def message(self) -> str:
        """One line for a person (robots numbered from 1, as in every figure)."""
        if self.d is None:
            return "feasibility: nothing to check (no task keeps a clearance)"
        if self.feasible:
            where = "" if self.narrowest_at is None or not np.isfinite(self.narrowest or np.inf) else (
                f"; the narrowest way keeps {self.narrowest:.3f} m at "
                f"({self.narrowest_at[0]:.2f}, {self.narrowest_at[1]:.2f})")
            return f"feasible with clearance d = {self.d:g} m{where}"
        u = self.unreachable[0]
        more = f" (and {len(self.unreachable) - 1} more)" if len(self.unreachable) > 1 else ""
        which = f"slot in phase {u.phase}" if u.what == "slot" else "start"
        return (f"infeasible with clearance d = {self.d:g} m: robot {u.robot + 1}'s {which} at "
                f"({u.point[0]:.2f}, {u.point[1]:.2f}) {u.why}{more}")


def check(mission: Mission, starts: FloatArray, resolution: float | None = None) -> Feasibility:
    """Whether robots starting at ``starts`` (n, 2 or 3) can reach every slot of ``mission``
    with its clearance d (the safety distance of its first task that keeps one)."""
    clear = mission.clearance()
    if clear is None:
        return Feasibility(True, None)
    d = float(clear.distance)
    obstacles = build_obstacles(mission)
    box = next((b for t in mission.tasks if (b := t.spec.box()) is not None), None)
    phases = phase_slots(mission)
    starts = np.asarray(starts, dtype=np.float64)[:, :2]
    slots = np.concatenate(phases) if phases else np.zeros((0, 2))
    known = slots[np.isfinite(slots).all(axis=1)]
    h = resolution if resolution is not None else d / 16
    space = FreeSpace.covering(obstacles, [starts, known], 2 * d + 0.3, h, box)
    # robots start where they are, perhaps within d of an obstacle: the avoidance task moves them
    # out to the nearest free place first
    entry = [space.nearest_free(p, d) for p in starts]
    if not known.size:
        return Feasibility(True, d, resolution=space.h)
    # the root: where the first robot enters free space; every slot and start must join it
    starts_ok = [c for c in entry if c is not None]
    root = starts_ok[0] if starts_ok else space.cell(known[0])
    unreachable: list[Unreachable] = []
    field_ = ObstacleField(obstacles)
    for k, rows in enumerate(phases):
        for i, s in enumerate(rows):
            if not np.isfinite(s).all():
                continue
            c = space.clearance_at(s)
            if c < d:
                dist = field_.distances(s[None, :])[0] if obstacles else np.zeros(0)
                if len(dist) and dist.min() < d:
                    j = int(np.argmin(dist))
                    why = (f"lies inside obstacle {j + 1} ({obstacles[j]!r})" if dist[j] < 0 else
                           f"lies {dist[j]:.3f} m from obstacle {j + 1} ({obstacles[j]!r}), inside its "
                           "clearance")
                else:
                    why = f"lies {c:.3f} m from the arena's wall, inside the clearance"
                unreachable.append(Unreachable(i, k, "slot", (float(s[0]), float(s[1])), why))
    if unreachable:
        return Feasibility(False, d, resolution=space.h, unreachable=unreachable)
    cells = [space.cell(s) for rows in phases for s in rows if np.isfinite(s).all()]
    if len(starts_ok) == len(entry):        # the usual answer, without the spanning tree
        found = space.narrowest_way(root, starts_ok + cells, d)
        if found is not None:
            return Feasibility(True, d, found.clearance, found.at, space.h)
    owners = [(k, i) for k, rows in enumerate(phases) for i, s in enumerate(rows) if np.isfinite(s).all()]
    ways = space.widest_ways(root, starts_ok + cells)
    narrowest = min(ways, key=lambda w: w.clearance)
    for i, cell in enumerate(entry):
        if cell is None:
            unreachable.append(Unreachable(i, 0, "start", (float(starts[i, 0]), float(starts[i, 1])),
                                           "has no free place to reach"))
    for w, (k, i), s in zip(ways[len(starts_ok):], owners, (s for rows in phases for s in rows
                                                          if np.isfinite(s).all()), strict=True):
        if w.clearance < d:
            unreachable.append(Unreachable(i, k, "slot", (float(s[0]), float(s[1])),
                                           f"is cut off: the widest way there keeps only "
                                           f"{max(w.clearance, 0):.3f} m at ({w.at[0]:.2f}, {w.at[1]:.2f})"))
    for i, w in enumerate(ways[:len(starts_ok)]):
        if w.clearance < d:
            unreachable.append(Unreachable(i, 0, "start", (float(starts[i, 0]), float(starts[i, 1])),
                                           f"cannot leave its start: the widest way keeps only "
                                           f"{max(w.clearance, 0):.3f} m at ({w.at[0]:.2f}, {w.at[1]:.2f})"))
    return Feasibility(not unreachable, d, narrowest.clearance, narrowest.at, space.h, unreachable)


def feasibility_record(mission: Mission, starts: FloatArray) -> dict[str, object]:
    """What a run's summary records of :func:`check` when the mission asks for it
    (``metrics.check_feasibility``, on for a mission with a layout), else nothing."""
    if not mission.metrics.check_feasibility:
        return {}
    return check(mission, starts).to_dict()
