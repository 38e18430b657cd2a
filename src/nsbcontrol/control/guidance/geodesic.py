"""Geodesic references: the team led whole where its formation has room, a blocked robot alone otherwise.

The NSB stack is left as it is; only its references change. Where the formation has room round
the obstacles (R + d from them, R its radius), a team whose straight way lacks that room is *led*
from a phase's first step: the barycenter target moves along a way with that room, the formation
as it is (:meth:`Guide.update_lead`). Otherwise a robot is *guided* when its straight
way to its slot comes closer than d to an obstacle and either (at the first step of a phase) the
shortest free way is more than ``detour_ratio`` times longer, a detour on which a reactive law
parks, or (later) it *stalls*: over the last ``window`` control periods of the phase its formation
error stayed above ``error`` and fell by less than ``progress`` while it stayed within ``motion``
of where the window began (the local minimum of section III-C: an obstacle's null space cancels
the demand, or the escape slides along a wall that never ends). Until its straight way is clear
or the phase ends, its reference is a point ``look_ahead`` metres ahead along the shortest way to
its slot through free space (cells with clearance at least d + ``margin``); the formation and
barycenter tasks lead it there (:meth:`~nsbcontrol.control.controller.MissionController.formation_offsets`),
the obstacle task and the safe law keep it clear as before. A robot waiting for another, with a
free way ahead, is left alone; a guided robot that stalls again has a robot in its way, which
makes way (:class:`Yield`), and so do robots already at their slots in the clear straight way of
an unguided robot that stalls long (a ring closed tighter than 2d round a robot outside it). The
ways are shortest paths on the grid of :class:`~.free_space.FreeSpace`
(``scipy.sparse.csgraph.dijkstra`` from the slot), computed once per slot.

A run in which no robot is guided is the run without guidance, to the bit; the batched engine
relies on it (:func:`first_guided` finds, from a log, whether and where the guide would have
acted; from there the batch steps its kernels one control period at a time with the guide
between the calls, and runs ahead again whenever nobody is guided).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...obstacles import Obstacle, ObstacleField
from .free_space import FreeSpace, clearance

FloatArray = NDArray[np.float64]

#: What a metre of way through a place narrower than the free space costs, in metres of free way.
TIGHT = 1000.0


def _shortest(graph: Any, home: int) -> tuple[NDArray[np.int32], FloatArray]:
    """Each node's next node on its shortest way to node ``home`` of the grid's ``graph`` (−9999
    where none leads there) and that way's length (inf where none)."""
    from scipy.sparse.csgraph import dijkstra  # only when a way is planned (0.3 s to import)

    dist, pred = dijkstra(graph, directed=False, indices=np.array([home]), return_predecessors=True)
    return np.asarray(pred[0], dtype=np.int32), np.asarray(dist[0], dtype=np.float64)


def guided_offsets(offsets: FloatArray, active: NDArray[np.intp],
                   departures: dict[int, FloatArray]) -> tuple[FloatArray, FloatArray]:
    """The formation offsets (k, 2) of the working robots ``active`` and the barycenter target's
    shift (2,) that lead each robot to its slot, or a guided robot ``i`` to its slot moved by
    ``departures[i]`` (m): the target moves by the mean departure over the team, and every offset
    is its robot's destination less that target."""
    shift = sum(departures.values(), np.zeros(2)) / max(len(active), 1)
    out = offsets - shift
    for i, dep in departures.items():
        out[int(np.searchsorted(active, i))] += dep
    return out, shift


@dataclass(frozen=True)
class StallRule:
    """When a robot counts as stalled: over ``window`` control periods its formation error stayed
    above ``error`` (m) and fell by less than ``progress`` (m), and it stayed within ``motion`` (m)
    of where the window began (by default wherever it went: a robot that the escape slides to
    and fro along a wall has stalled too)."""

    window: int = 40
    error: float = 0.05
    progress: float = 0.01
    motion: float = np.inf


def stalled(errors: FloatArray, positions: FloatArray, rule: StallRule) -> NDArray[np.bool_]:
    """Per robot, whether the formation errors ``errors`` (steps, n) and the positions
    (steps, n, 2) of the steps so far of this phase (oldest first) show a stall at the last one:
    the window of :func:`stall_steps` ending there, inclusive (once a step, so on its rows alone)."""
    W = rule.window
    if len(errors) < W:
        return np.zeros(errors.shape[1], dtype=bool)
    win, q = errors[-W:], positions[-W:]
    with np.errstate(invalid="ignore"):
        out: NDArray[np.bool_] = (win.min(axis=0) > rule.error) & (win[0] - win[-1] < rule.progress)
    if np.isfinite(rule.motion):
        out &= np.hypot(q[:, :, 0] - q[:1, :, 0], q[:, :, 1] - q[:1, :, 1]).max(axis=0) < rule.motion
    return out


