"""Controller schemes beside NSB — weighted, competitive, CBF-QP and ORCA — driving the same task stack.

The paper argues for NSB against the competitive and cooperative behavioural schemes; readers also
compare it with control-barrier-function safety filters (the Robotarium's barrier certificates) and
reciprocal velocity obstacles (ORCA). Each scheme here turns the mission's task stack into point
velocities (n, 2) for the same robot models, sensing, timing and metrics as NSB; a mission picks
one with ``controller: {scheme: …, params: {…}}`` (the registry :data:`~nsbcontrol.registry.SCHEMES`,
plug-ins by the ``nsbcontrol.schemes`` entry point).

Every scheme reads the stack the same way: its *goal* tasks (the tasks that are not set-based: the
barycenter, the formation, a plug-in's) and its obstacle-avoidance task, whose obstacles, safety
distance ``d`` and ``avoid_robots`` say what must be avoided.

* ``nsb`` — the project's law (the controller's other keys: ``law``, ``safety``, ``composition``).
* ``weighted`` — the cooperative scheme (motor schemas): ``u = Σ_k w_k v_k``, each task's own
  eq.-5 velocity weighted, no projection.
* ``competitive`` — one behaviour at a time (subsumption): each robot takes the velocity of the
  highest-priority task that is active for it (the obstacle task while the robot has an obstacle
  within ``d``; a goal task while its velocity for the robot exceeds ``threshold``).
* ``cbf_qp`` — a nominal velocity from the goal tasks (eq. 6 over them), filtered by the
  Robotarium's single-integrator barrier certificate: ``min ‖u − û‖²`` subject to
  ``−∇h·u ≤ γ h³`` for ``h_ij = ‖p_i − p_j‖² − d²`` (robot pairs) and ``h_io = σ_o|σ_o| − d²``
  (a robot and an obstacle at signed distance σ_o), solved by :func:`qpsolvers.solve_qp`.
* ``orca`` — the same nominal velocity as ORCA's preferred velocity, through the RVO2 library
  (``pyrvo``, the ``orca`` extra): agents of radius d/2 (so pairs keep d), obstacles grown by d/2.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, cast

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, Field

from . import _kernels
from .compose import CompositionResult, LevelReport, Row, compose, nsb_velocity
from .errors import MissionError, NSBError
from .linalg import Damping
from .obstacles import Obstacle, ObstacleField
from .registry import SCHEMES, register_scheme
from .spec import NonNegative, Positive, Strict, validate_spec
from .tasks import ObstacleAvoidance, Task

FloatArray = NDArray[np.float64]
#: What a scheme gives as the tasks' contributions: the arrays, or a function computing them.
Parts = list[FloatArray] | Callable[[], list[FloatArray]]

__all__ = ["CbfQp", "Competitive", "Orca", "Scheme", "SchemeContext", "Weighted"]


@dataclass(frozen=True)
class SchemeContext:
    """What a scheme is built with besides its parameters: the control period T (s) and the
    robots' top speed (m/s)."""

    period: float
    max_speed: float = np.inf


class Scheme(ABC):
    """A controller scheme: the task stack and the positions (n, 2) of the working robots in, point
    velocities (n, 2) and a report of every task out (:meth:`compose`)."""

    kind: ClassVar[str]
    Spec: ClassVar[type[Strict]]

    @classmethod
    @abstractmethod
    def from_spec(cls, spec: Any, ctx: SchemeContext) -> Scheme:
        """The scheme with the parameters ``spec`` (an instance of :attr:`Spec`)."""

    @abstractmethod
    def velocities(self, stack: list[Task], p: FloatArray, t: float,
                   damping: Damping | None) -> tuple[FloatArray, Parts]:
        """Point velocities (n, 2) and each task's contribution to them (n, 2), stack order — or
        a function giving those, when they cost more than the velocities (read by reports only)."""

    def compose(self, stack: Sequence[Task], p: FloatArray, t: float,
                damping: Damping | None = None) -> CompositionResult:
        """The velocities and a report of the tasks (their own velocities, errors and active
        obstacles) in the form the log and the summary read for NSB."""
        tasks = list(stack)
        u, parts = self.velocities(tasks, p, t, damping)
        every = functools.cache(parts) if callable(parts) else (lambda: parts)
        rows = [_row(task, p, t, damping, _part(every, k)) for k, task in enumerate(tasks)]
        active = tuple(a for r in rows for a in r.active)
        return CompositionResult(u, tuple(LevelReport(r) for r in rows), active, self.kind, "scheme", t,
                                 damping)


