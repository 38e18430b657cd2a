"""The platoon-barycenter task of section III-A: move the mean robot position to a target."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from .. import _kernels, trajectories
from ..errors import TaskDefinitionError
from ..linalg import Damping, mean_rows
from ..registry import register_task
from ..spec import XY, FieldIssue, Finite, Gain, NonNegative, TaskSpecBase, exactly_one
from ..trajectories import TrajectorySpec, check_waypoints
from .base import FoldOp, Level, Target, Task, TaskContext

FloatArray = NDArray[np.float64]


class BarycenterSpec(TaskSpecBase):
    """The barycenter task in a mission file (section III-A)."""

    unique: ClassVar[bool] = True
    places_barycenter: ClassVar[bool] = True

    target: XY | None = Field(None, description="σ_b,d, m (or give waypoints or trajectory).")
    gain: Gain = Field(1.0, description="Λ_b: scalar or [λx, λy], 1/s.")
    waypoints: Annotated[list[tuple[NonNegative, Finite, Finite]], Field(min_length=2)] | None = Field(
        None, description="[[t, x, y], …]: a piecewise-linear target in absolute time (s, m) that "
                          "replaces target, its slope used as feed-forward.")
    trajectory: TrajectorySpec | None = Field(
        None, description="A moving target (line, circle, lemniscate, waypoints) that replaces "
                          "target, its exact rate used as feed-forward.")

    @model_validator(mode="after")
    def _check(self) -> BarycenterSpec:
        if isinstance(self.gain, list) and len(self.gain) != 2:
            raise FieldIssue(("gain",), f"{len(self.gain)} entries; expected one number or 2")
        exactly_one(self, ("target", "waypoints", "trajectory"))
        if self.waypoints is not None:
            check_waypoints(self.waypoints, ("waypoints",))
        return self

    def reference(self) -> tuple[ArrayLike | Callable[[float], FloatArray],
                                 Callable[[float], FloatArray] | None]:
        """The target and its rate (None for a fixed target)."""
        if self.waypoints is not None:
            return trajectories.waypoints(self.waypoints)
        if self.trajectory is not None:
            return self.trajectory.reference()
        return self.target, None     # type: ignore[return-value]   # exactly one is given

    def path(self) -> TrajectorySpec | None:
        if self.waypoints is not None:
            return TrajectorySpec.model_validate({"waypoints": self.waypoints})
        return self.trajectory


@register_task
class Barycenter(Task):
    """Barycenter of the platoon, section III-A.

    ``sigma_b = (1/n) Σ p_i`` (2,) in m;  ``J_b = (1/n) [I₂ … I₂]`` (2, 2n).

    Closed forms used (O(n)): ``J_b J_bᵀ = I₂/n`` so ``J_b⁺ = [I₂; …; I₂]`` and the velocity (eq. 5)
    gives every robot the same ``sigma_d_dot + Lambda sigma_tilde``; the projector
    ``N_b = I − J_b⁺J_b = A ⊗ I₂ = J_f`` removes the mean of a velocity field. Both singular values
    equal 1/√n.

    Args:
        target: ``sigma_b,d`` [x, y] in m, or a function of time returning it.
        gain: ``Lambda_b``: scalar or [λx, λy], 1/s (the paper: I₂).
        target_rate: ``sigma_b,d_dot`` (m/s) as a function of time, used as feed-forward.
    """

    kind = "barycenter"
    Spec = BarycenterSpec

    @classmethod
    def from_spec(cls, spec: BarycenterSpec, ctx: TaskContext) -> Barycenter:
        target, rate = spec.reference()
        shift = ctx.barycenter_shift
        if shift is not None:
            base = target
            target = ((lambda t: np.asarray(base(t), dtype=np.float64) + shift) if callable(base)
                      else np.asarray(base, dtype=np.float64) + shift)
        return cls(target, spec.gain, target_rate=rate, name=spec.name)

    def __init__(self, target: ArrayLike | Callable[[float], ArrayLike], gain: ArrayLike = 1.0,
                 target_rate: Callable[[float], ArrayLike] | None = None,
                 name: str | None = None) -> None:
        super().__init__(gain=gain, name=name)
        if isinstance(self.Lambda, np.ndarray) and self.Lambda.shape != (2,):
            raise TaskDefinitionError("Barycenter.gain", "a scalar or 2 entries [λx, λy]",
                                      f"{self.Lambda.size} entries")
        self._target = Target(target, target_rate, "Barycenter.target", shape=(2,))
        self._fixed_op: FoldOp | None = None

    @property
    def target_is_constant(self) -> bool:
        """Whether the target σ_b,d is the same at every time."""
        return self._target is not None and self._target.is_constant

    def sigma(self, p: FloatArray) -> FloatArray:
        return mean_rows(p)

    def jacobian(self, p: FloatArray) -> FloatArray:
        n = len(p)
        return np.tile(np.eye(2), (1, n)) / n

    def _command(self, p: FloatArray, t: float, damping: Damping | None) -> FloatArray:
        """``sigma_d_dot + Lambda sigma_tilde`` (2,), shrunk by damping (singular values 1/√n)."""
        sd, sd_dot = self.desired(t)
        e: FloatArray = sd_dot + self.Lambda * (sd - mean_rows(p))
        if damping is not None:
            e = e * damping.factor(1.0 / np.sqrt(len(p)))
        return e

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        out = np.empty((len(p), 2))
        out[:] = self._command(p, t, damping)
        return out.reshape(-1)

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        w2 = w.reshape(-1, 2)
        out: FloatArray = (w2 - mean_rows(w2)).reshape(-1)
        return out

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        out = self.project(p, w_below)
        out.reshape(-1, 2)[:] += self._command(p, t, damping)
        return Level(self, out, lambda: self.details(p, t, damping))

    def rank(self, p: FloatArray) -> int:
        return 2

    def fold_op(self, p: FloatArray, t: float, damping: Damping | None = None) -> FoldOp:
        if damping is None and self._fixed_op is not None:    # a fixed target: the same op every step
            return self._fixed_op
        sd, sd_dot = self.desired(t)
        lam = self.Lambda
        lx, ly = (float(lam[0]), float(lam[1])) if isinstance(lam, np.ndarray) else (lam, lam)
        f = 1.0 if damping is None else float(damping.factor(1.0 / np.sqrt(len(p))))
        fixed = damping is None and self._target is not None and self._target.is_constant
        op = FoldOp(_kernels.FOLD_BARYCENTER, (float(sd[0]), float(sd[1]), float(sd_dot[0]),
                                               float(sd_dot[1]), float(lx), float(ly), f), fixed=fixed)
        if fixed:
            self._fixed_op = op
        return op

    def log_values(self, t: float) -> dict[str, float]:
        """The target σ_b,d (m): Fig. 7 of the paper draws it."""
        sd = self.desired(t).sigma_d
        return {"target_x": float(sd[0]), "target_y": float(sd[1])}
