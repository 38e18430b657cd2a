"""Set-based (inequality) tasks: keep σ within bounds, act only at or beyond a bound (Moe et al. 2016).

A set-based task has a task function ``sigma(p)`` (m,) and Jacobian like any task, and bounds
``lower ≤ sigma ≤ upper`` (either may be ±inf) instead of a desired value. Row k is a *candidate*
while it is at or beyond a bound: ``sigma_k ≤ lower_k`` (it must not decrease: ``J_k v ≥ λ (lower_k −
sigma_k)``) or ``sigma_k ≥ upper_k`` (``J_k v ≤ λ (upper_k − sigma_k)``). Candidates are nested as eq. (6)
nests tasks, the most violated row with the highest priority; with ``activation="advancing"`` a
candidate is dropped when the velocity composed below it already meets its inequality, so the task
never holds a robot on a bound that the lower tasks want to leave; with ``"distance"`` every
candidate is applied as an equality (the paper's literal reading of its obstacle task).

Every composition path handles these tasks: the dense path and the strict scheme through
:meth:`SetBasedTask.dense_levels` (one one-sided level per candidate), the fast path through
:meth:`SetBasedTask.level` (rank-one closed forms per row, O(candidates · n)).
:class:`~nsbcontrol.tasks.ObstacleAvoidance` is one (σ_o ≥ d), with a compiled kernel;
:class:`Arena` keeps every robot inside a box.
"""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from .. import _validate as v
from ..errors import TaskDefinitionError
from ..linalg import Damping, stacked_rank
from ..registry import register_task
from ..spec import XY, FieldIssue, Positive, TaskSpecBase
from .base import ActiveObstacle, DenseLevel, Desired, Level, LevelDetails, Task, TaskContext

FloatArray = NDArray[np.float64]
Activation = Literal["advancing", "distance"]
ACTIVATIONS: tuple[str, ...] = ("advancing", "distance")


class SetBasedTask(Task):
    """A task that keeps ``lower ≤ sigma(p) ≤ upper``; give :meth:`sigma`, :meth:`jacobian` and
    :meth:`bounds`. ``gain`` is λ (1/s) of the push back towards a bound; ``activation`` as in the
    module docstring."""

    set_based = True
    #: Under ``activation="advancing"``, every row is a candidate on each bounded side at every
    #: step, not only at a bound (a discrete-time barrier): inside the set a row may approach its
    #: bound no faster than λ times its distance to it, so it reaches the bound without overshoot
    #: when λT < 1 — for rows the lower levels can swing across the bound within one period.
    anticipates: ClassVar[bool] = False

    def __init__(self, gain: float = 1.0, activation: Activation = "advancing",
                 name: str | None = None) -> None:
        lam = v.positive_scalar(gain, f"{type(self).__name__}.gain", TaskDefinitionError)
        super().__init__(gain=lam, name=name)
        if activation not in ACTIVATIONS:
            raise TaskDefinitionError(f"{type(self).__name__}.activation", f"one of {ACTIVATIONS}",
                                      repr(activation))
        self.activation: Activation = activation

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)`` (m,) of sigma at time ``t``; ±inf where a side is unbounded."""
        raise NotImplementedError

    def desired(self, t: float) -> Desired:
        zero = np.zeros(1)
        return Desired(zero, zero)

    # -- candidates ------------------------------------------------------------------------------
    def _candidates(self, p: FloatArray, t: float) -> list[DenseLevel]:
        """The rows at or beyond a bound as one-sided levels, the most violated first (ties: row
        order); ``sigma_tilde`` is the violation (bound − sigma, signed like the push)."""
        sigma = np.asarray(self.sigma(p), dtype=np.float64)
        lower, upper = (np.broadcast_to(np.asarray(b, dtype=np.float64), sigma.shape)
                        for b in self.bounds(p, t))
        low, high = sigma <= lower, sigma >= upper
        ahead = self.anticipates and self.activation == "advancing"
        if ahead:
            low, high = low | np.isfinite(lower), high | np.isfinite(upper)
        if not (low.any() or high.any()):
            return []
        J = self.jacobian(p)
        lam = float(self.Lambda)
        rows = []
        for k, side in [(k, -1) for k in np.flatnonzero(low)] + [(k, 1) for k in np.flatnonzero(high)]:
            bound, sense = (lower[k], 1) if side < 0 else (upper[k], -1)
            norm = float(np.linalg.norm(J[k]))
            if norm <= 1e-12:
                continue            # a row that cannot move: nothing to enforce
            err = bound - sigma[k]
            margin = sense * -err       # ≤ 0 at or beyond the bound: most violated first, then nearest
            rows.append((margin, k, side, DenseLevel(
                J[k:k + 1], np.array([lam * err]), np.array([err if margin <= 0 else 0.0]),
                sense if self.activation == "advancing" else 0)))
        rows.sort(key=lambda r: (r[0], r[1], r[2]))
        return [r[3] for r in rows]

    def dense_levels(self, p: FloatArray, t: float, damping: Damping | None = None) -> list[DenseLevel]:
        return self._candidates(p, t)

    @staticmethod
    def _nest_rows(levels: list[DenseLevel], w: FloatArray, with_task: bool = True, rule: bool = True,
              damping: Damping | None = None) -> tuple[FloatArray, list[DenseLevel]]:
        """Eq. (6) over the rows (rank one: ``J⁺ = Jᵀ/‖J‖²``, damped ``Jᵀ/(‖J‖² + μ²)``), least
        priority first; ``rule`` applies the one-sided skip. Returns the output and the rows
        applied (highest first). Projectors stay exact."""
        kept = []
        for lv in reversed(levels):
            if rule and lv.satisfied_by(w):
                continue
            j = lv.J[0]
            jj = float(j @ j)
            w = w - j * (float(j @ w) / jj)
            if with_task:
                jj_d = jj if damping is None else jj + damping.mu2(float(np.sqrt(jj)))
                w = w + j * (float(lv.rhs[0]) / jj_d)
            kept.append(lv)
        kept.reverse()
        return w, kept

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        levels = self._candidates(p, t)
        out, kept = self._nest_rows(levels, w_below.copy(), damping=damping)

        def details() -> LevelDetails:
            err = np.concatenate([lv.sigma_tilde for lv in kept]) if kept else np.zeros(0)
            return LevelDetails(
                lambda: self._nest_rows(kept, np.zeros_like(w_below), rule=False, damping=damping)[0],
                lambda w: self._nest_rows(kept, w, with_task=False, rule=False)[0], err,
                lambda: stacked_rank([lv.J for lv in kept]), self.active_records(kept))

        return Level(self, out, details)

    def active_records(self, kept: list[DenseLevel]) -> tuple[ActiveObstacle, ...]:
        """Report records of the rows applied (none for a plain set-based task)."""
        return ()

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        """Every candidate applied (no skip), nested most violated first, from zero."""
        return self._nest_rows(self._candidates(p, t), np.zeros(2 * len(p)), rule=False, damping=damping)[0]

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        """The candidates' projectors nested onto ``w``."""
        return self._nest_rows(self._candidates(p, 0.0), w.copy(), with_task=False, rule=False)[0]

    def rank(self, p: FloatArray) -> int:
        return stacked_rank([lv.J for lv in self._candidates(p, 0.0)])

    def sigma_tilde(self, p: FloatArray, t: float = 0.0) -> FloatArray:
        """The violations of the rows at or beyond a bound (zero inside the set)."""
        levels = [lv for lv in self._candidates(p, t) if lv.sigma_tilde[0] != 0.0 or not self.anticipates]
        return np.concatenate([lv.sigma_tilde for lv in levels]) if levels else np.zeros(0)


