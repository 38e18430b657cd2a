"""The mission-file schema (pydantic): every field typed, with units and defaults; unknown keys rejected.

Lengths are in m, times in s, angles in degrees only where a key ends in ``_deg`` (converted to rad
once, when the mission is built). Robots are numbered from 0.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, ValidationError, model_validator

from ..errors import MissionError, NSBError
from ..registry import COMPOSERS, OBSTACLES, ROBOTS, SCHEMES, TASKS
from ..spec import (
    XY,
    Clearance,
    Coordinate,
    FieldIssue,
    Finite,
    Gain,
    Loc,
    NonNegative,
    OneOf,
    Positive,
    Strict,
    describe_error,
    dotted,
    exactly_one,
    validate_spec,
)
from ..tasks.rigid_formation import ShapeSpec
from ..trajectories import TrajectorySpec, check_waypoints
from ..yamlfile import line_of
from . import limits
from .changes import Setting, apply
from .layouts import LayoutSpec

__all__ = ["XY", "ControllerSpec", "EventSpec", "FieldIssue", "Finite", "Mission", "NonNegative",
           "ObstacleSpec", "Positive", "Robots", "ShapeSpec", "Strict", "TaskSpec", "describe_error"]

# -- timing and sensing -------------------------------------------------------------------------
class Timing(Strict):
    """The multi-rate loop of the paper's set-up (section IV)."""

    physics_step: Positive = Field(0.005, description="Integration step of the true poses, s.")
    measurement_period: Positive = Field(0.060, description="Period of the pose measurements (vision system), s.")
    control_period: Positive = Field(0.200, description="Period of the NSB controller and wheel commands (T), s.")
    command_latency: NonNegative = Field(0.0, description="Delay from a measurement-based command to the wheels, s.")

    @model_validator(mode="after")
    def _multiples(self) -> Timing:
        for name in ("measurement_period", "control_period", "command_latency"):
            ratio = getattr(self, name) / self.physics_step
            if abs(ratio - round(ratio)) > 1e-6:
                raise ValueError(f"{name} must be a whole number of physics steps "
                                 f"({self.physics_step:g} s); got {getattr(self, name):g} s")
        per_control = self.control_period / self.physics_step
        if per_control > limits.MAX_PHYSICS_PER_CONTROL:
            raise FieldIssue(("physics_step",), f"{self.physics_step:g} s makes {per_control:.3g} physics steps "
                             f"per control period; at most {limits.MAX_PHYSICS_PER_CONTROL} (a finer step "
                             "only costs time)")
        if self.command_latency >= self.control_period:
            raise ValueError("command_latency must be shorter than control_period")
        return self


class Noise(Strict):
    """Pose-measurement noise: bounded uniform (the paper's ≈0.5 cm and ≈1°) or Gaussian."""

    kind: Literal["uniform", "gaussian", "none"] = Field("uniform", description="Noise distribution.")
    position: NonNegative = Field(0.005, description="Bound (uniform) or standard deviation (gaussian) of x and y, m.")
    heading_deg: NonNegative = Field(1.0, description="Bound or standard deviation of the heading, deg.")


class Sensing(Strict):
    noise: Noise = Field(default_factory=Noise, description="Measurement noise.")  # type: ignore[arg-type]
    feedback: Literal["measured", "reference"] = Field(
        "measured", description="Feed the controller the measured poses, or the integrated reference "
                                "p_d of the CLIK scheme (eq. 4), tracked with tracking_gain.")
    tracking_gain: Positive = Field(1.0, description="Gain pulling the robots to p_d in reference mode, 1/s.")


def _by_registered_spec(data: Any, registry: Any, key: str, default: str, field: str) -> Any:
    """``data[field]`` validated by the spec of the kind named by ``data[key]`` in ``registry``
    (a robot model's overrides, a controller scheme's parameters)."""
    if not isinstance(data, dict):
        return data
    name = data.get(key, default)
    if not isinstance(name, str) or name not in registry:
        raise FieldIssue((key,), registry.unknown(str(name)))
    return {**data, field: validate_spec(registry.get(name).spec, data.get(field) or {}, (field,))}