def _part(every: Callable[[], list[FloatArray]], k: int) -> Callable[[], FloatArray]:
    return lambda: every()[k].reshape(-1)


def _row(task: Task, p: FloatArray, t: float, damping: Damping | None,
         contribution: Callable[[], FloatArray]) -> Row:
    """A task's report row: its error and active obstacles; its own velocity, contribution and
    rank computed when read."""
    avoid = _avoider(task)
    if avoid is not None:
        c = avoid.candidates(p)      # every obstacle within d
        return Row(task, lambda: task.velocity(p, t, damping), contribution,
                   avoid.d - c.distance, lambda: task.rank(p), avoid.report_active(c))
    return Row(task, lambda: task.velocity(p, t, damping), contribution,
               np.asarray(task.sigma_tilde(p, t)), lambda: task.rank(p), ())


def _avoider(task: Task) -> ObstacleAvoidance | None:
    """``task`` if it keeps a clearance (:meth:`~nsbcontrol.tasks.Task.clearance`): the level a
    baseline replaces by its own avoidance, through the obstacle task's candidates."""
    return cast(ObstacleAvoidance, task) if task.clearance() is not None else None


def _first_avoider(stack: list[Task]) -> ObstacleAvoidance | None:
    return next((a for task in stack if (a := _avoider(task)) is not None), None)


def _split(stack: list[Task]) -> tuple[list[Task], ObstacleAvoidance | None]:
    """The goal tasks (not set-based), in stack order, and the first task that keeps a clearance."""
    return [task for task in stack if not task.set_based], _first_avoider(stack)


def _nominal(goals: list[Task], p: FloatArray, t: float, damping: Damping | None,
             limit: float) -> FloatArray:
    """Eq. (6) over the goal tasks, each robot's velocity limited to ``limit`` (direction kept)."""
    if not goals:
        return np.zeros_like(p)
    u = nsb_velocity(goals, p, t, damping=damping)
    speed = np.hypot(u[:, 0], u[:, 1])
    over = speed > limit
    u[over] *= (limit / speed[over])[:, None]
    return u


def _own(task: Task, p: FloatArray, t: float, damping: Damping | None) -> FloatArray:
    return np.asarray(task.velocity(p, t, damping)).reshape(-1, 2)


# -- nsb: the project's law -----------------------------------------------------------------------
class NsbSpec(Strict):
    """No parameters here: NSB's options are the controller's own keys (law, safety, composition, …)."""


def _nsb(spec: NsbSpec, ctx: SchemeContext) -> None:
    """The null-space-based law: the mission controller composes it itself, with its safety layers."""
    return None


SCHEMES.add("nsb", NsbSpec, _nsb, _nsb,
            "The null-space-based law (the paper's eq. 6, with the safe law's layers by default).")


# -- weighted (cooperative) -----------------------------------------------------------------------
class WeightedSpec(Strict):
    """The cooperative scheme: the tasks' velocities summed with weights."""

    weights: dict[str, NonNegative] = Field(
        default_factory=dict, description="Weight of each task by name; 1 for a task not listed.")


@register_scheme
class Weighted(Scheme):
    """Motor schemas: ``u = Σ_k w_k v_k`` with ``v_k`` task k's own eq.-5 velocity; no priorities."""

    kind = "weighted"
    Spec = WeightedSpec

    def __init__(self, weights: dict[str, float] | None = None) -> None:
        self.weights = dict(weights or {})

    @classmethod
    def from_spec(cls, spec: WeightedSpec, ctx: SchemeContext) -> Weighted:
        return cls(spec.weights)

    def velocities(self, stack: list[Task], p: FloatArray, t: float,
                   damping: Damping | None) -> tuple[FloatArray, Parts]:
        unknown = sorted(set(self.weights) - {task.name for task in stack})
        if unknown:
            raise MissionError(f"weights for {unknown}, which are not tasks of the stack "
                               f"({[task.name for task in stack]})", field="controller.params.weights")
        parts = [self.weights.get(task.name, 1.0) * _own(task, p, t, damping) for task in stack]
        return np.sum(parts, axis=0) if parts else np.zeros_like(p), parts


# -- competitive (subsumption) --------------------------------------------------------------------
class CompetitiveSpec(Strict):
    """The competitive scheme: one behaviour at a time."""

    threshold: NonNegative = Field(
        1e-3, description="A goal task is active for a robot while its velocity there exceeds this, m/s.")


