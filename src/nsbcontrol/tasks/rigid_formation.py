"""The rigid-formation task of section III-B: hold given offsets from the barycenter."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from .. import _kernels, formations
from .. import _validate as v
from ..errors import ArgumentError, TaskDefinitionError
from ..linalg import Damping, mean_rows
from ..registry import register_task
from ..spec import XY, FieldIssue, Finite, Gain, Loc, Positive, Strict, TaskSpecBase, exactly_one
from ..trajectories import Heading
from .base import ActiveObstacle, Desired, FoldOp, Level, Task, TaskContext

FloatArray = NDArray[np.float64]


# -- formation shapes in mission files -------------------------------------------------------------
class LineShape(Strict):
    spacing: Positive = Field(description="Distance between neighbours, m.")
    angle_deg: Finite = Field(0.0, description="Direction of the line from the x axis, deg (CCW).")


class PolygonShape(Strict):
    radius: Positive | None = Field(None, description="Circumradius, m.")
    side: Positive | None = Field(None, description="Neighbour distance, m.")
    angle_deg: Finite = Field(0.0, description="Angle of robot 0 from the x axis, deg.")

    @model_validator(mode="after")
    def _one(self) -> PolygonShape:
        exactly_one(self, ("radius", "side"))
        return self


class GridShape(Strict):
    columns: Annotated[int, Field(strict=True, ge=1)] = Field(description="Robots per row.")
    spacing: Positive = Field(description="Distance between neighbours, m.")
    angle_deg: Finite = Field(0.0, description="Rotation of the grid, deg.")


class ShapeSpec(Strict):
    """A formation shape: exactly one key. Offsets are in the barycenter frame."""

    line: LineShape | None = Field(None, description="Robots on a line (the paper's shape).")
    polygon: PolygonShape | None = Field(None, description="A regular polygon (circle).")
    grid: GridShape | None = Field(None, description="Rows of robots.")
    offsets: list[XY] | None = Field(None, description="Explicit offsets, one [x, y] per robot, m.")

    @model_validator(mode="after")
    def _one(self) -> ShapeSpec:
        exactly_one(self, ("line", "polygon", "grid", "offsets"))
        return self

    def check_team(self, n: int) -> None:
        if self.offsets is not None and len(self.offsets) != n:
            raise FieldIssue(("offsets",), f"{len(self.offsets)} rows for {n} robots")

    def offsets_for(self, n: int) -> FloatArray:
        """Offsets (n, 2) of this shape for n robots (angles converted from degrees here)."""
        if self.line is not None:
            return formations.line(n, self.line.spacing, np.deg2rad(self.line.angle_deg))
        if self.polygon is not None:
            return formations.polygon(n, radius=self.polygon.radius, side=self.polygon.side,
                                      angle=np.deg2rad(self.polygon.angle_deg))
        if self.grid is not None:
            return formations.grid(n, self.grid.columns, self.grid.spacing,
                                   np.deg2rad(self.grid.angle_deg))
        if self.offsets is None:   # the exactly-one rule of the model guarantees one key
            raise TaskDefinitionError("shape", "one of line, polygon, grid, offsets", "none")
        return formations.explicit(self.offsets)


class RigidFormationSpec(TaskSpecBase):
    """The rigid-formation task in a mission file (section III-B)."""

    unique: ClassVar[bool] = True

    shape: ShapeSpec = Field(description="The formation, relative to the barycenter.")
    gain: Gain = Field(1.0, description="Λ_f: scalar or 2n entries (interleaved), 1/s.")
    rotation_rate_deg: Finite = Field(
        0.0, description="Spin of the shape about the barycenter, deg/s (CCW; its rate is the "
                         "feed-forward σ̇_f,d).")
    align_with_path: bool = Field(
        False, description="Turn the shape with the barycenter's moving target: the offsets' x axis "
                           "points where the target goes, its turn rate the feed-forward σ̇_f,d "
                           "(needs a barycenter trajectory or waypoints).")

    assign: Literal["fixed", "optimal"] = Field(
        "fixed", description="fixed: robot i takes slot i (formation events permute them); optimal: "
                             "at the start of every phase the robots take the slots of least total "
                             "straight distance (the Hungarian method), so no two straight ways cross.")

    def formation(self) -> ShapeSpec:
        return self.shape

    def assignment(self) -> str:
        return self.assign

    @model_validator(mode="after")
    def _one_orientation(self) -> RigidFormationSpec:
        if self.align_with_path and self.rotation_rate_deg:
            raise FieldIssue(("align_with_path",), "give align_with_path or rotation_rate_deg, not both")
        return self

    def check_mission(self, mission: Any, loc: Loc) -> None:
        """Slots assigned by distance take no permutation, and a decentralized team has no one to
        assign them; a formation aligned with the path needs a moving barycenter target, from the
        start and after every event that changes it."""
        if self.assign == "optimal":
            for k, ev in enumerate(mission.events):
                if ev.formation is not None and ev.formation.permute is not None:
                    raise FieldIssue(("events", k, "formation", "permute"),
                                     f"no permutation: tasks[{loc[1]}].{loc[2]}.assign is optimal, so "
                                     "the robots take the nearest slots at every phase (set assign: "
                                     "fixed to permute them)")
            if mission.controller.decentralized is not None:
                raise FieldIssue((*loc, "assign"), "fixed in a decentralized mission (no robot knows "
                                 "every other's position to assign the slots)")
        if not self.align_with_path:
            return
        bary = next((t for t in mission.tasks if t.kind == "barycenter"), None)
        why = ("the formation faces along the barycenter's path: give the barycenter a trajectory "
               "or waypoints")
        if bary is None or bary.spec.path() is None:
            raise FieldIssue((*loc, "align_with_path"), why)
        for k, ev in enumerate(mission.events):
            if ev.barycenter is not None and ev.barycenter.target is not None:
                raise FieldIssue(("events", k, "barycenter", "target"), f"a fixed target; {why}")
            if ev.change is not None and ev.change.task == bary.name and \
                    mission.changed_spec(k, ev.change).path() is None:
                raise FieldIssue(("events", k, "change", "set"), f"a fixed target; {why}")

    def check_team(self, n: int) -> None:
        try:
            self.shape.check_team(n)
        except FieldIssue as issue:
            raise FieldIssue(("shape", *issue.loc), str(issue)) from None
        if isinstance(self.gain, list) and len(self.gain) != 2 * n:
            raise FieldIssue(("gain",), f"{len(self.gain)} entries; expected one number or {2 * n} "
                                        "(2 per robot)")


@register_task
class RigidFormation(Task):
    """Rigid formation relative to the barycenter, section III-B.

    ``sigma_f = [p_1 − p_b; …; p_n − p_b]`` (2n,) in m, with ``p_b`` the barycenter;
    ``J_f = A ⊗ I₂`` (2n, 2n), ``A = I_n − 1/n`` (eq. 8).

    Eq. (7) writes ``J_f = blockdiag(A, A)`` for coordinates ordered all-x-then-all-y; we stack
    positions interleaved ``[x1, y1, …]`` (as ``J_b`` of section III-A does), where the same matrix is
    ``A ⊗ I₂``. ``J_f`` is a symmetric orthogonal projector of rank 2n − 2 (it cannot move the
    barycenter), so ``J_f J_fᵀ`` is singular and eq. (3) does not apply; ``J_f⁺ = J_f`` and
    ``N_f = I − J_f`` (which keeps only the mean of a velocity field) are used in closed form.

    Args:
        offsets: (n, 2) desired positions in the barycenter frame, m (``sigma_f,d``). They are
            shifted to zero mean, since ``sigma_f`` always has zero mean.
        gain: ``Lambda_f``: scalar or 2n entries (interleaved), 1/s (the paper: I₁₀).
        rotation_rate: ω (rad/s): the shape spins about the barycenter, ``σ_f,d(t) = R(ω t) o``,
            with its rate ``ω S R(ω t) o`` as feed-forward (S the 90° rotation), so a spinning
            formation is held without lag.
        orientation: instead of a constant spin, ``t ↦ (φ, φ̇)``: ``σ_f,d(t) = R(φ(t)) o`` with
            rate ``φ̇ S R(φ) o`` — e.g. the heading of the barycenter's path
            (:meth:`~nsbcontrol.trajectories.TrajectorySpec.heading`), so the shape faces where it goes.
    """

    kind = "rigid_formation"
    Spec = RigidFormationSpec

    @classmethod
    def from_spec(cls, spec: RigidFormationSpec, ctx: TaskContext) -> RigidFormation:
        """Offsets from the context (the slots of the working robots), else from the shape."""
        gain = spec.gain
        if isinstance(gain, list):      # 2 entries per robot of the whole team: keep the working ones
            gain = list(np.asarray(gain).reshape(-1, 2)[ctx.active].reshape(-1))
        offsets = (ctx.formation_offsets if ctx.formation_offsets is not None
                   else spec.shape.offsets_for(ctx.n))
        orientation = None
        if spec.align_with_path:
            if ctx.path_heading is None:    # the mission's check_mission rules this out
                raise TaskDefinitionError("rigid_formation.align_with_path",
                                          "a barycenter task with a moving target", "a fixed target")
            orientation = ctx.path_heading
        return cls(offsets, gain, name=spec.name, rotation_rate=float(np.deg2rad(spec.rotation_rate_deg)),
                   orientation=orientation)

    def __init__(self, offsets: ArrayLike, gain: ArrayLike = 1.0, name: str | None = None,
                 rotation_rate: float = 0.0, orientation: Heading | None = None) -> None:
        super().__init__(gain=gain, name=name)
        self.rotation_rate = float(rotation_rate)
        if orientation is not None and self.rotation_rate:
            raise TaskDefinitionError("RigidFormation.orientation", "an orientation or a rotation rate, "
                                      "not both", f"rotation_rate={rotation_rate!r}")
        w = self.rotation_rate
        self.orientation: Heading | None = orientation if orientation is not None else (
            (lambda t: (w * t, w)) if w else None)
        off = v.as_float_array(offsets, "RigidFormation.offsets", TaskDefinitionError)
        if off.ndim != 2 or off.shape[1] != 2 or off.shape[0] < 1:
            raise TaskDefinitionError("RigidFormation.offsets",
                                      "an array of shape (n, 2), one [x, y] offset per robot",
                                      v.describe(off))
        v.finite(off, "RigidFormation.offsets", TaskDefinitionError)
        if isinstance(self.Lambda, np.ndarray) and self.Lambda.shape != (2 * len(off),):
            raise TaskDefinitionError("RigidFormation.gain",
                                      f"a scalar or {2 * len(off)} entries (2 per robot)",
                                      f"{self.Lambda.size} entries")
        self.offsets = off - off.mean(axis=0)
        self.offsets.setflags(write=False)
        self._sigma_d = self.offsets.reshape(-1)
        self._sigma_d2 = self.offsets
        self._fold_offsets = np.array(self.offsets)     # writable: one kernel signature for all
        self._desired = Desired(self._sigma_d, np.zeros_like(self._sigma_d))
        self._scalar_gain = not isinstance(self.Lambda, np.ndarray)
        self._lambda2 = self.Lambda if self._scalar_gain else np.asarray(self.Lambda).reshape(-1, 2)
        self._plain_op = (FoldOp(_kernels.FOLD_FORMATION, (float(self._lambda2),), self._fold_offsets,
                                 fixed=True) if self._scalar_gain else None)

    @property
    def n(self) -> int:
        return len(self.offsets)

    def check(self, p: FloatArray) -> None:
        if len(p) != self.n:
            raise ArgumentError("positions", f"{self.n} robots (RigidFormation has {self.n} offsets)",
                                f"{len(p)} robots")

    def desired(self, t: float) -> Desired:
        if self.orientation is None:
            return self._desired
        sd2, rate2 = self._rotated(t)
        return Desired(sd2.reshape(-1), rate2.reshape(-1))

    def _rotated(self, t: float) -> tuple[FloatArray, FloatArray]:
        """``σ_f,d(t) = R(φ) o`` (n, 2) and its rate ``φ̇ S R(φ) o``, S the 90° rotation."""
        assert self.orientation is not None     # the callers' branch
        phi, rate = self.orientation(t)
        c, s = np.cos(phi), np.sin(phi)
        sd = self.offsets @ np.array([[c, s], [-s, c]])
        return sd, rate * np.c_[-sd[:, 1], sd[:, 0]]

    def sigma(self, p: FloatArray) -> FloatArray:
        return np.asarray((p - mean_rows(p)).reshape(-1))

    def jacobian(self, p: FloatArray) -> FloatArray:
        n = len(p)
        A = np.eye(n) - 1.0 / n
        return np.asarray(np.kron(A, np.eye(2)), dtype=np.float64)

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        n = len(p)
        if n == 1:
            return np.zeros(2)
        # e = sigma_f,d_dot + Lambda sigma_tilde; v = J_f e = e − mean(e). For a scalar Lambda e
        # already has zero mean (sigma_f,d, its rate and sigma_f all do), so the subtraction is skipped.
        e: FloatArray
        if self.orientation is not None:
            sd, rate = self._rotated(t)
            e = rate + (sd - (p - mean_rows(p))) * self._lambda2
        else:
            e = (self._sigma_d2 - (p - mean_rows(p))) * self._lambda2
        if not self._scalar_gain:
            e -= mean_rows(e)
        if damping is not None:
            e *= damping.factor(1.0)
        return e.reshape(-1)

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        w2 = w.reshape(-1, 2)
        out = np.empty_like(w2)
        out[:] = mean_rows(w2)
        flat: FloatArray = out.reshape(-1)
        return flat

    def level(self, p: FloatArray, t: float, w_below: FloatArray,
              damping: Damping | None = None) -> Level:
        out = self.velocity(p, t, damping)
        w2 = w_below.reshape(-1, 2)
        out.reshape(-1, 2)[:] += mean_rows(w2)
        return Level(self, out, lambda: self.details(p, t, damping))

    def rank(self, p: FloatArray) -> int:
        return 2 * len(p) - 2

    def fold_op(self, p: FloatArray, t: float, damping: Damping | None = None) -> FoldOp | None:
        if not self._scalar_gain:       # a gain per robot: the numpy level
            return None
        lam = float(self._lambda2)
        if self.orientation is not None:
            if lam == 0.0:
                return None
            # the fold's formation is w_i = g (o_i − (p_i − p̄)) + w̄ with g = λ f; a turning shape
            # adds its rate: f (σ̇_f,d + λ (σ_f,d − σ_f)) = g ((σ_f,d + σ̇_f,d / λ) − σ_f)
            sd, rate = self._rotated(t)
            return FoldOp(_kernels.FOLD_FORMATION,
                          (lam * (1.0 if damping is None else float(damping.factor(1.0))),),
                          np.ascontiguousarray(sd + rate / lam), sigma_d=sd)
        if damping is None:
            return self._plain_op       # the same op every step
        return FoldOp(_kernels.FOLD_FORMATION, (lam * float(damping.factor(1.0)),), self._fold_offsets)

    def robot_errors(self, sigma_tilde: FloatArray, active: tuple[ActiveObstacle, ...],
                     n: int) -> FloatArray:
        """‖σ̃_f,i‖ of every robot (Fig. 6 of the paper), m."""
        return np.asarray(np.linalg.norm(sigma_tilde.reshape(-1, 2), axis=1))