# -- robots -------------------------------------------------------------------------------------
class RandomInitial(Strict):
    """Initial positions drawn uniformly in a box, at least min_spacing apart."""

    region: tuple[XY, XY] = Field(description="[[x_min, y_min], [x_max, y_max]], m.")
    min_spacing: Positive = Field(0.2, description="Smallest centre distance between robots, m.")
    heading_deg: Finite | None = Field(None, description="Common initial heading, deg; random if unset.")

    @model_validator(mode="after")
    def _box(self) -> RandomInitial:
        (x0, y0), (x1, y1) = self.region
        if not (x1 > x0 and y1 > y0):
            raise ValueError("region must be [[x_min, y_min], [x_max, y_max]] with max > min")
        return self


class Initial(Strict):
    poses: list[tuple[Coordinate, Coordinate] | tuple[Coordinate, Coordinate, Finite]] | None = Field(
        None, description="One [x, y] or [x, y, heading_deg] per robot (m, m, deg).")
    random: RandomInitial | None = Field(None, description="Draw the positions at random.")

    @model_validator(mode="after")
    def _one(self) -> Initial:
        exactly_one(self, ("poses", "random"))
        return self


class Robots(Strict):
    model: str = Field("khepera2", description="Robot model, a registered name: khepera2, unicycle, "
                                               "point or a plug-in's.")
    count: Annotated[int, Field(strict=True, ge=1)] = Field(description="Number of robots.")
    overrides: Any = Field(None, description="Changes to the model's parameters: the keys of its "
                                             "overrides spec (UnicycleOverrides, PointOverrides).")
    initial: Initial = Field(description="Initial poses.")

    @model_validator(mode="before")
    @classmethod
    def _model_overrides(cls, data: Any) -> Any:
        return _by_registered_spec(data, ROBOTS, "model", "khepera2", "overrides")

    def build_model(self) -> Any:
        """The robot model: the registered preset with the overrides applied."""
        return ROBOTS.get(self.model).build(self.overrides)

    @model_validator(mode="after")
    def _counts(self) -> Robots:
        poses = self.initial.poses
        if poses is not None and len(poses) != self.count:
            raise FieldIssue(("initial", "poses"),
                             f"{len(poses)} poses for count = {self.count} robots")
        if poses is not None and len(poses) > 1:
            import numpy as np
            from scipy.spatial import cKDTree

            xy = np.array([p[:2] for p in poses], dtype=np.float64)
            reach = 2 * float(self.build_model().body_radius)
            close = sorted(cKDTree(xy).query_pairs(reach)) if reach > 0 else []
            if close:
                i, j = close[0]
                raise FieldIssue(("initial", "poses"), f"robots {i} and {j} start overlapping "
                                 f"({float(np.hypot(*(xy[i] - xy[j]))):.3f} m apart; bodies need {reach:g} m)")
        return self


# -- obstacles and tasks: one key each, from the registries -------------------------------------
class ObstacleSpec(OneOf):
    """One static obstacle: exactly one key, a registered shape (point, circle, segment, polyline,
    polygon or a plug-in's)."""

    registry = OBSTACLES


class TaskSpec(OneOf):
    """One task of the stack: exactly one key, a registered task. The list is in priority order,
    highest first."""

    registry = TASKS


class DampingSpec(Strict):
    """Damped least squares: fixed μ, or variable up to μ while the smallest singular value is below ε."""

    mu: NonNegative = Field(description="Damping factor μ (units of the Jacobians' singular values).")
    epsilon: Positive | None = Field(None, description="Variable damping: act only below this singular value.")


class SafetySpec(Strict):
    """The layers of the default law above and below the paper's (docs/safety.md)."""

    barrier: bool = Field(True, description="Keep every body's closing speed within what the next period allows.")
    command_check: bool = Field(True, description="Slow down a robot whose predicted arc would touch.")
    escape: bool = Field(True, description="Move along an obstacle that blocks the demand (the trap of section III-C).")
    margin: NonNegative | None = Field(None, description="Distance kept beyond contact, m; unset: 2√2 × the noise bound + 2 mm.")