class SetBasedSpec(TaskSpecBase):
    """What the spec of every set-based task has: the gain of the push back and the activation rule."""

    unique: ClassVar[bool] = False

    gain: Positive = Field(1.0, description="λ of the push back towards the bound, 1/s.")
    activation: Literal["advancing", "distance"] = Field(
        "advancing", description="Act only while moving further beyond the bound (advancing), or hold "
                                 "on it (distance).")


class ArenaSpec(SetBasedSpec):
    """The arena task in a mission file: every robot stays inside an axis-aligned box."""

    min: XY = Field(description="[x_min, y_min] of the box, m.")
    max: XY = Field(description="[x_max, y_max] of the box, m.")

    def outlines(self) -> list[list[tuple[float, float]]]:
        """The box drawn in the figures."""
        (x0, y0), (x1, y1) = self.min, self.max
        return [[(x0, y0), (x1, y0), (x1, y1), (x0, y1)]]

    def box(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self.min, self.max

    @model_validator(mode="after")
    def _box(self) -> ArenaSpec:
        if not (self.max[0] > self.min[0] and self.max[1] > self.min[1]):
            raise FieldIssue(("max",), "must be greater than min in x and y")
        return self


@register_task
class Arena(SetBasedTask):
    """Keep-in box: ``sigma = p`` (2n,) interleaved, ``J = I``, ``lower = [x_min, y_min, …]``,
    ``upper = [x_max, y_max, …]`` (m). A robot on or beyond a wall gets ``λ (wall − coordinate)``
    back towards it while lower-priority tasks still slide it along the wall."""

    kind = "arena"
    Spec = ArenaSpec

    def __init__(self, lower: tuple[float, float], upper: tuple[float, float], gain: float = 1.0,
                 activation: Activation = "advancing", name: str | None = None) -> None:
        super().__init__(gain, activation, name)
        self.lower = v.point(lower, "Arena.lower", TaskDefinitionError)
        self.upper = v.point(upper, "Arena.upper", TaskDefinitionError)
        if not np.all(self.upper > self.lower):
            raise TaskDefinitionError("Arena.upper", "greater than lower in x and y", repr(upper))

    @classmethod
    def from_spec(cls, spec: ArenaSpec, ctx: TaskContext) -> Arena:
        return cls(spec.min, spec.max, spec.gain, spec.activation, spec.name)

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[Arena, FloatArray]:
        """A random instance with robots inside, on and outside the walls (contract tests)."""
        n = int(rng.integers(1, 9))
        return cls((0.0, 0.0), (1.0, 0.8), gain=rng.uniform(0.2, 2.0)), rng.uniform(-0.3, 1.3, (n, 2))

    def sigma(self, p: FloatArray) -> FloatArray:
        return np.asarray(p, dtype=np.float64).reshape(-1).copy()

    def jacobian(self, p: FloatArray) -> FloatArray:
        return np.eye(2 * len(p))

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        n = len(p)
        return np.tile(self.lower, n), np.tile(self.upper, n)

    def robot_errors(self, sigma_tilde: FloatArray, active: tuple[ActiveObstacle, ...],
                     n: int) -> FloatArray | None:
        return None