@register_scheme
class Competitive(Scheme):
    """Subsumption: robot i takes ``v_k[i]`` of the highest-priority task k active for it — the
    obstacle task while i has an obstacle (or robot) within d, a goal task while ‖v_k[i]‖ exceeds
    ``threshold``; a robot with no active task stays still."""

    kind = "competitive"
    Spec = CompetitiveSpec

    def __init__(self, threshold: float = 1e-3) -> None:
        self.threshold = float(threshold)

    @classmethod
    def from_spec(cls, spec: CompetitiveSpec, ctx: SchemeContext) -> Competitive:
        return cls(spec.threshold)

    def velocities(self, stack: list[Task], p: FloatArray, t: float,
                   damping: Damping | None) -> tuple[FloatArray, Parts]:
        n = len(p)
        free = np.ones(n, dtype=bool)        # robots whose behaviour is not chosen yet
        u = np.zeros((n, 2))
        parts = []
        for task in stack:
            v = _own(task, p, t, damping)
            avoid = _avoider(task)
            if avoid is not None:
                active = np.zeros(n, dtype=bool)
                active[avoid.candidates(p).vehicle] = True
            elif task.set_based:
                active = np.hypot(v[:, 0], v[:, 1]) > 0.0
            else:
                active = np.hypot(v[:, 0], v[:, 1]) > self.threshold
            take = free & active
            part = np.where(take[:, None], v, 0.0)
            u += part
            parts.append(part)
            free &= ~take
        return u, parts


# -- CBF-QP (the Robotarium's barrier certificate) -------------------------------------------------
class CbfQpSpec(Strict):
    """A control-barrier-function QP filter of the goal tasks' velocity (Robotarium formulation)."""

    barrier_gain: Positive = Field(100.0, description="γ of −∇h·u ≤ γ h³ (the Robotarium's default).")
    safety_distance: Positive | None = Field(
        None, description="D of h = ‖p_i − p_j‖² − D², m; unset: the obstacle task's d.")
    reach: Positive = Field(1.0, description="Only pairs and obstacles closer than this are constrained, m.")
    solver: str = Field("daqp", description="A qpsolvers back-end (installed: daqp).")


@register_scheme
class CbfQp(Scheme):
    """``min ‖u − û‖²`` s.t. ``−2 (p_i − p_j)ᵀ (u_i − u_j) ≤ γ h_ij³`` for every pair within
    ``reach`` and ``−2 |σ_o| r̂ᵀ u_i ≤ γ h_io³`` for every obstacle within ``reach``, where û is
    eq. (6) over the goal tasks limited to the robots' top speed. An infeasible or failed QP stops
    every robot (the conservative answer)."""

    kind = "cbf_qp"
    Spec = CbfQpSpec

    def __init__(self, barrier_gain: float = 100.0, safety_distance: float | None = None,
                 reach: float = 1.0, solver: str = "daqp", max_speed: float = np.inf) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise MissionError(f"QP solver {solver!r} is not installed; installed: "
                               f"{', '.join(qpsolvers.available_solvers)}", field="controller.params.solver")
        self.gamma, self.D, self.reach = float(barrier_gain), safety_distance, float(reach)
        self.solver, self.max_speed = solver, float(max_speed)
        self._field: tuple[tuple[Obstacle, ...], ObstacleField] | None = None

    @classmethod
    def from_spec(cls, spec: CbfQpSpec, ctx: SchemeContext) -> CbfQp:
        return cls(spec.barrier_gain, spec.safety_distance, spec.reach, spec.solver, ctx.max_speed)

    def constraints(self, p: FloatArray, avoid: ObstacleAvoidance | None) -> tuple[FloatArray, FloatArray]:
        """``G u ≤ h`` (rows over the stacked u (2n,)): the barrier conditions within reach."""
        n = len(p)
        if avoid is None:
            return np.zeros((0, 2 * n)), np.zeros(0)
        D = self.D if self.D is not None else avoid.d
        blocks: list[tuple[FloatArray, FloatArray]] = []
        if avoid.avoid_robots and n > 1:
            pairs = _kernels.close_pairs(p, self.reach)
            e = p[pairs[:, 0]] - p[pairs[:, 1]]
            close = np.hypot(e[:, 0], e[:, 1]) < self.reach      # strictly closer than reach
            i, j, e = pairs[close, 0], pairs[close, 1], e[close]
            G = np.zeros((len(i), 2 * n))
            k = np.arange(len(i))
            for c in range(2):
                G[k, 2 * i + c] = -2.0 * e[:, c]
                G[k, 2 * j + c] = 2.0 * e[:, c]
            blocks.append((G, self.gamma * ((e * e).sum(axis=1) - D * D) ** 3))
        if avoid.obstacles:
            if self._field is None or self._field[0] is not avoid.obstacles:
                self._field = (avoid.obstacles, ObstacleField(avoid.obstacles))
            dist, nrm = self._field[1].distances_normals(p)
            i, ob = np.nonzero(dist < self.reach)
            s = dist[i, ob]
            G = np.zeros((len(i), 2 * n))
            k = np.arange(len(i))
            for c in range(2):
                G[k, 2 * i + c] = -2.0 * np.abs(s) * nrm[i, ob, c]
            blocks.append((G, self.gamma * (s * np.abs(s) - D * D) ** 3))
        if not blocks:
            return np.zeros((0, 2 * n)), np.zeros(0)
        return np.vstack([g for g, _ in blocks]), np.concatenate([h for _, h in blocks])

    def velocities(self, stack: list[Task], p: FloatArray, t: float,
                   damping: Damping | None) -> tuple[FloatArray, Parts]:
        import qpsolvers

        goals, avoid = _split(stack)
        nominal = _nominal(goals, p, t, damping, self.max_speed)
        G, h = self.constraints(p, avoid)
        u = nominal
        if len(h) and np.any(G @ nominal.reshape(-1) > h):
            n2 = 2 * len(p)
            x = qpsolvers.solve_qp(2.0 * np.eye(n2), -2.0 * nominal.reshape(-1), G, h, solver=self.solver)
            if x is None or not np.all(np.isfinite(x)):
                x = np.zeros(n2)
            u = np.asarray(x, dtype=np.float64).reshape(-1, 2)
        return u, lambda: _goal_parts(stack, goals, p, t, damping, nominal, u)