class CommunicationSpec(Strict):
    """The robots' network in a decentralized mission."""

    radius: Positive | None = Field(None, description="Robots within this distance exchange messages, m.")
    edges: list[tuple[Annotated[int, Field(strict=True, ge=0)], Annotated[int, Field(strict=True, ge=0)]]] | None = Field(
        None, description="Or explicit links [[i, j], …] (both ways).")
    delay: NonNegative = Field(0.0, description="Time a message takes, s (at least one control period).")
    loss: Annotated[float, Field(strict=True, ge=0.0, lt=1.0)] = Field(0.0, description="Probability a message is lost.")

    @model_validator(mode="after")
    def _one(self) -> CommunicationSpec:
        exactly_one(self, ("radius", "edges"))
        return self


class DecentralizedSpec(Strict):
    """Each robot computes its own velocity from what it measures, senses and is told
    (nsbcontrol.control.decentralized: the controller-observer of Antonelli et al., IEEE TAC 2013)."""

    communication: CommunicationSpec = Field(description="Who talks to whom, with what delay and loss.")
    sensing_radius: Positive = Field(description="A robot measures the robots within this distance, m.")
    observer_gain: Positive | None = Field(
        None, description="k_o of the consensus, 1/s (unset: 0.5/(T n), half the stability bound).")


class ControllerSpec(Strict):
    """How the stack is composed into velocities (see nsb_velocity), or which other scheme drives it."""

    scheme: str = Field("nsb", description="Controller scheme, a registered name: nsb (this law), "
                                           "weighted, competitive, cbf_qp, orca (baselines; "
                                           "nsbcontrol.schemes).")
    params: Any = Field(None, description="The scheme's parameters: the keys of its spec (WeightedSpec, "
                                          "CompetitiveSpec, CbfQpSpec, OrcaSpec).")

    law: Literal["safe", "paper"] = Field(
        "safe", description="safe: the paper's stack with the safety layers below (default); paper: "
                            "the paper's law alone (with activation: distance, its literal rule).")
    safety: SafetySpec = Field(default_factory=SafetySpec,  # type: ignore[arg-type]
                               description="The safety layers of the safe law.")
    guidance: Literal["geodesic", "robots", "none"] = Field(
        "geodesic", description="geodesic: where the formation has room, the team is led whole round the obstacles "
                                "(its barycenter along a way keeping the formation's radius + d), and a robot that "
                                "stalls short of its slot follows the shortest free way there (the safe law's "
                                "centralized NSB only); robots: only the robots' own ways; none: the references as "
                                "the file gives them.")

    composition: str = Field("nsb", description="Composition scheme, a registered name: nsb (eq. 6) or strict.")
    damping: NonNegative | DampingSpec | None = Field(
        None, description="Damped least squares: a fixed μ, or {mu, epsilon}; none by default.")
    path: Literal["fast", "dense"] = Field("fast", description="Closed forms (fast) or the generic SVD path (dense).")
    compiled: bool = Field(True, description="Compiled kernels for the obstacle tasks (false: the numpy reference).")
    decentralized: DecentralizedSpec | None = Field(
        None, description="Run NSB on every robot from local information and a distributed observer "
                          "(unset: one centralized controller).")

    @model_validator(mode="before")
    @classmethod
    def _scheme_params(cls, data: Any) -> Any:
        return _by_registered_spec(data, SCHEMES, "scheme", "nsb", "params")

    @model_validator(mode="after")
    def _known(self) -> ControllerSpec:
        if self.composition not in COMPOSERS:
            raise FieldIssue(("composition",), COMPOSERS.unknown(self.composition))
        return self

    def damping_object(self) -> Any:
        """The :class:`~nsbcontrol.linalg.Damping` (or None) this spec describes."""
        from ..linalg import Damping

        if self.damping is None:
            return None
        if isinstance(self.damping, DampingSpec):
            return Damping(self.damping.mu, self.damping.epsilon)
        return Damping(float(self.damping))