def stall_steps(errors: FloatArray, positions: FloatArray, phase: NDArray[np.int64],
                rule: StallRule) -> NDArray[np.bool_]:
    """(steps, n): at which control steps which robots stall, the window being the ``rule.window``
    steps before each step, all of that step's phase: the arithmetic of :func:`stalled` step by
    step, at once."""
    W = rule.window
    J, n = errors.shape
    out = np.zeros((J, n), dtype=bool)
    if W + 1 > J:
        return out
    win = np.lib.stride_tricks.sliding_window_view(errors, W, axis=0)       # (J-W+1, n, W)
    with np.errstate(invalid="ignore"):
        hit = (win.min(axis=2) > rule.error) & (win[..., 0] - win[..., -1] < rule.progress)
    if np.isfinite(rule.motion):
        q = np.lib.stride_tricks.sliding_window_view(positions, W, axis=0)  # (J-W+1, n, 2, W)
        moved = np.hypot(q[:, :, 0] - q[:, :, 0, :1], q[:, :, 1] - q[:, :, 1, :1]).max(axis=2)
        hit &= moved < rule.motion
    # step j looks at the window of steps j-W … j-1, which must lie in j's phase
    same = phase[:J - W] == phase[W:]
    out[W:] = hit[:J - W] & same[:, None]
    return out


def first_stall(errors: FloatArray, positions: FloatArray, phase: NDArray[np.int64],
                rule: StallRule) -> int | None:
    """The first control step at which a robot stalls (as :class:`Guide` finds it, step by step,
    from the formation errors (steps, n), the positions (steps, n, 2) and each step's phase), or
    None."""
    steps = np.flatnonzero(stall_steps(errors, positions, phase, rule).any(axis=1))
    return int(steps[0]) if len(steps) else None


def first_guided(guide: Guide, errors: FloatArray, positions: FloatArray,
                 points: Callable[[int], FloatArray], slots: FloatArray,
                 phase: NDArray[np.int64], since: int = 0) -> int | None:
    """The first control step from ``since`` on at which ``guide`` would guide a robot, from a
    run's formation errors (steps, n), measured positions (steps, n, 2), its controlled points at
    a step (``points(j)``, (n, 2)), each step's slots (steps, n, 2) and phases; None when it never
    would (from ``since`` on the run is then the run without guidance). While nobody is guided
    (nor makes way) the guide's decisions depend on these alone."""
    lo = max(0, since - guide.rule.window)     # a step's stall looks at the window before it
    hits = stall_steps(errors[lo:], positions[lo:], phase[lo:], guide.rule)
    lo2 = max(0, since - guide.pass_window)
    long = stall_steps(errors[lo2:], positions[lo2:], phase[lo2:], guide.passing_rule)
    firsts = np.flatnonzero(np.r_[True, phase[1:] != phase[:-1]]) if len(phase) else np.zeros(0, np.intp)
    for j in sorted(set((np.flatnonzero(hits[since - lo:].any(axis=1)) + since).tolist())
                    | set((np.flatnonzero(long[since - lo2:].any(axis=1)) + since).tolist())
                    | set(firsts[firsts >= since].tolist())):
        at = points(j)
        if j in firsts:
            if guide.starts_any(at, slots[j]):
                return j
        elif any(guide.takes(at[k], slots[j, k], at) for k in np.flatnonzero(hits[j - lo]).tolist()) \
                or guide.asks_way(long[j - lo2], at, slots[j], at):
            return j
    return None


@dataclass(frozen=True)
class Yield:
    """A robot making way for another: it holds ``point`` (m), off the way of robot ``to``, which
    it blocked at ``at`` (m), until that robot has passed, is let go, or the phase's step
    ``until``. ``passing``: the slot of the unguided robot it makes way for; None for a guided
    one, for which it holds only while that one is guided."""

    point: tuple[float, float]
    to: int
    at: tuple[float, float]
    until: int
    passing: tuple[float, float] | None = None