def _goal_parts(stack: list[Task], goals: list[Task], p: FloatArray, t: float, damping: Damping | None,
                nominal: FloatArray, u: FloatArray) -> list[FloatArray]:
    """Contributions of a filtered scheme: the goal tasks' eq.-6 contributions to the nominal
    velocity (scaled as the speed limit scaled it), and the filter's change on the obstacle task.
    It composes the goal tasks once more, level by level: a report's price, not a step's."""
    parts = {id(task): np.zeros_like(p) for task in stack}
    if goals:
        raw = compose(goals, p, t, damping=damping)
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = np.where(np.hypot(*raw.velocity.T) > 0,
                             np.hypot(*nominal.T) / np.hypot(*raw.velocity.T), 1.0)
        for task, lv in zip(goals, raw.levels, strict=True):
            parts[id(task)] = lv.contribution * scale[:, None]
    avoid = _first_avoider(stack)
    if avoid is not None:
        parts[id(avoid)] = u - nominal
    return [parts[id(task)] for task in stack]


# -- ORCA (RVO2) -----------------------------------------------------------------------------------
class OrcaSpec(Strict):
    """Optimal reciprocal collision avoidance (RVO2, through pyrvo) of the goal tasks' velocity."""

    radius: Positive | None = Field(None, description="Agent radius, m; unset: d/2, so that pairs keep d.")
    obstacle_margin: NonNegative | None = Field(
        None, description="Obstacles are grown by this before ORCA sees them, m; unset: d/2, so that "
                          "with the agent radius the robots keep d from them.")
    time_horizon: Positive = Field(2.0, description="τ of the velocity obstacles of other agents, s.")
    time_horizon_obstacles: Positive = Field(2.0, description="τ of the obstacles' velocity obstacles, s.")
    neighbor_distance: Positive = Field(1.0, description="Agents farther than this are ignored, m.")
    max_neighbors: int = Field(10, strict=True, ge=1, description="Agents considered per agent.")