# -- events -------------------------------------------------------------------------------------
class FormationEvent(Strict):
    shape: ShapeSpec | None = Field(None, description="A new shape.")
    permute: Literal["reverse"] | list[Annotated[int, Field(strict=True, ge=0)]] | None = Field(
        None, description="Reassign slots: 'reverse' (robot i takes robot n−1−i's slot, the paper's "
                          "inversion) or a list: robot i takes robot permute[i]'s slot.")

    @model_validator(mode="after")
    def _one(self) -> FormationEvent:
        exactly_one(self, ("shape", "permute"))
        return self


class BarycenterEvent(Strict):
    target: XY | None = Field(None, description="Step to a new target, m.")
    waypoints: Annotated[list[tuple[NonNegative, Finite, Finite]], Field(min_length=2)] | None = Field(
        None, description="[[t, x, y], …]: a piecewise-linear target in absolute time (s, m), its "
                          "slope used as feed-forward.")
    trajectory: TrajectorySpec | None = Field(
        None, description="A moving target (line, circle, lemniscate, waypoints), its rate used as feed-forward.")

    @model_validator(mode="after")
    def _one(self) -> BarycenterEvent:
        exactly_one(self, ("target", "waypoints", "trajectory"))
        if self.waypoints is not None:
            check_waypoints(self.waypoints, ("waypoints",))
        return self


class GainEvent(Strict):
    task: str = Field(description="Name of the task.")
    gain: Gain = Field(description="New gain, 1/s (validated as the task's own gain field).")


class TaskEvent(Strict):
    task: str = Field(description="Name of the task.")
    set: dict[str, Any] = Field(description="Fields of the task's spec and their new values "
                                            "(validated as that task's spec).")


class FailureEvent(Strict):
    robot: Annotated[int, Field(strict=True, ge=0)] = Field(description="Index of the robot that stops (from 0).")


class ConditionSpec(Strict):
    """When a supervised event fires: every condition given holds (give at least one)."""

    reached: bool | None = Field(
        None, description="true: the current phase's targets are reached (every goal task's error "
                          "below metrics.tolerance, on the measured poses).")
    hold: NonNegative = Field(0.0, description="... and have been for this long, s.")
    robot_failed: Annotated[int, Field(strict=True, ge=0)] | Literal["any"] | None = Field(
        None, description="This robot (or any) has failed.")
    obstacle_within: Positive | None = Field(
        None, description="Some working robot is closer than this to an obstacle (centre to surface), m.")
    after: NonNegative | None = Field(None, description="At least this long into the current phase, s.")
    not_before: NonNegative | None = Field(None, description="Not before this mission time, s.")

    @model_validator(mode="after")
    def _some(self) -> ConditionSpec:
        if all(getattr(self, k) is None for k in ("reached", "robot_failed", "obstacle_within", "after",
                                                   "not_before")):
            raise ValueError("give at least one of reached, robot_failed, obstacle_within, after, not_before")
        if self.hold and not self.reached:
            raise FieldIssue(("hold",), "hold applies to reached: true")
        return self


class EventSpec(Strict):
    """A change: ``at`` (a timed event) or ``when`` (a supervised one), plus exactly one of the
    other keys.

    A supervised event fires once, at the first control step at which its conditions hold and no
    timed event is due; when several hold, the first in the file fires and the rest wait for the
    next step (its new phase), so a list of ``reached`` events is a mission plan run in order.
    """

    at: NonNegative | None = Field(None, description="Time of the event, s.")
    when: ConditionSpec | None = Field(None, description="Conditions that fire the event (a supervisor).")
    formation: FormationEvent | None = Field(None, description="Change the formation.")
    barycenter: BarycenterEvent | None = Field(None, description="Move the barycenter target.")
    gain: GainEvent | None = Field(None, description="Change a task's gain.")
    priorities: list[str] | None = Field(
        None, description="The new stack: task names, highest priority first; tasks left out are off "
                          "until an event lists them again.")
    failure: FailureEvent | None = Field(None, description="A robot stops where it is.")
    change: TaskEvent | None = Field(None, description="Change any fields of a task (a target, a bound, a radius).")

    @model_validator(mode="after")
    def _one(self) -> EventSpec:
        exactly_one(self, ("at", "when"))
        exactly_one(self, EVENT_KINDS)
        return self

    @property
    def kind(self) -> str:
        return next(k for k in EVENT_KINDS if getattr(self, k) is not None)