@dataclass
class Guide:
    """The geodesic references of a team in an environment, and which robots they guide now."""

    obstacles: tuple[Obstacle, ...]
    d: float
    box: tuple[tuple[float, float], tuple[float, float]] | None = None
    rule: StallRule = field(default_factory=StallRule)
    look_ahead: float = 0.25
    margin: float = 0.02
    #: A phase starts guided for a robot whose shortest free way is this many times its straight one.
    detour_ratio: float = 1.5
    #: Points (k, 2) the grid must cover besides the obstacles and the first step's robots and
    #: slots: every phase's slots and the start region.
    extent: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    #: How long a robot makes way for a guided one at most, control periods.
    yield_steps: int = 60
    #: How long an unguided robot stalls before robots at their slots make way for it, control
    #: periods: longer than a guided one's window, because most such stalls (two robots of a
    #: line going round the one between them) come loose by themselves.
    pass_window: int = 80
    #: Lead the team's barycenter round the obstacles with room for the whole formation, when
    #: its straight way lacks that room and such a way is at most :attr:`lead_ratio` times
    #: longer (:meth:`update_lead`); off: only the robots' own ways.
    lead: bool = True
    lead_ratio: float = 2.0
    #: The formation's centre (the barycenter target its slots lie about) the team is led to
    #: now; None when it is not.
    leading: tuple[float, float] | None = None
    #: Robots guided now (robot index in the team -> its slot when it stalled).
    guided: dict[int, tuple[float, float]] = field(default_factory=dict)
    #: Robots making way for another now (robot index in the team -> its yield).
    yielding: dict[int, Yield] = field(default_factory=dict)
    _space: FreeSpace | None = field(default=None, repr=False)
    _ways: dict[tuple[int, int], tuple[NDArray[np.int32], FloatArray]] = field(default_factory=dict,
                                                                               repr=False)
    _graph: Any = field(default=None, repr=False)
    #: (slot, cell) -> the reference of a robot in that cell guided to that slot (None: no way).
    _refs: dict[tuple[tuple[float, float], tuple[int, int]], FloatArray | None] = field(
        default_factory=dict, repr=False)
    #: (centre, radius) -> the grid of the formation's room, each cell's next cell on the way
    #: there and its length (:meth:`_room_way`).
    _rooms: dict[tuple[float, float, float], tuple[FreeSpace, NDArray[np.int32], FloatArray]] = field(
        default_factory=dict, repr=False)
    #: (centre, radius, cell) -> the barycenter's reference from that cell.
    _lead_refs: dict[tuple[float, float, float, tuple[int, int]], FloatArray | None] = field(
        default_factory=dict, repr=False)
    #: The obstacles' field, for the exact clearance of the team's straight way.
    _field: ObstacleField | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.obstacles:
            self._field = ObstacleField(list(self.obstacles))

    def adopt(self, other: Guide) -> None:
        """Use the grids and ways ``other`` has planned (a guide of the same environment: the
        same obstacles, clearance and extent), instead of planning them again."""
        self._space, self._ways, self._graph = other._space, other._ways, other._graph
        self._rooms = other._rooms

    def space(self, around: FloatArray) -> FreeSpace:
        """The grid of the environment (made once): around :attr:`extent` where it is given, so that
        the grid depends on the mission alone, else around the points ``around``."""
        if self._space is None:
            spans = self.extent if len(self.extent) else np.asarray(around, dtype=np.float64)
            pts = [spans] if self.box is None else [spans, np.asarray(self.box, dtype=np.float64)]
            # room for a way round the outermost obstacle (d + margin from it) and a robot
            # stepping aside from it; every cell more costs every way planned
            self._space = FreeSpace.covering(self.obstacles, pts, 2 * self.d + 0.1, self.d / 8, self.box)
        return self._space

    def update(self, errors: FloatArray, positions: FloatArray, slots: FloatArray, points: FloatArray,
               around: FloatArray, team: FloatArray | None = None) -> None:
        """Start guiding the robots that need it (``errors`` (steps, n) and ``positions``
        (steps, n, 2): this phase's formation errors and positions so far, none at its first
        step; ``slots`` (n, 2): their slots, nan without one; ``points`` (n, 2) where they are
        now): at a phase's first step those whose straight way is blocked by a long detour
        (:meth:`starts`), later those that stall with it blocked; and stop guiding those whose
        straight way is clear. A guided robot that stalls again has a robot in its way: that one
        makes way (:meth:`_make_way`); so does a robot at its slot in the clear straight way of one
        that stalls. ``team`` (n, 2): every robot's slot, where ``slots`` gives only the ones this
        guide may guide (a decentralized robot's own)."""
        for i in list(self.guided):
            if not self.blocked(points[i], np.asarray(self.guided[i]), around):
                del self.guided[i]
        stuck = stalled(errors, positions, self.rule)       # once a step: the guide and making way
        if not len(errors):
            found = [k for k in range(len(slots)) if self.starts(points[k], slots[k], around)]
        else:
            found = [k for k in np.flatnonzero(stuck).tolist() if self.takes(points[k], slots[k], around)]
        for k in found:
            if k not in self.guided:
                self.guided[k] = (float(slots[k, 0]), float(slots[k, 1]))
        long = stalled(errors, positions, self.passing_rule)
        self._make_way(len(errors), stuck, long, points, slots if team is None else team, around)

    @property
    def passing_rule(self) -> StallRule:
        """The stall after which robots at their slots make way for an unguided robot."""
        return replace(self.rule, window=self.pass_window)

    def _make_way(self, step: int, stuck: NDArray[np.bool_], long: NDArray[np.bool_], points: FloatArray,
                  slots: FloatArray, around: FloatArray) -> None:
        """Robot–robot deadlocks: a guided robot that stalls with a robot within 2d of its way
        ahead has it step aside, 2d + margin off the way into free space, until it has passed
        (its way to its slot is shorter than from where the other stood, by d), it is let go, or
        :attr:`yield_steps` have gone. Of two guided robots in each other's way, the one farther
        from its slot makes way. An unguided robot that stalls for :attr:`pass_window` steps
        (``long``; its straight way is clear of the obstacles) has the robots already at their
        slots (``slots`` (n, 2)) that stand within 2d of its way, between it and its slot, make
        way so: a ring of robots whose spacing is less than 2d is a wall to one outside it.
        ``step``: the phase's steps so far; ``stuck``: who stalls now."""
        for k, y in list(self.yielding.items()):
            slot = self.guided.get(y.to) if y.passing is None else y.passing
            if slot is None or step >= y.until or self.passed(y, points[y.to], slot, around):
                del self.yielding[k]
        if not step:
            return
        for g in [g for g in self.guided if stuck[g] and g not in self.yielding]:
            self._ask(g, self.guided[g], step, points, None, around)
        for g, slot in self._passers(long, points, slots):
            if g not in self.yielding:      # (asked by a robot before it, this step)
                self._ask(g, slot, step, points, slots, around)

    def _ask(self, g: int, slot: tuple[float, float], step: int, points: FloatArray, slots: FloatArray | None,
             around: FloatArray) -> None:
        """Have the robots of :meth:`_asks` make way for robot g from this ``step`` on."""
        for k, aside in self._asks(g, slot, points, slots, around):
            self.yielding[k] = Yield(aside, g, (float(points[k, 0]), float(points[k, 1])),
                                     step + self.yield_steps, None if slots is None else slot)

    def _passers(self, stuck: NDArray[np.bool_], points: FloatArray,
                 slots: FloatArray) -> list[tuple[int, tuple[float, float]]]:
        """The robots that stall unguided, with a slot, and make no way themselves, each with its
        slot."""
        return [(g, (float(slots[g, 0]), float(slots[g, 1]))) for g in np.flatnonzero(stuck).tolist()
                if g not in self.guided and g not in self.yielding
                and np.isfinite(slots[g]).all() and np.isfinite(points[g]).all()]

    def _asks(self, g: int, slot: tuple[float, float], points: FloatArray, slots: FloatArray | None,
              around: FloatArray) -> list[tuple[int, tuple[float, float]]]:
        """Who makes way for robot g on its way to ``slot`` (:meth:`_make_way`), and the point
        each steps aside to: for a guided robot (``slots`` None) any robot within 2d of its way
        ahead, for an unguided one the robots at their ``slots`` strictly between it and its slot;
        none already making way."""
        ahead = self._ahead(slot, points[g], around)
        if len(ahead) < 2:
            return []
        out: list[tuple[int, tuple[float, float]]] = []
        for k in range(len(points)):
            if k == g or k in self.yielding or not np.isfinite(points[k]).all():
                continue
            gap = np.hypot(ahead[:, 0] - points[k, 0], ahead[:, 1] - points[k, 1])
            j = int(np.argmin(gap))
            if gap[j] >= 2 * self.d:
                continue
            if slots is None:
                if k in self.guided and self.way_left(points[k], self.guided[k], around) < \
                        self.way_left(points[g], self.guided[g], around):
                    continue    # k is nearer its slot: it goes first, g makes way when k stalls
            elif k in self.guided or not 0 < j < len(ahead) - 1 or not np.isfinite(slots[k]).all() \
                    or np.hypot(*(points[k] - slots[k])) > self.rule.error:
                continue        # not settled in g's way: it moves on (or g waits for it)
            aside = self._aside(ahead, j, points[k], around)
            if aside is not None:
                out.append((k, aside))
        return out

    def asks_way(self, long: NDArray[np.bool_], points: FloatArray, slots: FloatArray,
                 around: FloatArray) -> bool:
        """Whether a robot that stalls unguided for :attr:`pass_window` steps (``long``), with
        nobody guided nor making way, has robots make way for it (:meth:`_make_way`): the guide
        acts although it takes nobody."""
        return any(self._asks(g, slot, points, slots, around)
                   for g, slot in self._passers(long, points, slots))

    def way_left(self, p: FloatArray, slot: tuple[float, float], around: FloatArray) -> float:
        """The length of the shortest free way from ``p`` to ``slot``, m (inf where none leads)."""
        space = self.space(around)
        _, dist = self._way(space, space.cell(slot))
        here = self._here(space, p)
        return float(np.inf) if here is None else float(dist[here[0] * space.clearance.shape[1] + here[1]])

    def passed(self, y: Yield, p: FloatArray, slot: tuple[float, float], around: FloatArray) -> bool:
        """Whether the robot ``y`` makes way for, at ``p`` on its way to ``slot``, has passed where
        the yielding one stood (its way there shorter by d)."""
        space = self.space(around)
        _, dist = self._way(space, space.cell(slot))
        nx = space.clearance.shape[1]
        here, there = self._here(space, p), self._here(space, np.asarray(y.at))
        if here is None or there is None:
            return True
        return bool(dist[here[0] * nx + here[1]] < dist[there[0] * nx + there[1]] - self.d)

    def _ahead(self, slot: tuple[float, float], p: FloatArray, around: FloatArray) -> FloatArray:
        """The points (m, 2) of the way from ``p`` to ``slot``, over look_ahead + 4d."""
        space = self.space(around)
        parent, _ = self._way(space, space.cell(slot))
        here = self._here(space, p)
        if here is None:
            return np.zeros((0, 2))
        return self._walk(space, parent, here, slot, self.look_ahead + 4 * self.d)

    def _aside(self, ahead: FloatArray, j: int, p: FloatArray,
               around: FloatArray) -> tuple[float, float] | None:
        """A free point at least 2d off the way ``ahead``, 2d + margin (or up to 1.6 times that)
        across it from its point j, on the side of ``p`` first, or else from a point farther along
        it (in a gap: out of it, then aside), reached from ``p`` in a straight line that meets no
        obstacle; None when there is none."""
        space = self.space(around)
        for at in range(j, len(ahead)):
            t = ahead[min(at + 1, len(ahead) - 1)] - ahead[max(at - 1, 0)]
            t = t / max(float(np.hypot(t[0], t[1])), 1e-12)
            normal = np.array([-t[1], t[0]])
            first = 1.0 if float(normal @ (p - ahead[at])) >= 0.0 else -1.0
            for side in (first, -first):
                for reach in (1.0, 1.3, 1.6):          # farther where the way bends towards it
                    q = ahead[at] + side * normal * reach * (2 * self.d + self.margin)
                    off = np.hypot(ahead[:, 0] - q[0], ahead[:, 1] - q[1]).min()
                    if space.clearance_at(q) >= self.d + self.margin and off >= 2 * self.d \
                            and not self._crosses(space, p, q):
                        return (float(q[0]), float(q[1]))
        return None

    @staticmethod
    def _crosses(space: FreeSpace, p: FloatArray, q: FloatArray) -> bool:
        """Whether the straight way from ``p`` to ``q`` meets an obstacle (comes within a cell of
        one: a thin wall lies within half a cell of a sample of a way that crosses it)."""
        return space.line_clearance(p, q) <= space.h

    def starts(self, p: FloatArray, slot: FloatArray, around: FloatArray) -> bool:
        """Whether a robot at ``p`` is guided to ``slot`` from the start of a phase: its straight
        way is blocked and the shortest free way is more than :attr:`detour_ratio` times longer
        (a long detour, where a reactive law parks; round a small obstacle it finds its way)."""
        return self.takes(p, slot, around) and self.detour(p, slot, around) > self.detour_ratio

    def starts_any(self, points: FloatArray, slots: FloatArray) -> bool:
        """Whether a phase whose first step has the team at ``points`` (n, 2), with ``slots``
        (n, 2), starts guided: the team led whole (:meth:`update_lead`) or a robot guided
        (:meth:`starts`; the points are the grid's extent)."""
        return self._lead_way(points, slots) is not None or \
            any(self.starts(points[k], slots[k], points) for k in range(points.shape[0]))

    def takes(self, p: FloatArray, slot: FloatArray, around: FloatArray) -> bool:
        """Whether a stalled robot at ``p`` is guided to ``slot``: it has one, and its straight way
        there is blocked (nor is it there already)."""
        return bool(np.isfinite(slot).all()) and self.blocked(p, slot, around)

    def blocked(self, p: FloatArray, slot: FloatArray, around: FloatArray) -> bool:
        """Whether the straight way from ``p`` to ``slot`` comes closer than d to an obstacle."""
        return self.space(around).line_clearance(p, slot) < self.d

    def detour(self, p: FloatArray, slot: FloatArray, around: FloatArray) -> float:
        """How many times longer than the straight way from ``p`` to ``slot`` the shortest free way
        is (inf when none leads there, 1 at the slot; a way that must first leave a place
        narrower than the free space counts that part :data:`TIGHT` times)."""
        space = self.space(around)
        _, dist = self._way(space, space.cell(slot))
        here = self._here(space, p)
        if here is None:
            return float(np.inf)
        nx = space.clearance.shape[1]
        straight = float(np.hypot(*(np.asarray(slot) - p)))
        way = float(dist[here[0] * nx + here[1]]) + float(np.hypot(*(np.asarray(space.point(here)) - p)))
        return way / straight if straight > space.h else 1.0

    @staticmethod
    def _here(space: FreeSpace, p: FloatArray) -> tuple[int, int] | None:
        """The cell the way from ``p`` starts at: its own, or the nearest one clear of the
        obstacles by more than a cell (so that no way steps across a thin wall)."""
        here = space.cell(p)
        if space.clearance[here] > space.h:
            return here
        return space.nearest_free(p, np.nextafter(space.h, np.inf))

    def new_phase(self) -> None:
        """A new phase has new slots: nobody is guided until they stall again."""
        self.guided.clear()
        self.yielding.clear()
        self.leading = None

    # -- the formation led whole ------------------------------------------------------------------
    @staticmethod
    def room(slots: FloatArray) -> tuple[FloatArray, float] | None:
        """The formation's centre (2,) (the barycenter target its ``slots`` (n, 2) lie about,
        their mean) and its radius (the distance of the slot farthest from it), m; nan rows left
        out; None with fewer than two slots."""
        known = slots[np.isfinite(slots).all(axis=1)]
        if len(known) < 2:
            return None
        centre = known.mean(axis=0)
        return centre, float(np.hypot(known[:, 0] - centre[0], known[:, 1] - centre[1]).max())

    @staticmethod
    def _centre(points: FloatArray, slots: FloatArray) -> FloatArray | None:
        """The barycenter (2,) of the robots at ``points`` (n, 2) that have a slot, None without one."""
        pts = points[np.isfinite(slots).all(axis=1) & np.isfinite(points).all(axis=1)]
        return pts.mean(axis=0) if len(pts) else None

    def _clear(self, points: FloatArray) -> FloatArray:
        return clearance(self.obstacles, points, self.box, self._field)

    def _lead_way(self, points: FloatArray, slots: FloatArray) -> tuple[float, float] | None:
        """The centre of ``slots`` (n, 2) when the team at ``points`` (n, 2) is led there along a
        way with room for its formation (:meth:`_room_way`), or None: when the team's straight
        way from its barycenter to the centre keeps R + d from every obstacle (R: the formation's
        radius; it passes whole as it is), or either end has less than R + d + margin, or no way
        with that room leads there, or the way is more than :attr:`lead_ratio` times longer."""
        room, centre = self.room(slots), self._centre(points, slots)
        if not self.lead or room is None or centre is None:
            return None
        target, R = room
        need = R + self.d + self.margin
        straight = float(np.hypot(*(target - centre)))
        if straight <= self.d or self._clear(np.vstack([target, centre])).min() < need:
            return None
        if self._has_room(centre, target, R):
            return None
        key = (float(target[0]), float(target[1]))
        space, _, dist = self._room_way(key, R)
        here = space.cell(centre)
        way = float(dist[here[0] * space.clearance.shape[1] + here[1]])
        return key if way <= self.lead_ratio * straight else None

    def _has_room(self, centre: FloatArray, target: FloatArray, R: float) -> bool:
        """Whether the straight way from ``centre`` to ``target`` keeps R + d from every obstacle
        (sampled d/4 apart): a formation of radius R passes whole along it."""
        k = int(np.ceil(float(np.hypot(*(target - centre))) / (self.d / 4))) + 1
        line = centre + np.linspace(0.0, 1.0, k)[:, None] * (target - centre)
        return bool(self._clear(line).min() >= R + self.d)

    def _room_way(self, target: tuple[float, float],
                  R: float) -> tuple[FreeSpace, NDArray[np.int32], FloatArray]:
        """A grid (d/4) over the mission's extent and the obstacles with room for a formation of
        radius ``R`` round them, each cell's next cell on its shortest way to ``target`` through
        the cells of clearance at least R + d + margin (−9999 where none leads there) and that
        way's length, m (made once per centre and radius)."""
        key = (target[0], target[1], R)
        found = self._rooms.get(key)
        if found is not None:
            return found
        need = R + self.d + self.margin
        h = self.d / 4
        spans = [self.extent, np.asarray([target])] if len(self.extent) else [np.asarray([target])]
        if self.box is not None:
            spans.append(np.asarray(self.box, dtype=np.float64))
        space = FreeSpace.covering(self.obstacles, spans, need + 2 * h + 0.1, h, self.box)
        nx = space.clearance.shape[1]
        home = space.cell(target)
        passable = space.clearance.ravel() >= need
        passable[home[0] * nx + home[1]] = True
        self._rooms[key] = (space, *_shortest(self._grid_graph(space, passable), home[0] * nx + home[1]))
        return self._rooms[key]

    def update_lead(self, first: bool, points: FloatArray, slots: FloatArray) -> FloatArray | None:
        """How far the barycenter target moves at this step while the team at ``points`` (n, 2)
        is led whole to the centre of its ``slots`` (n, 2): from the phase's ``first`` step, when
        :meth:`_lead_way` finds a way, until the team's straight way keeps R + d (meanwhile no
        robot is guided alone); None when it is not led. The reference is the point
        ``look_ahead`` along the way from the team's barycenter (the centre when nearer)."""
        if first:
            self.leading = self._lead_way(points, slots)
        if self.leading is None:
            return None
        self.guided.clear()             # led whole: nobody is guided alone, nor makes way
        self.yielding.clear()
        room, centre = self.room(slots), self._centre(points, slots)
        if room is None or centre is None or (float(room[0][0]), float(room[0][1])) != self.leading:
            self.leading = None         # the slots moved (or the team is gone): led no more
            return None
        target, R = room
        if not first and self._has_room(centre, target, R):
            self.leading = None
            return None
        space, parent, _ = self._room_way(self.leading, R)
        # a formation still forming, or pressed by a robot, drifts out of the room: its way
        # starts at the nearest cell with room
        here: tuple[int, int] | None = space.cell(centre)
        if space.clearance[here] < R + self.d + self.margin:
            here = space.nearest_free(centre, R + self.d + self.margin)
        if here is None:
            self.leading = None
            return None
        key = (self.leading[0], self.leading[1], R, here)
        if key not in self._lead_refs:
            self._lead_refs[key] = self._ahead_of(space, parent, here, self.leading)
        ref = self._lead_refs[key]
        if ref is None:             # the team is off the way (pushed out of the room): not led
            self.leading = None
            return None
        out: FloatArray = ref - target
        return out

    def reference(self, i: int, p: FloatArray, around: FloatArray) -> FloatArray | None:
        """Robot i's reference at ``p`` (2,): ``look_ahead`` along its way to its slot (the slot
        when nearer), or None when it is not guided or no free way leads there."""
        slot = self.guided.get(i)
        if slot is None:
            return None
        space = self.space(around)
        parent, _ = self._way(space, space.cell(slot))
        here = self._here(space, p)
        if here is None:
            return None
        # a robot stays in a cell for a few control periods: its reference is the cell's
        key = (slot, here)
        if key not in self._refs:
            self._refs[key] = self._ahead_of(space, parent, here, slot)
        ref = self._refs[key]
        return None if ref is None else ref.copy()

    def _ahead_of(self, space: FreeSpace, parent: NDArray[np.int32], here: tuple[int, int],
                  slot: tuple[float, float]) -> FloatArray | None:
        """The reference of a robot in cell ``here`` on the way (``parent``) to ``slot``."""
        ahead = self._walk(space, parent, here, slot, self.look_ahead)
        if not len(ahead):
            return None                  # no free way from here
        end = space.point(space.cell(slot))
        if all(abs(a - b) <= 1e-8 + 1e-5 * abs(b) for a, b in zip(ahead[-1], end, strict=True)):  # allclose
            return np.asarray(slot, dtype=np.float64)
        return np.asarray(ahead[-1])

    @staticmethod
    def _walk(space: FreeSpace, parent: NDArray[np.int32], here: tuple[int, int], slot: tuple[float, float],
              length: float) -> FloatArray:
        """The cells' points (m, 2) along the way from cell ``here`` towards ``slot``, over
        ``length`` m (to the slot's cell when nearer; the step that reaches ``length`` included);
        none when no way leads there."""
        nx = space.clearance.shape[1]
        k = here[0] * nx + here[1]
        end = space.cell(slot)
        goal = end[0] * nx + end[1]
        if parent[k] < 0 and k != goal:
            return np.zeros((0, 2))
        # a step is a cell's side or its diagonal: this many reach ``length`` (two spare, for
        # rounding), which the running sum below then cuts where it does
        most = int(length / space.h) + 2
        cells = [k]
        while k != goal and len(cells) <= most:
            k = int(parent[k])
            if k < 0:
                break
            cells.append(k)
        idx = np.asarray(cells)
        pts = np.column_stack([space.lo[0] + space.h * (idx % nx), space.lo[1] + space.h * (idx // nx)])
        walked = np.cumsum(np.hypot(pts[1:, 0] - pts[:-1, 0], pts[1:, 1] - pts[:-1, 1]))
        past = np.flatnonzero(walked >= length)
        out: FloatArray = pts[:int(past[0]) + 2] if len(past) else pts
        return out

    def _way(self, space: FreeSpace, slot: tuple[int, int]) -> tuple[NDArray[np.int32], FloatArray]:
        """Each cell's next cell on its shortest way to ``slot`` (−9999 where none leads there)
        and the length of that way, m (inf where none).

        The way runs through the free space (clearance at least d + margin); it may start in a
        narrower place (a robot pressed into a pocket between obstacles, or within d of a wall),
        through which a metre costs :data:`TIGHT` metres, so the way leaves it by its shortest way
        out and never goes through it when the free space goes round. Cells within a cell's side
        of an obstacle are left out, so a way never steps across a thin wall (a step between two
        cells on either side of a segment passes within a cell of it)."""
        found = self._ways.get(slot)
        if found is not None:
            return found
        nx = space.clearance.shape[1]

        home = slot[0] * nx + slot[1]
        passable = space.clearance.ravel() > space.h
        if passable[home]:              # the graph of every slot in the open: made once
            if self._graph is None:
                self._graph = self._grid_graph(space, passable)
            graph = self._graph
        else:                           # the slot itself, even near a wall
            passable[home] = True
            graph = self._grid_graph(space, passable)
        self._ways[slot] = _shortest(graph, home)
        return self._ways[slot]

    def _grid_graph(self, space: FreeSpace, passable: NDArray[np.bool_]) -> Any:
        """The grid's graph (a CSR matrix) on its ``passable`` cells, each cell joined to its eight
        neighbours by the step's length, :data:`TIGHT` times that where either cell is narrower
        than the free space."""
        ny, nx = space.clearance.shape
        clear = space.clearance.ravel()
        cost = np.where(clear >= self.d + self.margin, 1.0, TIGHT)
        idx = np.arange(ny * nx).reshape(ny, nx)
        rows, cols, wts = [], [], []
        for da, db in ((0, 1), (1, 0), (1, 1), (1, -1)):     # each neighbour pair once
            c0, c1 = max(0, -db), nx - max(0, db)
            a = idx[:ny - da, c0:c1].ravel()
            b = idx[da:, c0 + db:c1 + db].ravel()
            keep = passable[a] & passable[b]
            a, b = a[keep], b[keep]
            rows.append(a)
            cols.append(b)
            wts.append(np.hypot(da, db) * space.h * np.maximum(cost[a], cost[b]))
        from scipy.sparse import coo_matrix

        return coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(ny * nx, ny * nx)).tocsr()