@register_scheme
class Orca(Scheme):
    """The goal tasks' velocity (limited to the top speed) as each agent's preferred velocity, one
    RVO2 step per control period from the robots' positions and their last commanded velocity."""

    kind = "orca"
    Spec = OrcaSpec

    def __init__(self, spec: OrcaSpec | None = None, period: float = 0.2, max_speed: float = np.inf) -> None:
        try:
            import pyrvo
        except ImportError as exc:
            raise NSBError(f"controller.scheme: orca needs the RVO2 binding: pip install "
                           f"'nsbcontrol[orca]' ({exc})") from None
        self._rvo = pyrvo
        self.spec = spec if spec is not None else OrcaSpec.model_validate({})
        self.period, self.max_speed = float(period), float(max_speed)
        self._sim: Any = None
        self._key: tuple[int, tuple[Obstacle, ...]] | None = None   # agents and obstacles of _sim
        self._last = np.zeros((0, 2))

    @classmethod
    def from_spec(cls, spec: OrcaSpec, ctx: SchemeContext) -> Orca:
        return cls(spec, ctx.period, ctx.max_speed)

    def _simulator(self, n: int, avoid: ObstacleAvoidance | None) -> Any:
        """An RVO2 simulator with n agents and the (grown) obstacles; rebuilt when they change."""
        obstacles = avoid.obstacles if avoid is not None else ()
        if self._sim is not None and self._key == (n, obstacles):
            return self._sim
        s = self.spec
        if avoid is None and s.radius is None:
            raise MissionError("the orca scheme takes its agents' radius from the obstacle_avoidance "
                               "task's safety distance: add that task or set the radius",
                               field="controller.params.radius")
        d = avoid.d if avoid is not None else 2 * float(s.radius or 0.0)
        radius = s.radius if s.radius is not None else d / 2
        speed = self.max_speed if np.isfinite(self.max_speed) else 1e3
        sim = self._rvo.RVOSimulator(self.period, s.neighbor_distance, s.max_neighbors, s.time_horizon,
                                     s.time_horizon_obstacles, radius, speed)
        for _ in range(n):
            sim.add_agent((0.0, 0.0))
        margin = s.obstacle_margin if s.obstacle_margin is not None else d / 2
        for ob in obstacles:
            for ring in orca_polygons(ob, margin):
                sim.add_obstacle([tuple(map(float, v)) for v in ring])
        sim.process_obstacles()
        self._sim, self._key, self._last = sim, (n, obstacles), np.zeros((n, 2))
        return sim

    def velocities(self, stack: list[Task], p: FloatArray, t: float,
                   damping: Damping | None) -> tuple[FloatArray, Parts]:
        goals, avoid = _split(stack)
        nominal = _nominal(goals, p, t, damping, self.max_speed)
        sim = self._simulator(len(p), avoid)
        for i in range(len(p)):
            sim.set_agent_position(i, (float(p[i, 0]), float(p[i, 1])))
            sim.set_agent_velocity(i, (float(self._last[i, 0]), float(self._last[i, 1])))
            sim.set_agent_pref_velocity(i, (float(nominal[i, 0]), float(nominal[i, 1])))
        sim.do_step()
        u = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(len(p))], dtype=np.float64)
        self._last = u
        return u, lambda: _goal_parts(stack, goals, p, t, damping, nominal, u)


def orca_polygons(ob: Obstacle, margin: float) -> list[FloatArray]:
    """An obstacle as RVO2 obstacles: counter-clockwise vertex rings (k, 2), grown by ``margin``
    (m; a disc's and a point's ring is the polygon circumscribing the grown disc)."""
    def disc(c: FloatArray, r: float, k: int = 16) -> FloatArray:
        a = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
        R = r / np.cos(np.pi / k)        # circumscribed: the ring contains the disc
        return np.column_stack([c[0] + R * np.cos(a), c[1] + R * np.sin(a)])

    o = ob.outline()
    if o.radius:
        return [disc(np.asarray(o.points[0]), o.radius + margin)]
    if o.radius is not None:        # a dot
        return [disc(np.asarray(o.points[0]), max(margin, 1e-3))]
    from shapely.geometry import LineString
    from shapely.geometry import Polygon as ShapelyPolygon
    from shapely.geometry.polygon import orient

    pts = np.asarray(o.points)
    shape = ShapelyPolygon(pts) if o.solid else LineString(pts)
    grown = shape.buffer(margin, quad_segs=4) if margin > 0 else shape
    if margin <= 0 and not o.solid:
        return [pts]                 # RVO2 takes a two-vertex obstacle as a line
    ring = np.asarray(orient(grown, sign=1.0).exterior.coords)[:-1]
    return [ring]


def build_scheme(name: str, params: Any, ctx: SchemeContext) -> Scheme | None:
    """The scheme ``name`` with its parameters (validated here when they are not its spec yet);
    None for the NSB law."""
    entry = SCHEMES.get(name)
    if not isinstance(params, entry.spec):
        if isinstance(params, BaseModel):
            params = params.model_dump()
        params = validate_spec(entry.spec, params or {}, ("controller", "params"))
    built: Scheme | None = entry.build(params, ctx)
    return built

