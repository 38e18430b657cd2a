"""The mission's controller: the task stack of a Mission, its timed events, and one NSB step.

Shared by the simulator and the live runner, so both run the same per-step code.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..compose import CompositionResult, compose
from ..errors import MissionError
from ..mission.build import build_obstacles
from ..mission.schema import ConditionSpec, EventSpec, Mission, ShapeSpec, TaskSpec, with_changes
from ..obstacles import Circle, Obstacle, ObstacleField, Point
from ..robots import RobotModel
from ..schemes import Scheme, SchemeContext, build_scheme
from ..spec import FieldIssue
from ..tasks import Task, TaskContext
from .decentralized import DistributedObserver
from .guidance.geodesic import Guide, guided_offsets
from .safe.barrier import BodyBarrier
from .safe.check import SafetyLayer, noise_margin
from .safe.escape import Escape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


class MissionController:
    """The stack of a mission for the robots still working, updated by its events.

    Formation slots: ``slots[i]`` is the slot of robot i in the current shape (−1 once failed).
    A failure re-spreads the shape over the robots left (generated shapes are regenerated for
    the new count, explicit offsets lose the failed robot's row), keeping the robots' slot order.
    """

    def __init__(self, mission: Mission, model: RobotModel | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.mission = mission
        #: The generator of the network's message losses (a decentralized mission).
        self.rng = rng if rng is not None else np.random.default_rng(mission.seed)
        #: The distributed observer of a decentralized mission, made at its first step.
        self.observer: DistributedObserver | None = None
        self.n = mission.robots.count
        self.order = [t.name for t in mission.tasks]
        #: The current spec of each task, by name (events change gains and targets here).
        self.specs: dict[str, TaskSpec] = {t.name: t for t in mission.tasks}
        self.obstacles: list[Obstacle] = build_obstacles(mission)
        self._obstacle_field: ObstacleField | None = None
        self.failed: dict[int, FloatArray] = {}
        formation = self._offering(lambda spec: spec.formation() is not None)
        self.shape: ShapeSpec | None = formation.spec.formation() if formation else None
        #: How robots take slots: ``fixed``, or ``optimal`` (:meth:`assign_slots`).
        self.assign = formation.spec.assignment() if formation else "fixed"
        self.explicit: FloatArray | None = None
        if self.shape is not None:
            self.slot_offsets = self.shape.offsets_for(self.n)
            if self.shape.offsets is not None:
                self.explicit = self.slot_offsets.copy()
        self.slots = np.arange(self.n)
        self._events = sorted((e for e in mission.events if e.at is not None), key=lambda e: e.at or 0.0)
        self._next_event = 0
        #: Supervised events not fired yet, in file order, and the supervisor's view of the phase.
        self.pending = [e for e in mission.events if e.when is not None]
        self._phase_start = -1.0        # before the first step: the start is a phase like any other
        self._reached_since: float | None = None
        self._stack: list[Task] | None = None
        #: The stack before guidance moved its references, whose tasks that do not read them
        #: (``reads_references``) :meth:`stack` keeps; None when it must build every task.
        self._stale: list[Task] | None = None
        #: :meth:`slot_points` of the stack it was made for, while it stays the same (a fixed
        #: barycenter target): everything the slots depend on is in the stack or remakes it.
        self._fixed_slots: tuple[list[Task], FloatArray] | None = None
        self._slots = np.zeros((self.n, 2))     # the slots the references depart from
        #: The team's measured poses (n, 3) of the current step (None until the loop gives them).
        self.poses: FloatArray | None = None
        self._active: IntArray | None = None
        c = mission.controller
        self.composition, self.path, self.damping = c.composition, c.path, c.damping_object()
        T = mission.timing.control_period
        #: Another scheme than NSB (a baseline), or None for the NSB law.
        self.scheme: Scheme | None = build_scheme(c.scheme, c.params, SchemeContext(
            T, float(getattr(model, "max_speed", np.inf))))
        safe = c.law == "safe" and self.scheme is None     # the safe law's layers are NSB's
        #: The trap escapes of the safe law (their latches outlive a rebuilt stack).
        self.escape = Escape() if safe and c.safety.escape else None
        # The safe law's layers on the bodies of ``model``, each None when switched off, without
        # a model or an obstacle task, or under the paper's law: the top level of the stack and
        # the check of the commands below it.
        self.barrier: BodyBarrier | None = None
        self.command_check: SafetyLayer | None = None
        clearance = mission.clearance()
        if model is not None and clearance is not None and safe:
            avoid_robots = clearance.robots
            if c.safety.barrier:
                self.barrier = BodyBarrier(model.body_radius, self.margin, T, (), avoid_robots,
                                           float(getattr(model, "max_speed", np.inf)))
            if c.safety.command_check:
                self.command_check = SafetyLayer(tuple(self.obstacles), model, T, self.margin, avoid_robots)
        #: The geodesic references of the safe law's NSB (None when off, without a model, formation,
        #: a barycenter task or a clearance to keep); a decentralized team's robots each guide
        #: themselves with a copy (:class:`~.decentralized.DistributedObserver`).
        self.guide: Guide | None = None
        #: This step's references of the guided robots (robot -> point), which their formation
        #: offsets follow.
        self.references: dict[int, FloatArray] = {}
        #: How far the guided robots' references are from their slots, on average over the team
        #: (m): the barycenter target moves by it, so that no robot is dragged by another's detour.
        self.shift = np.zeros(2)
        #: Whether guidance leads the team whole now (:meth:`~.guidance.geodesic.Guide.update_lead`):
        #: :attr:`shift` moves the barycenter target along the way, the formation as it is.
        self.led = False
        places = self._offering(lambda spec: spec.places_barycenter) is not None
        if (model is not None and safe and c.guidance != "none"
                and clearance is not None and self.shape is not None and places):
            box = next((b for t in mission.tasks if (b := t.spec.box()) is not None), None)
            self.guide = Guide(tuple(self.obstacles), float(clearance.distance), box,
                               extent=_extent(mission), lead=c.guidance == "geodesic")

    @property
    def margin(self) -> float:
        """The distance the safe law keeps beyond contact, m: the mission's, or from its noise bound."""
        c, noise = self.mission.controller, self.mission.sensing.noise
        return c.safety.margin if c.safety.margin is not None else noise_margin(noise.kind, noise.position)

    def _offering(self, offers: Callable[[Any], bool]) -> TaskSpec | None:
        """The first task (in file order) whose current spec ``offers`` a role."""
        return next((t for t in self.specs.values() if offers(t.spec)), None)

    def _update(self, entry: TaskSpec | None, what: str, **changes: object) -> None:
        if entry is None:   # the schema checks that the task exists
            raise MissionError(f"no task {what} to change", field="events")
        try:    # validated again: the schema checked each event on the mission's own specs
            spec = with_changes(entry.spec, changes, self.n, entry.name)
        except FieldIssue as issue:
            raise MissionError(f"an event makes task {entry.name!r} invalid: {issue}",
                               field=".".join(map(str, ("tasks", entry.name, *issue.loc)))) from None
        self.specs[entry.name] = entry.model_copy(update={"spec": spec})

    # -- state ---------------------------------------------------------------------------------
    @property
    def active(self) -> IntArray:
        """Indices of the robots still working, ascending (read-only; remade after a failure,
        the only change: robots fail, they never come back)."""
        if self._active is None or len(self._active) != self.n - len(self.failed):
            act = np.setdiff1d(np.arange(self.n, dtype=np.intp), np.fromiter(self.failed, np.intp))
            act.setflags(write=False)
            self._active = act
        return self._active

    def formation_offsets(self) -> FloatArray | None:
        """Offsets of the active robots (in index order), or None without a formation task.

        While robots are guided, every robot's destination is its slot, or a guided robot's
        reference: the barycenter target moves by :attr:`shift`, their mean departure from the
        slots, and the offsets are the destinations' from that target, so the two tasks together
        lead each robot to its own (the barycenter's pull does not drag a guided robot along the
        team's straight way)."""
        if self.shape is None:
            return None
        act = self.active
        out = np.asarray(self.slot_offsets[self.slots[act]])
        if self.references:
            out, _ = guided_offsets(out, act, {i: ref - self._slots[i] for i, ref in self.references.items()})
        return out

    def _target(self, t: float) -> FloatArray | None:
        """The barycenter target the slots lie about at ``t`` (without guidance's shift), or None
        without a task that places the barycenter."""
        bary = self._offering(lambda spec: spec.places_barycenter)
        if bary is None:
            return None
        task = next(k for k in self.stack() if k.name == bary.name)
        out: FloatArray = np.asarray(task.desired(t).sigma_d, dtype=np.float64)[:2] - self.shift
        return out

    def assign_slots(self, t: float, points: FloatArray) -> None:
        """Give the working robots, at ``points`` (n, 2), the slots of least total straight
        distance (``linear_sum_assignment``, the Hungarian method), when the formation's slots are
        assigned ``optimal``; slots lie about the barycenter target, or about the team's own
        barycenter without one. Among assignments of least total length no two straight ways
        cross (swapping the ends of two that cross would shorten both)."""
        act = self.active
        if self.assign != "optimal" or self.shape is None or not len(act):
            return
        target = self._target(t)
        centre = target if target is not None else points[act].mean(axis=0)
        slots = centre + self.slot_offsets[:len(act)]
        cost = np.hypot(points[act, None, 0] - slots[None, :, 0], points[act, None, 1] - slots[None, :, 1])
        from scipy.optimize import linear_sum_assignment  # 0.7 s to import: only when slots are assigned

        rows, cols = linear_sum_assignment(cost)
        new = self.slots.copy()
        new[act[rows]] = cols
        if not np.array_equal(new, self.slots):
            self.slots = new
            self._stack = self._stale = None

    def slots_fixed(self) -> bool:
        """Whether :meth:`slot_points` stays the same while the stack does (the barycenter's
        target is fixed)."""
        bary = self._offering(lambda spec: spec.places_barycenter)
        if bary is None:
            return True
        task = next(k for k in self.stack() if k.name == bary.name)
        return bool(getattr(task, "target_is_constant", False))

    def slot_points(self, t: float) -> FloatArray:
        """Each robot's slot (n, 2) at time ``t``: the barycenter target plus its formation offset
        (nan for a failed robot, or without a formation or a barycenter target)."""
        fixed = self._fixed_slots
        if fixed is not None and fixed[0] is self._stack:
            return fixed[1].copy()
        out = np.full((self.n, 2), np.nan)
        target = self._target(t) if self.shape is not None else None
        if target is None:
            return out
        act = self.active
        out[act] = target + self.slot_offsets[self.slots[act]]
        # a guided run asks this every control period, a fixed target's the same until the stack
        # is remade (an event, a failure, new slots or references)
        if self._stack is not None and self.slots_fixed():
            self._fixed_slots = (self._stack, out.copy())
        return out

    def guide_step(self, t: float, points: FloatArray, errors: FloatArray, positions: FloatArray,
                   new_phase: bool) -> None:
        """The geodesic references of this step, from the controlled points ``points`` (n, 2),
        this phase's formation errors (steps, n) and measured positions (steps, n, 2) so far; the
        stack follows them."""
        guide = self.guide
        if guide is None or self.mission.controller.decentralized is not None:
            return
        if new_phase:
            guide.new_phase()
        before, was_led = set(self.references), self.led
        slots = self.slot_points(t)
        # the team led whole round the obstacles, where its formation has room (to a fixed
        # target): the barycenter target moves, nobody is guided alone; else each robot that needs it
        lead = guide.update_lead(not len(errors), points, slots) if self.slots_fixed() else None
        refs: dict[int, FloatArray] = {}
        if lead is None:
            known = slots[np.isfinite(slots).all(axis=1)]
            around = np.vstack([points, known])
            guide.update(errors, positions, slots, points, around)
            for i in guide.guided:
                ref = guide.reference(i, points[i], around) if i not in guide.yielding else None
                if ref is not None:
                    refs[i] = ref
            for i, y in guide.yielding.items():
                if np.isfinite(slots[i]).all():
                    refs[i] = np.asarray(y.point)
        if self.escape is not None:
            self.escape.exempt = frozenset(refs)
        self.led = lead is not None
        if refs or before or self.led or was_led:
            act = self.active
            if lead is not None:
                shift = lead
            else:
                shift = (guided_offsets(np.zeros((len(act), 2)), act,
                                        {i: ref - slots[i] for i, ref in refs.items()})[1]
                         if refs and len(act) else np.zeros(2))
            same = (refs.keys() == self.references.keys() and np.array_equal(shift, self.shift)
                    and self.led == was_led and np.array_equal(slots, self._slots, equal_nan=True)
                    and all(np.array_equal(ref, self.references[i]) for i, ref in refs.items()))
            self._slots, self.shift, self.references = slots, shift, refs
            if not same:        # the formation follows this step's references
                if self._stack is not None:
                    self._stale = self._stack
                self._stack = None

    # -- events --------------------------------------------------------------------------------
    def due_events(self, t: float) -> list[EventSpec]:
        """Timed events whose time has come (``at <= t``), in time order, each returned once."""
        out = []
        while self._next_event < len(self._events) and (self._events[self._next_event].at or 0.0) <= t + 1e-9:
            out.append(self._events[self._next_event])
            self._next_event += 1
        if out:
            self._new_phase(t)
        return out

    def supervise(self, t: float, points: FloatArray) -> EventSpec | None:
        """The first supervised event (in file order) whose conditions hold at time ``t`` on the
        controlled points ``points`` (n, 2), removed from the pending ones; None if none holds.
        Call it again after applying the event: a reaction to it (a ``robot_failed`` condition)
        fires in the same step, while ``reached`` waits for the new phase's targets."""
        if not self.pending:
            return None
        if self._reached_since is None and any(e.when is not None and e.when.reached for e in self.pending) \
                and self._phase_start < t and self.goals_reached(t, points):
            self._reached_since = t
        elif self._reached_since is not None and not self.goals_reached(t, points):
            self._reached_since = None
        for k, ev in enumerate(self.pending):
            if ev.when is not None and self._holds(ev.when, t, points):
                del self.pending[k]
                self._new_phase(t)
                return ev
        return None

    def _new_phase(self, t: float) -> None:
        self._phase_start, self._reached_since = t, None

    @property
    def phase_start(self) -> float:
        """When the current phase began, s (−1 before the first step)."""
        return self._phase_start

    def _holds(self, c: ConditionSpec, t: float, points: FloatArray) -> bool:
        if c.not_before is not None and t < c.not_before - 1e-9:
            return False
        if c.after is not None and t - self._phase_start < c.after - 1e-9:
            return False
        if c.reached and (self._reached_since is None or t - self._reached_since < c.hold - 1e-9):
            return False
        if c.robot_failed is not None and not (
                self.failed if c.robot_failed == "any" else c.robot_failed in self.failed):
            return False
        if c.obstacle_within is not None:
            act = self.active
            if not self.obstacles or not len(act):
                return False
            if float(self._field().distances(points[act]).min()) >= c.obstacle_within:
                return False
        return True

    def _field(self) -> ObstacleField:
        if self._obstacle_field is None:
            self._obstacle_field = ObstacleField(self.obstacles)
        return self._obstacle_field

    def goals_reached(self, t: float, points: FloatArray) -> bool:
        """Every goal (not set-based) task's error below the mission's tolerance at ``points``
        (n, 2): the largest robot error of a task that splits it over robots, else its norm."""
        act = self.active
        if not len(act):
            return False
        tol = self.mission.metrics.tolerance
        for task in self.stack():
            if task.set_based:
                continue
            err = np.asarray(task.sigma_tilde(points[act], t))
            per = task.robot_errors(err, (), len(act))
            worst = float(np.max(per)) if per is not None and len(per) else float(np.linalg.norm(err))
            if not worst < tol:
                return False
        return True

    def schedule(self, event: EventSpec) -> None:
        """Add a timed event (e.g. a failure found by the live runner); it is due from its ``at``
        on, after the events already due at that time."""
        at = event.at or 0.0
        k = self._next_event
        while k < len(self._events) and (self._events[k].at or 0.0) <= at + 1e-9:
            k += 1
        self._events.insert(k, event)

    def apply(self, event: EventSpec, positions: FloatArray | None = None) -> None:
        """Apply one event; ``positions`` (n, 2), the robots' latest measured positions, are
        needed for a failure (the failed robot stays an obstacle where it stopped)."""
        self._stack = self._stale = None
        if event.formation is not None:
            self._reform(event)
        elif event.barycenter is not None:
            b = event.barycenter
            self._update(self._offering(lambda spec: spec.places_barycenter), "placing the barycenter",
                         target=b.target, waypoints=b.waypoints, trajectory=b.trajectory)
        elif event.gain is not None:
            self._update(self.specs.get(event.gain.task), repr(event.gain.task), gain=event.gain.gain)
        elif event.priorities is not None:
            self.order = list(event.priorities)
        elif event.change is not None:
            self._update(self.specs.get(event.change.task), repr(event.change.task), **event.change.set)
        elif event.failure is not None:
            if positions is None:
                raise MissionError("a failure event needs the robots' positions",
                                   field="events.failure")
            self._fail(event.failure.robot, positions)

    def _reform(self, event: EventSpec) -> None:
        f = event.formation
        if f is None or self.shape is None:   # the schema checks that a formation task exists
            raise MissionError("a formation event needs a rigid_formation task", field="events")
        act = self.active
        if f.shape is not None:
            self.shape = f.shape
            if f.shape.offsets is not None:
                self.explicit = f.shape.offsets_for(self.n)
                self.slot_offsets = self.explicit[act] - self.explicit[act].mean(axis=0)
            else:
                self.explicit = None
                self.slot_offsets = f.shape.offsets_for(len(act))
            self.slots = np.full(self.n, -1)
            self.slots[act] = np.arange(len(act))
            return
        if f.permute == "reverse":       # among the working robots
            new = self.slots.copy()
            new[act] = self.slots[act][::-1]
        else:
            perm = np.asarray(f.permute)
            new = self.slots[perm]
            bad = [int(i) for i in act if new[i] < 0]
            if bad:
                raise MissionError(f"at t = {event.at or 0.0:g} s the permutation gives robot {bad[0]} the "
                                   "slot of a failed robot", field="events.formation.permute")
        self.slots = new

    def _fail(self, robot: int, positions: FloatArray) -> None:
        if robot in self.failed:
            return
        self.failed[robot] = np.array(positions[robot], dtype=np.float64)
        if self.shape is None:
            return
        act = self.active
        rank = np.argsort(np.argsort(self.slots[act]))   # keep the survivors' slot order
        if self.explicit is not None:
            kept = self.slot_offsets[np.sort(self.slots[act])]
            self.slot_offsets = kept - kept.mean(axis=0)
        elif len(act):
            self.slot_offsets = self.shape.offsets_for(len(act))
        self.slots = np.full(self.n, -1)
        self.slots[act] = rank

    # -- the stack -----------------------------------------------------------------------------
    def context(self) -> TaskContext:
        """What the tasks are built from besides their specs, for the robots still working."""
        act = self.active
        extra = tuple(Point(p) for p in self.failed.values())     # a failed robot stays an obstacle
        bary = self._offering(lambda spec: spec.places_barycenter)
        path = bary.spec.path() if bary is not None else None
        return TaskContext(len(act), act, tuple(self.obstacles) + extra, self.formation_offsets(),
                           self.mission.controller.compiled, self.escape,
                           path.heading() if path is not None else None,
                           self.shift.copy() if self.references or self.led else None)

    def observe_poses(self, poses: FloatArray) -> None:
        """This step's measured poses (n, 3) of the whole team, for the tasks that read them."""
        self.poses = poses

    def feed(self, stack: list[Task], active: IntArray | None = None) -> None:
        """Give the tasks of ``stack`` that read poses (those overriding ``Task.observe_poses``)
        this step's poses of the working robots (``active``, default :attr:`active`); a stack
        without one costs nothing."""
        readers = [task for task in stack if type(task).observe_poses is not Task.observe_poses]
        if readers and self.poses is not None:
            mine = self.poses[self.active if active is None else active]
            for task in readers:
                task.observe_poses(mine)

    def stack(self) -> list[Task]:
        """The task stack for the active robots, highest priority first (each task built by its
        registered kind from its current spec; the safe law's barrier on top)."""
        if self._stack is None:
            self._stack, self._stale = self.build_stack(self.context(), self._stale), None
        return self._stack

    def build_stack(self, ctx: TaskContext, stale: list[Task] | None = None) -> list[Task]:
        """A new stack on ``ctx`` (a robot of a decentralized mission builds its own, with its own
        trap escapes); the tasks of ``stale`` that do not read guidance's references kept, when
        only those changed since it was built."""
        kept = {} if stale is None else {task.name: task for task in stale if task is not self.barrier}
        stack = [kept[name] if name in kept and not self.specs[name].spec.reads_references
                 else self.specs[name].build(ctx) for name in self.order]
        if self.barrier is not None:
            # failed robots stay where they stopped: bodies of the robots' radius
            r = self.barrier.radius
            failed = tuple(Circle(p, r) for p in self.failed.values())
            self.barrier.obstacles = tuple(self.obstacles) + failed
            stack.insert(0, self.barrier)
        return stack

    def compose(self, t: float, points: FloatArray) -> tuple[FloatArray, CompositionResult | None]:
        """One NSB step: velocities (n, 2) for all robots (zero for the failed ones) from the
        controlled points (n, 2), and the composition of the active robots."""
        u = np.zeros((self.n, 2))
        act = self.active
        if len(act) == 0:
            return u, None
        self.feed(self.stack(), act)
        if self.scheme is not None:
            result = self.scheme.compose(self.stack(), points[act], t, self.damping)
        else:
            result = compose(self.stack(), points[act], t, self.composition, self.damping, self.path)
        if self.mission.controller.decentralized is None:
            u[act] = result.velocity
            return u, result
        # every robot its own velocity; the team's composition above is only the record of the
        # task errors on the measured poses
        if self.observer is None:
            self.observer = DistributedObserver(self.mission.controller.decentralized, self, points, self.rng)
        return self.observer.step(t, points), result


def _extent(mission: Mission) -> FloatArray:
    """The points a mission's robots and slots span: every phase's slots, the start poses or
    region (for the grid of its geodesic references)."""
    init = mission.robots.initial
    start = (np.asarray(init.random.region, dtype=np.float64) if init.random is not None
             else np.asarray([q[:2] for q in init.poses or []], dtype=np.float64).reshape(-1, 2))
    slots = [rows[np.isfinite(rows).all(axis=1)] for rows in phase_slots(mission)]
    return np.vstack([start.reshape(-1, 2), *slots])


def phase_slots(mission: Mission) -> list[FloatArray]:
    """The slots (n, 2) of every phase, robot by robot: the barycenter target plus the formation's
    offsets after the phase's events (nan rows for a robot without a slot)."""
    return _each_phase(mission, True)


def phase_offsets(mission: Mission) -> list[FloatArray]:
    """The formation offsets (n, 2) of every phase from the barycenter target, robot by robot, as
    :func:`phase_slots` takes them (nan rows for a robot without a slot)."""
    return _each_phase(mission, False)


def _each_phase(mission: Mission, placed: bool) -> list[FloatArray]:
    """Per phase (the timed events', then each supervised one's), the slots (``placed``) or
    their offsets from the barycenter target."""
    ctrl = MissionController(mission)
    times = sorted({0.0, *(e.at for e in mission.events if e.at is not None)})
    supervised = [e for e in mission.events if e.when is not None and e.failure is None]
    out: list[FloatArray] = []

    def slots(t: float) -> FloatArray:
        target = next((np.asarray(task.desired(t).sigma_d, dtype=np.float64)[:2] for task in ctrl.stack()
                       if task.name in ctrl.specs and ctrl.specs[task.name].spec.places_barycenter), None)
        offsets = ctrl.formation_offsets()
        rows = np.full((ctrl.n, 2), np.nan)
        if target is None:
            return rows
        act = ctrl.active
        rows[act] = (target if placed else 0.0) + (offsets if offsets is not None else 0.0)
        return rows

    end = mission.duration
    for k, t in enumerate(times):
        for ev in ctrl.due_events(t):
            if ev.failure is None:
                ctrl.apply(ev)
        t_end = times[k + 1] if k + 1 < len(times) else end
        out.append(slots(t_end))
    for ev in supervised:
        ctrl.apply(ev)
        out.append(slots(end))
    return out