EVENT_KINDS = ("formation", "barycenter", "gain", "priorities", "failure", "change")


class SuccessSpec(Strict):
    """What counts as a successful run (the studies' success rate)."""

    phase_time_limits: list[Positive | None] | None = Field(
        None, description="Per phase, the longest time from its start to reaching its targets, s "
                          "(null or missing: by the end of the phase).")
    max_contacts: Annotated[int, Field(strict=True, ge=0)] = Field(0, description="Contacts allowed.")
    max_stalls: Annotated[int, Field(strict=True, ge=0)] | None = Field(None, description="Stalls allowed (unset: any).")


class MetricsSpec(Strict):
    success: SuccessSpec = Field(default_factory=SuccessSpec,  # type: ignore[arg-type]
                                 description="What counts as a successful run.")
    tolerance: Positive = Field(0.02, description="Formation and barycenter errors below this count as reached, m.")
    stall_speed: Positive = Field(0.005, description="A robot slower than this may be stalled, m/s.")
    stall_error: Positive = Field(0.05, description="... if its formation error is above this, m ...")
    stall_time: Positive = Field(2.0, description="... for longer than this, s.")
    intrusion_tolerance: NonNegative = Field(0.01, description="Depth into a safety area that counts as an intrusion, m.")
    check_feasibility: bool = Field(False, description="Record in the summary whether every slot can be reached with the clearance d (a grid search of the arena each run; on for a mission with a layout).")


def counted(n: int, word: str) -> str:
    """``n word`` or ``n words``, for a person: "1 event", "3 tasks"."""
    return f"{n} {word}{'' if n == 1 else 's'}"


