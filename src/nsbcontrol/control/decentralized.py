"""Decentralized NSB: each robot runs eq. (6) on its own estimate of the team, from a distributed observer.

The controller–observer of Antonelli, Arrichiello, Caccavale and Marino (IEEE TAC 2013): robot i
keeps an estimate ``X̂ⁱ`` (n, 2) of every robot's controlled point and, every control period T,

1. corrects it by consensus with the newest estimates its neighbours sent and by its own
   measurement: ``X̂ⁱ ← X̂ⁱ + T k_o [Σ_{j∈N_i} (X̂ʲ − X̂ⁱ) + e_i e_iᵀ (p_i − X̂ⁱ)]``;
2. forms its view: ``X̂ⁱ`` with its own row and the rows of the robots it senses (within
   ``sensing_radius``) replaced by their measured positions;
3. composes the mission's stack on its view (eq. 6) and applies its own row ``u_i``;
4. predicts: ``X̂ⁱ ← view + T ûⁱ``, where ``ûⁱ`` is the whole team's velocity as robot i computed
   it (its estimate of everyone's input), so a converged estimate moves with the team;
5. broadcasts ``X̂ⁱ``; each message reaches each neighbour ``delay`` later (at least one period)
   unless it is lost (probability ``loss``, drawn from the generator passed in).

With the paper's global tasks (barycenter, formation) every robot needs the whole team's state,
which is what the observer provides; obstacle avoidance uses the sensed positions, as a robot sees
its neighbours; an estimate of a robot it does not sense that falls within its sensing radius
contradicts the sensor, and the controller takes it at that radius instead, so no phantom robot
is avoided (the estimate itself is left to the observer, which may have to carry it across).
Neighbours in the communication graph are the robots within ``radius`` (on the
measured positions) or the explicit ``edges``. The discrete consensus is stable when
``T k_o (deg + 1) < 1``; the default gain takes half that bound for the largest possible degree.
Each robot keeps its own trap escapes (the safe law's latches), so no state is shared between
robots' controllers; the barrier's observation of the robots' motion is the same for all.

Guidance (:mod:`~nsbcontrol.control.guidance.geodesic`) runs in each robot on what it knows: the
map, its own measured point, its slot (the mission's target and offsets) and the formation error
its own composition gives it. A robot that guides itself composes a stack whose barycenter target
and offsets carry its own reference (as the centralized controller's do for all guided robots);
the others learn where it went from their measurements and messages, as of any motion.

Making way goes by message. A guided robot that stalls with another in its way (by its view)
asks that one to step aside: every message it sends carries the asks it stands by
(:class:`~nsbcontrol.control.guidance.geodesic.Yield`: where to, for whom, until when), so a lost
one is made good by the next, and one that no longer carries an ask lets its robot go. A robot
that gets an ask takes it unless it is guided itself and nearer its own slot than the asker is to
its (by its own view and the slots every robot knows from the mission), heads for the place aside
while the asker has not passed (by its view), the asker stands by it and the phase's step
``until`` has not come, and does not take the same ask again.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..compose import compose
from ..mission.schema import DecentralizedSpec
from ..tasks import Task
from .guidance.geodesic import Yield, guided_offsets
from .safe.escape import Escape

if TYPE_CHECKING:
    from .controller import MissionController

FloatArray = NDArray[np.float64]


class DistributedObserver:
    """The per-robot estimates and the network of a decentralized mission (module docstring).

    ``estimates`` (n, n, 2): row i is robot i's estimate of every controlled point, predicted to
    the next step.
    """

    def __init__(self, spec: DecentralizedSpec, ctrl: MissionController, start: FloatArray,
                 rng: np.random.Generator) -> None:
        self.spec, self.ctrl, self.rng = spec, ctrl, rng
        n = ctrl.n
        T = ctrl.mission.timing.control_period
        self.T = T
        self.gain = spec.observer_gain if spec.observer_gain is not None else 0.5 / (T * n)
        self.delay = max(1, round(spec.communication.delay / T))
        # a robot knows only itself at the start: it assumes everyone is where it is
        self.estimates = np.repeat(np.asarray(start, dtype=np.float64)[:, None, :], n, axis=1)
        # messages in flight: (arrival step, sender, receivers, estimate, the sender's asks and the
        # start of the phase they are of)
        self._flight: deque[tuple[int, int, NDArray[np.intp], FloatArray, dict[int, Yield], float]] = deque()
        self.inbox: list[dict[int, FloatArray]] = [{} for _ in range(n)]    # newest from each sender
        # making way: each robot's newest word from each sender (its ask of the robot, or None),
        # the asks it stands by, the one it has taken (with the asker) and those it is done with
        self._words: list[dict[int, Yield | None]] = [{} for _ in range(n)]
        self._asks: list[dict[int, Yield]] = [{} for _ in range(n)]
        self._taken: list[tuple[int, Yield] | None] = [None] * n
        self._done: list[set[Yield]] = [set() for _ in range(n)]
        self._step = 0
        self._escapes = [Escape() if ctrl.escape is not None else None for _ in range(n)]
        self._stacks: list[list[Task] | None] = [None] * n
        self._central: list[Task] | None = None
        self.messages = {"sent": 0, "lost": 0, "delivered": 0}
        self._view = self.estimates.copy()
        # each robot's own guide (sharing the grid and the ways, which the map alone decides), and
        # its formation errors and points of this phase so far
        guide = ctrl.guide
        self._guides = [replace(guide, guided={}) for _ in range(n)] if guide is not None else None
        self._formation = next((t.name for t in ctrl.mission.tasks if t.spec.formation() is not None), None)
        self._history: list[list[tuple[float, FloatArray]]] = [[] for _ in range(n)]
        self._phase = np.nan

    # -- the network ---------------------------------------------------------------------------------
    def neighbours(self, dist: FloatArray) -> list[NDArray[np.intp]]:
        """Each working robot's communication neighbours (indices), from the distances (n, n)
        between the measured points."""
        n = self.ctrl.n
        alive = np.ones(n, dtype=bool)
        alive[list(self.ctrl.failed)] = False
        c = self.spec.communication
        if c.edges is not None:
            adj = np.zeros((n, n), dtype=bool)
            for i, j in c.edges:
                adj[i, j] = adj[j, i] = True
        else:
            adj = dist <= (c.radius or 0.0)
        np.fill_diagonal(adj, False)
        adj &= alive[:, None] & alive[None, :]
        return [np.flatnonzero(adj[i]) for i in range(n)]

    def _deliver(self) -> None:
        while self._flight and self._flight[0][0] <= self._step:
            _, sender, receivers, est, asks, phase = self._flight.popleft()
            for r in receivers:
                self.inbox[int(r)][sender] = est
                # an ask of a phase gone by asks nothing (NaN before the first phase: none either)
                self._words[int(r)][sender] = asks.get(int(r)) if phase == self._phase else None
            self.messages["delivered"] += len(receivers)

    def _send(self, i: int, to: NDArray[np.intp], estimate: FloatArray) -> None:
        if not len(to):
            return
        kept = to[self.rng.random(len(to)) >= self.spec.communication.loss]
        self.messages["sent"] += len(to)
        self.messages["lost"] += len(to) - len(kept)
        if len(kept):
            asks = dict(self._asks[i])
            self._flight.append((self._step + self.delay, i, kept, estimate, asks, self._phase))

    # -- one control step ----------------------------------------------------------------------------
    def _stack(self, i: int) -> list[Task]:
        central = self.ctrl.stack()
        if central is not self._central:          # an event rebuilt the stack: rebuild every robot's
            self._central = central
            self._stacks = [None] * self.ctrl.n
        stack = self._stacks[i]
        if stack is None:
            escape = self._escapes[i]
            stack = central if escape is None else self.ctrl.build_stack(
                replace(self.ctrl.context(), escape=escape))
            self._stacks[i] = stack
        return stack

    def _phase_slots(self, t: float) -> FloatArray | None:
        """Every robot's slot (n, 2) at ``t``, for the robots' guides (None without guidance); a
        new phase starts their histories and guides afresh."""
        if self._guides is None:
            return None
        if self.ctrl.phase_start != self._phase:
            n = self.ctrl.n
            self._phase = self.ctrl.phase_start
            self._history = [[] for _ in range(n)]
            for g in self._guides:
                g.new_phase()
            self._words, self._asks = [{} for _ in range(n)], [{} for _ in range(n)]
            self._taken, self._done = [None] * n, [set() for _ in range(n)]
        return self.ctrl.slot_points(t)

    def _guided_stack(self, i: int, p: FloatArray, slots: FloatArray, view: FloatArray) -> list[Task] | None:
        """Robot i's stack while it guides itself (None when it does not): its reference in its
        offsets and the barycenter target, as :meth:`MissionController.formation_offsets` does."""
        if self._guides is None:
            return None
        ctrl, n = self.ctrl, self.ctrl.n
        guide, hist = self._guides[i], self._history[i]
        errors = np.full((len(hist), n), np.nan)
        positions = np.zeros((len(hist), n, 2))
        if hist:
            errors[:, i] = [e for e, _ in hist]
            positions[:, i] = [q for _, q in hist]
        own = np.full((n, 2), np.nan)
        own[i] = slots[i]
        at = view.copy()
        at[i] = p
        known = slots[np.isfinite(slots).all(axis=1)]
        around = np.vstack([at, known])
        guide.update(errors, positions, own, at, around, team=slots)
        # the robots robot i asks to make way (its guide's record of them), and the way it makes
        self._asks[i] = {k: y for k, y in guide.yielding.items() if k != i}
        aside = self._make_way(i, len(hist), slots, at, around)
        ref = aside if aside is not None else (guide.reference(i, p, around) if i in guide.guided else None)
        escape = self._escapes[i]
        if escape is not None:
            escape.exempt = frozenset() if ref is None else frozenset({i})
        if ref is None:
            return None
        offsets = ctrl.formation_offsets()
        if offsets is None:
            return None
        offsets, shift = guided_offsets(offsets, ctrl.active, {i: ref - slots[i]})
        return ctrl.build_stack(replace(ctrl.context(), formation_offsets=offsets, barycenter_shift=shift,
                                        escape=escape))

    def _make_way(self, i: int, step: int, slots: FloatArray, at: FloatArray,
                  around: FloatArray) -> FloatArray | None:
        """Where robot i (at ``at[i]``, its view of the team ``at``) makes way to at this step of
        the phase, or None: the ask it has taken while it holds (the module docstring), else the
        first new ask it takes from the words it has."""
        assert self._guides is not None        # the caller's branch
        guide, words, done = self._guides[i], self._words[i], self._done[i]
        taken = self._taken[i]
        if taken is not None:
            asker, y = taken
            slot = slots[asker]
            if (words.get(asker, y) != y or step >= y.until or not np.isfinite(slot).all()
                    or guide.passed(y, at[asker], (float(slot[0]), float(slot[1])), around)):
                done.add(y)
                self._taken[i] = taken = None
        if taken is None:
            for asker, ask in sorted(words.items()):
                slot = slots[asker]
                if ask is None or ask in done or not np.isfinite(slot).all():
                    continue
                mine = guide.guided.get(i)
                if mine is not None and guide.way_left(at[i], mine, around) < \
                        guide.way_left(at[asker], (float(slot[0]), float(slot[1])), around):
                    continue        # nearer its own slot: it goes first, as centralized robots do
                self._taken[i] = taken = (asker, ask)
                break
        if taken is None or not np.isfinite(slots[i]).all():
            return None
        return np.asarray(taken[1].point, dtype=np.float64)

    def step(self, t: float, points: FloatArray) -> FloatArray:
        """Every working robot's own velocity (n, 2) at time ``t`` from the measured controlled
        ``points`` (n, 2): each uses its own point, the points it senses and its estimate."""
        ctrl = self.ctrl
        n, T, k = ctrl.n, self.T, self.gain
        self._deliver()
        act = ctrl.active
        u = np.zeros((n, 2))
        dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
        nbrs = self.neighbours(dist)
        sensed = dist <= self.spec.sensing_radius
        c = ctrl.mission.controller
        R = self.spec.sensing_radius
        new = self.estimates.copy()
        views = self.estimates.copy()
        slots = self._phase_slots(t)
        for i in act:
            est = self.estimates[i]
            innovation = np.zeros((n, 2))
            for j in nbrs[i]:
                got = self.inbox[i].get(int(j))
                if got is not None:
                    innovation += got - est
            innovation[i] += points[i] - est[i]
            view = est + T * k * innovation
            view[sensed[i]] = points[sensed[i]]
            views[i] = view
            seen = _outside_sensing(view, points[i], ~sensed[i], R)     # for control only
            stack = self._guided_stack(int(i), points[i], slots, seen) if slots is not None else None
            if stack is None:
                stack = self._stack(int(i))
            ctrl.feed(stack, act)
            r = compose(stack, seen[act], t, c.composition, ctrl.damping, ctrl.path)
            if slots is not None and self._formation is not None:
                k_i = int(np.searchsorted(act, i))
                e = r.level(self._formation).sigma_tilde.reshape(-1, 2)[k_i]
                self._history[i].append((float(np.hypot(e[0], e[1])), points[i].copy()))
            u_hat = np.zeros((n, 2))
            u_hat[act] = r.velocity
            u[i] = u_hat[i]
            new[i] = view + T * u_hat
        for i in act:
            self._send(int(i), nbrs[i], views[i])
        self._view = views
        self.estimates = new
        self._step += 1
        return u

    def errors(self, truth: FloatArray) -> FloatArray:
        """Each working robot's largest error (n,) over the working robots' points, m, of its view
        at the last step (its estimate corrected by the messages and what it measures), against
        ``truth`` (n, 2); NaN for failed robots."""
        act = self.ctrl.active
        out = np.full(self.ctrl.n, np.nan)
        if len(act):
            d = self._view[act][:, act] - truth[act][None, :, :]
            out[act] = np.hypot(d[..., 0], d[..., 1]).max(axis=1)
        return out


def _outside_sensing(view: FloatArray, p: FloatArray, unsensed: NDArray[np.bool_],
                     radius: float) -> FloatArray:
    """``view`` with every robot that is not sensed but estimated within ``radius`` of ``p`` moved
    radially out to ``radius``: had it been that close, the robot would sense it (an estimate that
    contradicts the sensor is corrected by it, and no phantom robot enters the avoidance range)."""
    rel = view - p
    dist = np.hypot(rel[:, 0], rel[:, 1])
    inside = unsensed & (dist < radius)
    if not inside.any():
        return view
    out = view.copy()
    idx = np.flatnonzero(inside)
    # a robot estimated exactly at p has no direction: spread such robots round the circle by index
    ang = 2.0 * np.pi * idx / len(view)
    unit = np.where(dist[idx, None] > 1e-12, rel[idx] / np.maximum(dist[idx], 1e-12)[:, None],
                    np.c_[np.cos(ang), np.sin(ang)])
    out[idx] = p + radius * unit
    return out
