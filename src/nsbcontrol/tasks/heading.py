"""Heading sector: a set-based task that keeps robots' headings within a sector (cameras facing forward).

The NSB stack steers points, so a heading is steerable only where the steered point is off the axle:
a unicycle with ``heading_controller: point_ahead`` steers ``p_i = c_i + ℓ [cos θ_i, sin θ_i]``
(``c_i`` the axle centre) and turns at exactly ``ω_i = [−sin θ_i, cos θ_i] u_i / ℓ``. Taking the
centres this step measured as data (:meth:`~nsbcontrol.tasks.Task.observe_poses`), the heading is a
function of the steered point alone,

    sigma_i = wrap(atan2(p_i − c_i) − θ_c)   (rad),   J_i = [−r_y, r_x] / ‖r‖²  (r = p_i − c_i),

in robot i's columns, so ``J_i u = ω_i`` (the centre moves along the heading, which the row does not
see). Rows are kept within ``[−half_width, half_width]`` about the sector's centre ``θ_c``: a robot
at a side of the sector may still drive forwards and backwards and turn back inwards — to reach a
goal behind it, it reverses instead of turning round. A robot turns far within one period (ω up
to π rad/s), so the rows anticipate (:attr:`~SetBasedTask.anticipates`): inside the sector a robot
turns towards a side no faster than λ times its angle to it, and reaches it without overshoot
(the mission check asks λT < 1). The heading controllers that steer the axle
centre itself (``heading``, ``robotarium``) turn towards the velocity instead, which no task on the
points can bound; the mission check rejects them.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from .. import _validate as v
from ..errors import ArgumentError, TaskDefinitionError
from ..registry import register_task
from ..spec import FieldIssue, Finite, Loc
from .base import TaskContext
from .set_based import Activation, SetBasedSpec, SetBasedTask

FloatArray = NDArray[np.float64]


class HeadingSectorSpec(SetBasedSpec):
    """The heading-sector task in a mission file."""

    center_deg: Finite = Field(0.0, description="Direction of the sector's centre from x, deg (CCW).")
    half_width_deg: float = Field(strict=True, gt=0, lt=180,
                                  description="Half the sector's opening, deg (below 180).")
    robots: Annotated[list[Annotated[int, Field(strict=True, ge=0)]], Field(min_length=1)] | None = Field(
        None, description="The robots held (indices from 0; default: all).")

    def check_mission(self, mission: Any, loc: Loc) -> None:
        model = mission.robots.build_model()
        controller = getattr(model, "heading_controller", None)
        if controller != "point_ahead":
            raise FieldIssue(loc, "a heading is steered through the point ahead of the axle: needs "
                                  f"robots with heading_controller: point_ahead (got {controller!r})")
        if mission.sensing.feedback != "measured":
            raise FieldIssue(loc, "the headings are measured: needs sensing.feedback: measured")
        T = mission.timing.control_period
        if self.gain * T >= 1.0:
            raise FieldIssue((*loc, "gain"), f"{self.gain:g} 1/s would overshoot the sector's sides at "
                                             f"T = {T:g} s; expected below 1/T = {1.0 / T:g}")
        n = mission.robots.count
        for k, i in enumerate(self.robots or []):
            if i >= n:
                raise FieldIssue((*loc, "robots", k), f"robot {i} does not exist: robots are 0..{n - 1}")


@register_task
class HeadingSector(SetBasedTask):
    """Headings within ``θ_c ± half_width`` (module docstring); ``robots`` are the rows' robots
    (indices into the points; default all)."""

    kind = "heading_sector"
    Spec = HeadingSectorSpec
    anticipates = True

    def __init__(self, center: float, half_width: float, robots: list[int] | None = None,
                 gain: float = 1.0, activation: Activation = "advancing", name: str | None = None) -> None:
        super().__init__(gain, activation, name)
        self.center = float(v.finite(np.asarray(center, dtype=np.float64), "HeadingSector.center",
                                     TaskDefinitionError))
        if not 0.0 < half_width < np.pi:
            raise TaskDefinitionError("HeadingSector.half_width", "an angle in (0, π) rad", repr(half_width))
        self.half_width = float(half_width)
        self.robots = None if robots is None else np.asarray(robots, dtype=np.intp)
        self.centres: FloatArray | None = None

    @classmethod
    def from_spec(cls, spec: HeadingSectorSpec, ctx: TaskContext) -> HeadingSector:
        robots = None
        if spec.robots is not None:     # team indices → rows of the working robots (failed ones drop out)
            robots = [int(k) for k in np.flatnonzero(np.isin(ctx.active, spec.robots))]
        return cls(np.deg2rad(spec.center_deg), np.deg2rad(spec.half_width_deg), robots, spec.gain,
                   spec.activation, spec.name)

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[HeadingSector, FloatArray]:
        """Robots at random headings inside, on and beyond the sector, away from its far side
        where the wrap is (contract tests)."""
        n = int(rng.integers(1, 7))
        center = float(rng.uniform(-np.pi, np.pi))
        task = cls(center, float(rng.uniform(0.3, 1.5)), None if rng.integers(0, 2) else [0],
                   float(rng.uniform(0.2, 2.0)))
        theta = center + rng.uniform(-2.5, 2.5, n)
        c = rng.uniform(-1, 1, (n, 2))
        task.observe_poses(np.c_[c, theta])
        ell = rng.uniform(0.01, 0.05, n)
        return task, c + ell[:, None] * np.c_[np.cos(theta), np.sin(theta)]

    def observe_poses(self, poses: FloatArray) -> None:
        self.centres = np.asarray(poses, dtype=np.float64)[:, :2].copy()

    def _arms(self, p: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
        """The rows' robots and their arms ``r = p_i − c_i`` (k, 2)."""
        if self.centres is None or len(self.centres) != len(p):
            raise ArgumentError("HeadingSector.centres", f"the axle centres of the {len(p)} robots "
                                "(observe_poses) before the task is evaluated",
                                "none" if self.centres is None else f"{len(self.centres)} robots")
        rows = np.arange(len(p)) if self.robots is None else self.robots[self.robots < len(p)]
        return rows, p[rows] - self.centres[rows]

    def sigma(self, p: FloatArray) -> FloatArray:
        _, r = self._arms(p)
        return np.asarray(np.angle(np.exp(1j * (np.arctan2(r[:, 1], r[:, 0]) - self.center))))

    def jacobian(self, p: FloatArray) -> FloatArray:
        rows, r = self._arms(p)
        J = np.zeros((len(rows), 2 * len(p)))
        rr = np.maximum(np.einsum("kc,kc->k", r, r), 1e-24)
        k = np.arange(len(rows))
        J[k, 2 * rows] = -r[:, 1] / rr
        J[k, 2 * rows + 1] = r[:, 0] / rr
        return J

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        return np.array([-self.half_width]), np.array([self.half_width])
