"""The task contract of NSB control (eqs. 1, 2, 5): a task function, its Jacobian, its velocity and projector.

Notation (the paper's): ``p`` are the robot positions, shape (n, 2), stacked interleaved as
``[x1, y1, …, xn, yn]`` (2n,) wherever a vector is needed; ``sigma = f(p)`` (m,) is the task function;
``J = ∂f/∂p`` (m, 2n); ``sigma_tilde = sigma_d − sigma`` (the paper's sign); ``Lambda`` is a positive
gain, scalar or one entry per component (1/s). A task's velocity (eq. 5) is
``v = J⁺ (sigma_d_dot + Lambda sigma_tilde)`` (2n,) in m/s and its null-space projector is
``N = I − J⁺J``.

Subclasses must give :meth:`Task.sigma` and :meth:`Task.jacobian`; everything else has a dense,
generic default (SVD pseudo-inverse with a rank threshold) that the paper's tasks override with
O(n) closed forms.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as v
from ..errors import ArgumentError, TaskDefinitionError
from ..linalg import Damping, pinv
from ..spec import Clearance

if TYPE_CHECKING:
    from ..control.safe.escape import Escape
    from ..obstacles import Obstacle
    from ..trajectories import Heading

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
T = TypeVar("T")


@dataclass(frozen=True)
class TaskContext:
    """What a task built from a mission file may use besides its own spec (``from_spec(spec, ctx)``).

    ``n`` robots are working, ``active`` (n,) are their indices in the team; ``obstacles`` are the
    static obstacles (and failed robots, which stay where they stopped); ``formation_offsets``
    (n, 2) is the current formation slot of each working robot (None without a formation);
    ``compiled`` selects the compiled kernels (the mission's ``controller.compiled``); ``escape``
    holds the trap escapes of the obstacle task (the default law), which outlive a rebuilt stack;
    ``path_heading`` is the direction and turn rate of the barycenter's moving target (None for a
    fixed one), which a formation may face along; ``barycenter_shift`` (2,) m moves the target of
    the task that places the barycenter while guidance leads robots off their slots (None: none).
    """

    n: int
    active: IntArray
    obstacles: tuple[Obstacle, ...] = ()
    formation_offsets: FloatArray | None = None
    compiled: bool = True
    escape: Escape | None = None
    path_heading: Heading | None = None
    barycenter_shift: FloatArray | None = None


class Desired(NamedTuple):
    """Desired task value ``sigma_d`` and its rate ``sigma_d_dot`` (the feed-forward of eq. 5)."""

    sigma_d: FloatArray
    sigma_d_dot: FloatArray


class Target:
    """A desired task value: a constant, or a function of time ``t`` (s) with an optional rate.

    If a time-varying target is given without its rate, the rate is estimated by a central finite
    difference (step 1e-5 s), so the feed-forward term of eq. (5) is never silently dropped.
    """

    _FD_STEP = 1e-5

    def __init__(self, value: ArrayLike | Callable[[float], ArrayLike],
                 rate: Callable[[float], ArrayLike] | None = None, name: str = "target",
                 shape: tuple[int, ...] | None = None) -> None:
        self.name = name
        self._shape = shape
        if callable(value):
            self._fn: Callable[[float], ArrayLike] | None = value
            self._rate = rate
            self._const: FloatArray | None = None
            self(0.0)   # fail early on a function that returns the wrong shape
        else:
            if rate is not None:
                raise TaskDefinitionError(f"{name}_rate", "no rate for a constant target",
                                          "a rate function")
            self._fn = None
            self._rate = None
            self._const = self._check(value, name)
            self._const.setflags(write=False)
            zero = np.zeros_like(self._const)
            zero.setflags(write=False)
            self._fixed = Desired(self._const, zero)

    @property
    def is_constant(self) -> bool:
        return self._const is not None

    def _check(self, value: ArrayLike, name: str) -> FloatArray:
        arr = v.as_float_array(value, name, TaskDefinitionError)
        if self._shape is not None and arr.shape != self._shape:
            raise TaskDefinitionError(name, f"an array of shape {self._shape}", v.describe(arr))
        return np.array(v.finite(arr, name, TaskDefinitionError))

    def __call__(self, t: float) -> Desired:
        if self._const is not None:
            return self._fixed
        assert self._fn is not None   # invariant of the constructor, not user input
        value = self._check(self._fn(t), f"{self.name}({t:g})")
        if self._rate is not None:
            rate = self._check(self._rate(t), f"{self.name}_rate({t:g})")
        else:
            h = self._FD_STEP
            ahead = self._check(self._fn(t + h), self.name)
            behind = self._check(self._fn(t - h), self.name)
            rate = (ahead - behind) / (2.0 * h)
        return Desired(value, rate)


@dataclass(frozen=True)
class ActiveObstacle:
    """An obstacle-avoidance task that was active for one vehicle at one composition.

    ``source`` is ``"obstacle"`` (``index`` into the task's obstacle list) or ``"robot"`` (``index``
    of the other robot); ``distance`` is σ_o (m); ``order`` is its place in the vehicle's nesting,
    0 for the closest (highest priority).
    """

    vehicle: int
    source: str
    index: int
    distance: float
    order: int


def resolved(value: T | Callable[[], T]) -> T:
    """A value given as itself or as a function of nothing that computes it (a lazy report part)."""
    return value() if callable(value) else value


class LevelDetails:
    """What a :class:`Level` knows beyond its output, computed only when a report asks.

    ``velocity`` (2n,) is the task's own eq.-5 velocity ``v`` (with the active set used for the
    output), ``project`` applies ``N``, ``sigma_tilde`` (m,) is the task error, ``rank`` the rank of
    ``J``, ``active`` the active obstacle tasks. ``velocity`` and ``rank`` may be given as functions
    of nothing, called when first read: a control loop that logs only the errors skips them.
    """

    __slots__ = ("_rank", "_velocity", "active", "project", "sigma_tilde")

    def __init__(self, velocity: FloatArray | Callable[[], FloatArray],
                 project: Callable[[FloatArray], FloatArray], sigma_tilde: FloatArray,
                 rank: int | Callable[[], int], active: tuple[ActiveObstacle, ...]) -> None:
        self._velocity = velocity
        self.project = project
        self.sigma_tilde = sigma_tilde
        self._rank = rank
        self.active = active

    @property
    def velocity(self) -> FloatArray:
        self._velocity = resolved(self._velocity)
        return self._velocity

    @property
    def rank(self) -> int:
        self._rank = resolved(self._rank)
        return self._rank


class FoldOp(NamedTuple):
    """A level the compiled fold of eq. (6) computes itself (``nsbcontrol._kernels._fold``):
    ``code`` (a ``_kernels.FOLD_*``), its scalars, and per kind what else it needs — the
    formation's ``offsets`` (n, 2), the obstacle task's kernel arguments ``avoid``.

    ``fixed``: the task gives this op at every time for a team of this size without damping
    (a fixed target, a shape that does not turn), so a control loop may keep it instead of
    asking again; the op itself must not depend on the positions' values.

    ``sigma_d`` (n, 2): the shape the level's error is measured against, where it differs from
    ``offsets`` (a turning formation folds its rate into its offsets)."""

    code: int
    scalars: tuple[float, ...] = ()
    offsets: FloatArray | None = None
    avoid: tuple[Any, ...] | None = None
    fixed: bool = False
    sigma_d: FloatArray | None = None


class Level:
    """One task evaluated at (p, t) inside eq. (6): the affine map ``w ↦ v + N w``.

    ``output`` (2n,) is ``v + N w_below`` for the velocity ``w_below`` composed by the lower levels.
    The rest (:class:`LevelDetails`) is computed lazily, so the control loop pays only for
    ``output``.
    """

    __slots__ = ("_details", "_make", "output", "task")

    def __init__(self, task: Task, output: FloatArray,
                 details: Callable[[], LevelDetails]) -> None:
        self.task = task
        self.output = output
        self._make = details
        self._details: LevelDetails | None = None

    @property
    def details(self) -> LevelDetails:
        if self._details is None:
            self._details = self._make()
        return self._details


class DenseLevel(NamedTuple):
    """A priority level in dense form: ``J`` (m, 2n), ``rhs = sigma_d_dot + Lambda sigma_tilde`` (m,).

    ``sense`` makes a level (m = 1) an inequality of a set-based task: +1 keeps ``J w ≥ rhs`` (a
    lower bound), −1 keeps ``J w ≤ rhs`` (an upper bound); such a level is skipped when the
    velocity ``w`` composed below already satisfies it. 0 is an equality level. ``info`` identifies
    an obstacle task for reports.
    """

    J: FloatArray
    rhs: FloatArray
    sigma_tilde: FloatArray
    sense: int = 0
    info: ActiveObstacle | None = None

    @property
    def one_sided(self) -> bool:
        return self.sense != 0

    def satisfied_by(self, w: FloatArray) -> bool:
        """An inequality level that ``w`` (2n,) already meets (never true for an equality)."""
        return self.sense != 0 and self.sense * float(self.J[0] @ w) >= self.sense * float(self.rhs[0])


class Task(ABC):
    """Abstract NSB task. Give :meth:`sigma` and :meth:`jacobian`; the rest has dense defaults.

    Args:
        gain: ``Lambda``, a scalar > 0 or one entry > 0 per task component (1/s).
        target: ``sigma_d``: a constant or a function of time; zero if omitted.
        target_rate: ``sigma_d_dot`` as a function of time, for a time-varying target.
        name: a label for reports; defaults to the class's :attr:`kind`.
    """

    #: Short identifier used in reports and mission files.
    kind: str = "task"
    #: A set-based (inequality) task keeps sigma within bounds and acts only at or beyond them;
    #: its error is not a convergence target (see :mod:`nsbcontrol.tasks.set_based`).
    set_based: bool = False

    def __init__(self, gain: ArrayLike = 1.0, target: Any = None,
                 target_rate: Callable[[float], ArrayLike] | None = None,
                 name: str | None = None) -> None:
        self.Lambda = v.gain(gain, f"{type(self).__name__}.gain", TaskDefinitionError)
        self.name = name if name is not None else self.kind
        self._target = None if target is None else Target(target, target_rate,
                                                          f"{type(self).__name__}.target")

    # -- the task function -------------------------------------------------------------------
    @abstractmethod
    def sigma(self, p: FloatArray) -> FloatArray:
        """Task function ``sigma = f(p)`` (m,) for positions ``p`` (n, 2) in m (eq. 1)."""

    @abstractmethod
    def jacobian(self, p: FloatArray) -> FloatArray:
        """Task Jacobian ``J = ∂f/∂p`` (m, 2n), columns interleaved ``x1, y1, …`` (eq. 2)."""

    def desired(self, t: float) -> Desired:
        """``(sigma_d, sigma_d_dot)`` at time ``t`` (s); arrays broadcastable to (m,)."""
        if self._target is None:
            zero = np.zeros(1)
            return Desired(zero, zero)
        return self._target(t)

    def sigma_tilde(self, p: FloatArray, t: float = 0.0) -> FloatArray:
        """Task error ``sigma_tilde = sigma_d − sigma`` (m,)."""
        return self.desired(t).sigma_d - self.sigma(p)

    def frozen(self, p0: FloatArray) -> Callable[[FloatArray], FloatArray]:
        """The task function with its discrete choices (active set, moving obstacles) frozen at
        ``p0``: the function whose derivative :meth:`jacobian` is. Default: :meth:`sigma`."""
        return self.sigma

    def check(self, p: FloatArray) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Raise ArgumentError if the task cannot be evaluated for ``p`` (n, 2) (e.g. wrong n)."""

    def observe_poses(self, poses: FloatArray) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Take this step's measured poses (n, 3) ``[x, y, θ]`` of the working robots, for a task
        whose rows use more than the steered points (a heading); the control loop calls it before
        every composition. Default: nothing."""

    # -- eq. (5) and the projector: dense generic defaults -----------------------------------
    def _scaled_error(self, p: FloatArray, t: float, m: int) -> tuple[FloatArray, FloatArray]:
        """``(sigma_d_dot + Lambda sigma_tilde, sigma_tilde)``, both (m,)."""
        sd, sd_dot = self.desired(t)
        sigma = np.asarray(self.sigma(p))
        if sigma.shape != (m,):
            raise TaskDefinitionError(f"{self._who}.sigma", f"an array of shape ({m},), one entry per row of "
                                      f"its Jacobian", f"shape {sigma.shape}")
        if np.shape(sd) not in ((), (1,), (m,)) or np.shape(sd_dot) not in ((), (1,), (m,)):
            raise TaskDefinitionError(f"{self._who}.target", f"a value of shape ({m},) (or a scalar)",
                                      f"shape {np.shape(sd)}")
        err = np.broadcast_to(sd - sigma, (m,)) if m else np.zeros(0)
        lam = self.Lambda
        if isinstance(lam, np.ndarray) and lam.shape != (m,):
            raise ArgumentError(f"{type(self).__name__}.gain",
                                f"a scalar or {m} entries (one per task component)",
                                f"{lam.size} entries")
        return np.broadcast_to(sd_dot, (m,)) + lam * err, np.asarray(err)

    @property
    def _who(self) -> str:
        """The task as messages name it: its class and, when it has one, its name."""
        kind = type(self).__name__
        return f"{kind} {self.name!r}" if self.name and self.name != getattr(self, "kind", None) else kind

    def _jacobian(self, p: FloatArray) -> FloatArray:
        """:meth:`jacobian`, checked: (m, 2n) for n robots (a plug-in's mistake named, not a
        broadcasting error deep in the composition)."""
        J = np.asarray(self.jacobian(p))
        if J.ndim != 2 or J.shape[1] != 2 * len(p):
            raise TaskDefinitionError(f"{self._who}.jacobian", f"an array of shape (m, {2 * len(p)}) for "
                                      f"{len(p)} robots (one column per coordinate x1, y1, …)",
                                      f"shape {J.shape}")
        return J

    def dense_levels(self, p: FloatArray, t: float,
                     damping: Damping | None = None) -> list[DenseLevel]:
        """The task as dense priority levels, highest first (one level for a plain task)."""
        J = self._jacobian(p)
        rhs, err = self._scaled_error(p, t, J.shape[0])
        return [DenseLevel(J, rhs, err)]

    def dense_levels_on(self, p: FloatArray, t: float, w_below: FloatArray,
                        damping: Damping | None = None) -> list[DenseLevel]:
        """The dense levels for the lower levels' velocity ``w_below`` (2n,): a task whose active
        rows depend on it (a barrier's active set) overrides this. Default: :meth:`dense_levels`."""
        return self.dense_levels(p, t, damping)

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        """Eq. (5): ``v = J⁺ (sigma_d_dot + Lambda sigma_tilde)`` (2n,), m/s."""
        J = self._jacobian(p)
        rhs, _ = self._scaled_error(p, t, J.shape[0])
        return pinv(J, damping).J_pinv @ rhs

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        """``(I − J⁺J) w`` (2n,): the part of ``w`` (2n,) that does not disturb this task."""
        J = self._jacobian(p)
        return w - pinv(J).exact @ (J @ w)

    def rank(self, p: FloatArray) -> int:
        """Rank of ``J`` at ``p``."""
        return pinv(self._jacobian(p)).rank

    def demand(self, p: FloatArray, w_below: FloatArray) -> FloatArray:
        """The lower levels' velocity (2n,) as this task takes it before applying itself; every
        composition path calls it. Default: unchanged (the obstacle task's trap escape reshapes it)."""
        return w_below

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        """This task's step of eq. (6) on top of the lower levels' velocity ``w_below`` (2n,)."""
        vel = self.velocity(p, t, damping)
        return Level(self, vel + self.project(p, w_below), lambda: self.details(p, t, damping))

    def fold_op(self, p: FloatArray, t: float, damping: Damping | None = None) -> FoldOp | None:
        """This task's :meth:`level` as an operation of the compiled fold, or None (default) when
        it has none; a composer fuses the lowest levels that have one into one compiled pass. It
        must compute exactly what :meth:`level` does (a subclass that overrides ``level`` loses
        the fold: the composer only trusts an op defined by the class that defines ``level``)."""
        return None

    def escape_op(self, damping: Damping | None = None) -> FoldOp | None:
        """This level as a compiled operation that reshapes the demand with the trap escape before
        it nests (the batched simulator runs it), or None (default). Trusted as :meth:`fold_op` is."""
        return None

    def clearance(self) -> Clearance | None:
        """The clearance this task keeps (its safety distance, from the other robots too?), which
        the safety monitor measures; None (default) for a task that avoids nothing."""
        return None

    def details(self, p: FloatArray, t: float, damping: Damping | None = None) -> LevelDetails:
        """The report parts of :meth:`level` (velocity, projector, error, rank)."""
        return LevelDetails(lambda: self.velocity(p, t, damping), lambda w: self.project(p, w),
                            self.sigma_tilde(p, t), lambda: self.rank(p), ())

    # -- what a run's log records of the task ------------------------------------------------
    def robot_errors(self, sigma_tilde: FloatArray, active: tuple[ActiveObstacle, ...],
                     n: int) -> FloatArray | None:
        """The task error split over the n robots (n,), m, or None for a task of the whole team.
        Default: None."""
        return None

    def log_values(self, t: float) -> dict[str, float]:
        """Named scalars of the task at time ``t`` worth logging (e.g. a moving target). Default: none."""
        return {}

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"