class Mission(Strict):
    """A complete NSB mission: team, environment, task stack, events and metrics."""

    name: str = Field("mission", description="Short name, used for the run folder.")
    description: str = Field("", description="What the mission shows.")
    nsbcontrol: str | None = Field(None, description="Version of nsbcontrol that wrote the file (informational).")
    plugins: list[str] = Field(default_factory=list, description="Plug-ins imported before the rest is read: .py files (relative to this file) or module names.")
    duration: Positive = Field(description="Simulated time, s.")
    seed: Annotated[int, Field(strict=True, ge=0)] = Field(0, description="Seed of every random draw (initial poses, noise).")
    timing: Timing = Field(default_factory=Timing, description="Loop rates.")  # type: ignore[arg-type]
    robots: Robots = Field(description="The team.")
    sensing: Sensing = Field(default_factory=Sensing, description="Pose measurements.")  # type: ignore[arg-type]
    world: Literal["kinematic", "mujoco"] = Field(
        "kinematic", description="What integrates the robots between commands: the kinematic model "
        "(the paper's), or MuJoCo's rigid bodies with friction and contacts (the mujoco extra): a "
        "differential drive on motor-driven wheels, a point robot as a holonomic base.")
    obstacles: list[ObstacleSpec] = Field(default_factory=list, description="Static obstacles.")
    layout: list[LayoutSpec] = Field(default_factory=list, description="Obstacles drawn from each run's seed, by family (discs, polygons, wall_gap, pocket, corridor); a run's resolved mission lists them among the obstacles.")
    tasks: Annotated[list[TaskSpec], Field(min_length=1)] = Field(description="The task stack, highest priority first.")
    controller: ControllerSpec = Field(default_factory=ControllerSpec,  # type: ignore[arg-type]
                                       description="Controller scheme (NSB or a baseline), composition and numerics.")
    events: list[EventSpec] = Field(default_factory=list, description="Timed changes, in any order.")
    metrics: MetricsSpec = Field(default_factory=MetricsSpec, description="Thresholds of the run's metrics.")  # type: ignore[arg-type]

    @model_validator(mode="after")
    def _bounded(self) -> Mission:
        """Refuse a run the machine cannot hold or finish, before anything is allocated."""
        tm, n = self.timing, self.robots.count
        physics = limits.physics_steps(self.duration, tm.physics_step)
        if physics < 1:
            raise FieldIssue(("duration",), f"{self.duration:g} s is shorter than one physics step "
                             f"({tm.physics_step:g} s)")
        if physics > limits.MAX_PHYSICS_STEPS:
            raise FieldIssue(("duration",), f"{self.duration:g} s is {physics:.3g} physics steps of "
                             f"{tm.physics_step:g} s; at most {limits.MAX_PHYSICS_STEPS:.3g} (days of "
                             "computing): shorten it or lengthen timing.physics_step")
        steps = limits.control_steps(self.duration, tm.control_period, tm.physics_step)
        need, have = limits.log_bytes(steps, n, len(self.tasks)), limits.machine_memory()
        if have is not None and need > limits.MEMORY_SHARE * have:
            raise FieldIssue(("duration",), f"the log of {steps} control steps of {n} robots needs about "
                             f"{limits.gib(need)}, more than half of this machine's {limits.gib(have)}: "
                             "shorten it, lengthen timing.control_period or run fewer robots")
        return self

    @model_validator(mode="after")
    def _buildable(self) -> Mission:
        """A world that can build the team (MuJoCo: differential drives and the point model)."""
        if self.world == "mujoco":
            from ..robots import drive

            try:
                drive(self.robots.build_model())
            except NSBError as exc:
                raise FieldIssue(("world",), str(exc)) from None
        return self

    @model_validator(mode="after")
    def _consistent(self) -> Mission:
        names = [t.name for t in self.tasks]
        if len(set(names)) != len(names):
            raise FieldIssue(("tasks",), f"task names must be unique, got {names}")
        n = self.robots.count
        for k, t in enumerate(self.tasks):
            if getattr(t.spec, "unique", False):
                first = next(i for i, u in enumerate(self.tasks) if u.kind == t.kind)
                if first != k:
                    raise FieldIssue(("tasks", k), f"at most one {t.kind} task")
            check = getattr(t.spec, "check_team", None)
            if check is not None:
                try:
                    check(n)
                except FieldIssue as issue:
                    raise FieldIssue(("tasks", k, t.kind, *issue.loc), str(issue)) from None
            fits = getattr(t.spec, "check_mission", None)
            if fits is not None:
                fits(self, ("tasks", k, t.kind))
        for k, ev in enumerate(self.events):
            if ev.at is not None and ev.at > self.duration:
                raise FieldIssue(("events", k, "at"), f"{ev.at:g} s is after the end ({self.duration:g} s)")
            if ev.gain is not None:
                self.changed_spec(k, TaskEvent(task=ev.gain.task, set={"gain": ev.gain.gain}), "gain")
            if ev.change is not None:
                self.changed_spec(k, ev.change)
            if ev.priorities is not None and (not ev.priorities or len(set(ev.priorities)) != len(ev.priorities)
                                              or not set(ev.priorities) <= set(names)):
                raise FieldIssue(("events", k, "priorities"),
                                 f"must list tasks of the mission, each at most once: {names}")
            failed = ev.when.robot_failed if ev.when is not None else None
            if isinstance(failed, int) and failed >= n:
                raise FieldIssue(("events", k, "when", "robot_failed"),
                                 f"robot {failed} does not exist: robots are 0..{n - 1}")
            if ev.failure is not None and ev.failure.robot >= n:
                raise FieldIssue(("events", k, "failure", "robot"),
                                 f"robot {ev.failure.robot} does not exist: robots are 0..{n - 1}")
            if ev.formation is not None and isinstance(ev.formation.permute, list) and \
                    sorted(ev.formation.permute) != list(range(n)):
                raise FieldIssue(("events", k, "formation", "permute"),
                                 f"must be a permutation of 0..{n - 1}")
            if ev.formation is not None and ev.formation.shape is not None:
                try:
                    ev.formation.shape.check_team(n)
                except FieldIssue as issue:
                    raise FieldIssue(("events", k, "formation", "shape", *issue.loc), str(issue)) from None
            if ev.kind == "formation" and not any(t.spec.formation() is not None for t in self.tasks):
                raise FieldIssue(("events", k), "the stack has no formation task (one with slots) to change")
            if ev.kind == "barycenter" and not any(t.spec.places_barycenter for t in self.tasks):
                raise FieldIssue(("events", k), "the stack has no barycenter task to change")
        self._check_decentralized()
        if self.robots.initial.random is not None:
            (x0, y0), (x1, y1) = self.robots.initial.random.region
            spacing = self.robots.initial.random.min_spacing
            # a loose packing bound: more robots than this cannot be placed at that spacing
            capacity = ((x1 - x0) / spacing + 1) * ((y1 - y0) / spacing + 1) * 2 / math.sqrt(3)
            if n > capacity:
                raise FieldIssue(("robots", "initial", "random"),
                                 f"{n} robots do not fit {spacing:g} m apart in the region")
        return self

    def describe(self) -> list[tuple[str, str]]:
        """The mission in a few lines a person reads: (what, value) pairs."""
        c = self.controller
        return [
            ("team", f"{counted(self.robots.count, self.robots.model + ' robot')}"),
            ("tasks (highest priority first)", ", ".join(t.name for t in self.tasks)),
            ("obstacles", counted(len(self.obstacles), "obstacle")
             + (f", and a layout of {', '.join(e.kind for e in self.layout)} drawn per seed" if self.layout else "")),
            ("events", ", ".join(f"{e.at:g} s" if e.at is not None else "on a condition" for e in self.events)
             or "none"),
            ("controller", f"{c.scheme}, law {c.law}, guidance {c.guidance}"),
            ("time", f"{self.duration:g} s, control every {self.timing.control_period:g} s, seed {self.seed}"),
        ]

    def __repr__(self) -> str:
        return (f"Mission({self.name!r}: {self.robots.count} {self.robots.model} robots, "
                f"{', '.join(t.name for t in self.tasks)}; {self.duration:g} s)")

    def _repr_html_(self) -> str:
        import html

        rows = "".join(f"<tr><th style='text-align:left'>{html.escape(a)}</th><td>{html.escape(b)}</td></tr>"
                       for a, b in self.describe())
        return (f"<div><p><b>{html.escape(self.name)}</b> — {html.escape(self.description)}</p>"
                f"<table>{rows}</table></div>")

    def clearance(self) -> Clearance | None:
        """The clearance of the first task that keeps one (its safety distance d), or None: what
        the safe law, the guide, the feasibility check and the figures measure against."""
        return next((c for t in self.tasks if (c := t.spec.clearance()) is not None), None)

    def with_changes(self, changes: dict[str, Any]) -> Mission:
        """This mission with fields changed as ``nsb run --set PATH=VALUE`` changes them: each key
        a dotted path into the mission file (``"controller.law"``, ``"tasks.1.barycenter.gain"``,
        ``"robots.count"``), each value what the file would hold there (a number, a string, a list,
        a mapping). The result is validated as a file is: a bad path or value raises
        :class:`~nsbcontrol.errors.MissionError` naming it: for instance
        ``load_mission("paper").with_changes({"controller.law": "paper", "seed": 3})``.
        """
        if not isinstance(changes, dict) or not all(isinstance(k, str) for k in changes):
            raise MissionError(f"with_changes: expected a dict of dotted paths to values, got "
                               f"{type(changes).__name__}")
        pairs = [(Setting(path.strip(), (value,)), value) for path, value in changes.items()]
        data = apply(self.model_dump(mode="json", exclude_none=True), pairs)
        return self.validated(data, "with_changes(" + ", ".join(f"{p!r}: {v!r}" for p, v in changes.items())[:200]
                              + ")")

    @classmethod
    def validated(cls, data: dict[str, Any], source: str = "mission",
                  lines: dict[Loc, int] | None = None) -> Mission:
        """``data`` (a mission as plain data, its plug-ins loaded) validated: a problem raises
        MissionError naming ``source``, the field and, with the ``lines`` of its YAML, the line."""
        try:
            return cls.model_validate(data)
        except ValidationError as exc:
            loc, msg = describe_error(exc.errors()[0], cls)
            raise MissionError(msg, source, line_of(lines or {}, loc), dotted(loc) or None) from None

    def changed_spec(self, k: int, ev: TaskEvent, key: str = "change") -> Any:
        """The spec of task ``ev.task`` with the changes of event ``k`` (its ``key`` entry) applied
        and validated; a wrong task, field or value raises :class:`FieldIssue` naming it."""
        names = [t.name for t in self.tasks]
        if ev.task not in names:
            raise FieldIssue(("events", k, key, "task"), f"no task named {ev.task!r}; tasks: {names}")
        loc: tuple[int | str, ...] = ("events", k, key) if key == "gain" else ("events", k, key, "set")
        try:
            return with_changes(self.tasks[names.index(ev.task)].spec, ev.set, self.robots.count, ev.task)
        except NoSuchField as issue:
            if key == "gain":
                raise FieldIssue(("events", k, key, "task"), f"task {ev.task!r} has no gain") from None
            raise FieldIssue((*loc, *issue.loc), str(issue)) from None
        except FieldIssue as issue:
            raise FieldIssue((*loc, *issue.loc), str(issue)) from None

    def _check_decentralized(self) -> None:
        dec = self.controller.decentralized
        if dec is None:
            return
        n = self.robots.count
        loc: tuple[int | str, ...] = ("controller", "decentralized")
        if self.controller.scheme != "nsb":
            raise FieldIssue((*loc,), f"decentralized runs the NSB scheme, not {self.controller.scheme!r}")
        for k, (i, j) in enumerate(dec.communication.edges or []):
            if i >= n or j >= n or i == j:
                raise FieldIssue((*loc, "communication", "edges", k),
                                 f"[{i}, {j}] is not a link between two of robots 0..{n - 1}")
        T = self.timing.control_period
        if dec.observer_gain is not None and dec.observer_gain * T * n >= 1.0:
            raise FieldIssue((*loc, "observer_gain"),
                             f"{dec.observer_gain:g} 1/s makes the consensus unstable for {n} robots at "
                             f"T = {T:g} s; expected below 1/(T n) = {1.0 / (T * n):g}")
        for t in self.tasks:
            clear = t.spec.clearance()
            if clear is not None and clear.robots and dec.sensing_radius <= clear.distance:
                raise FieldIssue((*loc, "sensing_radius"),
                                 f"{dec.sensing_radius:g} m; a robot must sense farther than the safety "
                                 f"distance ({clear.distance:g} m) to avoid the others")


class NoSuchField(FieldIssue):
    """A change names a field the task's spec does not have."""


def with_changes(spec: Any, changes: dict[str, Any], n: int, task: str) -> Any:
    """``spec`` with ``changes`` applied, validated as its own type and for ``n`` robots: the one
    check of an event's change, at load (against the mission's spec) and when the event is applied
    (against the task's current spec). Problems raise :class:`FieldIssue` relative to the changes."""
    fields = type(spec).model_fields if isinstance(spec, BaseModel) else {}
    for name in changes:
        if name not in fields or name == "name":
            raise NoSuchField((name,), f"task {task!r} has no field {name!r} to change "
                                       f"(fields: {', '.join(f for f in fields if f != 'name')})")
    changed = validate_spec(type(spec), {**spec.model_dump(), **changes})
    check = getattr(changed, "check_team", None)
    if check is not None:
        check(n)
    return changed
