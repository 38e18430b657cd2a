"""Flocking (Antonelli, Arrichiello, Chiaverini, Swarm Intell. 2010): per-robot tasks on what robots sense.

Separation is the obstacle task with ``avoid_robots`` (each robot keeps ``d`` from every robot it
senses). The two tasks here are written per robot, each on that robot's own coordinates only, with
what it senses of its neighbours entering as measured data (not as variables it controls), so
each robot's rows and velocity use only its own position and the robots within
``sensing_radius`` of it — eq. (6) over these block-diagonal tasks is the same computed robot by
robot:

* :class:`Cohesion` (``cohesion``, set-based): ``sigma_c,i = ‖p_i − c_i‖`` (m), the distance to the
  centroid ``c_i`` of robot i's neighbours, kept ``≤ max_distance``; ``J_c,i = u_iᵀ`` in robot i's
  columns (``u_i = (p_i − c_i)/‖p_i − c_i‖``). A robot that strays from its local flock is pulled
  back, and only then. A robot with no neighbour has no row.
* :class:`Migration` (``migration``): ``sigma_m,i = p_i`` (m), desired the rendez-vous point ``r(t)``
  (fixed or a ``trajectory``) with its rate as feed-forward; ``J_m = I``. All robots cannot stand on
  one point, so a robot counts as arrived within ``arrival_radius`` of it: its logged error is
  ``max(0, ‖r − p_i‖ − arrival_radius)``.

The neighbour sets are discrete choices frozen at the point of evaluation (:meth:`Cohesion.frozen`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, model_validator

from .. import _kernels
from .. import _validate as v
from ..errors import TaskDefinitionError
from ..linalg import Damping
from ..registry import register_task
from ..spec import XY, Positive, TaskSpecBase, exactly_one
from ..trajectories import TrajectorySpec
from .base import ActiveObstacle, Target, Task, TaskContext
from .set_based import Activation, SetBasedSpec, SetBasedTask

FloatArray = NDArray[np.float64]


def local_centroids(p: FloatArray, radius: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Centroid (n, 2) of each robot's neighbours within ``radius`` (itself excluded), and which
    robots have any."""
    n = len(p)
    pairs = _kernels.close_pairs(v.kernel_array(p), radius)
    total = np.zeros((n, 2))
    count = np.zeros(n)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        np.add.at(total, i, p[j])
        np.add.at(total, j, p[i])
        np.add.at(count, i, 1.0)
        np.add.at(count, j, 1.0)
    has = count > 0
    c = np.where(has[:, None], total / np.maximum(count, 1.0)[:, None], p)
    return c, has


class CohesionSpec(SetBasedSpec):
    """The cohesion task of flocking in a mission file."""

    unique: ClassVar[bool] = True

    sensing_radius: Positive = Field(
        description="A robot's neighbours are the robots within this distance, m.")
    max_distance: Positive = Field(description="Largest distance from the neighbours' centroid, m.")


@register_task
class Cohesion(SetBasedTask):
    """Each robot within ``max_distance`` of its neighbours' centroid (module docstring)."""

    kind = "cohesion"
    Spec = CohesionSpec

    def __init__(self, sensing_radius: float, max_distance: float, gain: float = 1.0,
                 activation: Activation = "advancing", name: str | None = None) -> None:
        super().__init__(gain, activation, name)
        self.sensing_radius = v.positive_scalar(sensing_radius, "Cohesion.sensing_radius",
                                                TaskDefinitionError)
        self.max_distance = v.positive_scalar(max_distance, "Cohesion.max_distance", TaskDefinitionError)

    @classmethod
    def from_spec(cls, spec: CohesionSpec, ctx: TaskContext) -> Cohesion:
        return cls(spec.sensing_radius, spec.max_distance, spec.gain, spec.activation, spec.name)

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[Cohesion, FloatArray]:
        n = int(rng.integers(2, 12))
        return cls(rng.uniform(0.4, 1.5), rng.uniform(0.05, 0.4), rng.uniform(0.2, 2.0)), \
            rng.uniform(-1, 1, (n, 2))

    def _rows(self, p: FloatArray, c: FloatArray, has: NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
        d = p - c
        r = np.hypot(d[:, 0], d[:, 1])
        live = has & (r > 1e-12)
        u = np.where(live[:, None], d / np.where(live, r, 1.0)[:, None], 0.0)
        return np.where(live, r, 0.0), u

    def sigma(self, p: FloatArray) -> FloatArray:
        return self._rows(p, *local_centroids(p, self.sensing_radius))[0]

    def frozen(self, p0: FloatArray) -> Callable[[FloatArray], FloatArray]:
        c, has = local_centroids(p0, self.sensing_radius)
        return lambda p: self._rows(p, c, has)[0]

    def jacobian(self, p: FloatArray) -> FloatArray:
        n = len(p)
        _, u = self._rows(p, *local_centroids(p, self.sensing_radius))
        J = np.zeros((n, n, 2))
        J[np.arange(n), np.arange(n)] = u
        return J.reshape(n, 2 * n)

    def bounds(self, p: FloatArray, t: float) -> tuple[FloatArray, FloatArray]:
        return np.array([-np.inf]), np.array([self.max_distance])


class MigrationSpec(TaskSpecBase):
    """The migration task of flocking in a mission file: every robot towards a rendez-vous point."""

    unique: ClassVar[bool] = True

    target: XY | None = Field(None, description="A fixed rendez-vous point, m.")
    trajectory: TrajectorySpec | None = Field(None, description="A moving rendez-vous point.")
    arrival_radius: Positive = Field(description="A robot this close to the point has arrived, m.")
    gain: Positive = Field(1.0, description="λ_m, 1/s.")

    @model_validator(mode="after")
    def _one(self) -> MigrationSpec:
        exactly_one(self, ("target", "trajectory"))
        return self


@register_task
class Migration(Task):
    """Every robot towards the rendez-vous point ``r(t)`` (module docstring)."""

    kind = "migration"
    Spec = MigrationSpec

    def __init__(self, target: ArrayLike | Callable[[float], ArrayLike], arrival_radius: float,
                 gain: float = 1.0, target_rate: Callable[[float], ArrayLike] | None = None,
                 name: str | None = None) -> None:
        super().__init__(gain=v.positive_scalar(gain, "Migration.gain", TaskDefinitionError), name=name)
        self._point = Target(target, target_rate, "Migration.target", shape=(2,))
        self.arrival_radius = v.positive_scalar(arrival_radius, "Migration.arrival_radius",
                                                TaskDefinitionError)

    @classmethod
    def from_spec(cls, spec: MigrationSpec, ctx: TaskContext) -> Migration:
        if spec.trajectory is not None:
            r, rate = spec.trajectory.reference()
            return cls(r, spec.arrival_radius, spec.gain, rate, spec.name)
        return cls(spec.target or (0.0, 0.0), spec.arrival_radius, spec.gain, name=spec.name)

    @classmethod
    def example(cls, rng: np.random.Generator) -> tuple[Migration, FloatArray]:
        n = int(rng.integers(1, 10))
        c, w = rng.uniform(-1, 1, 2), rng.uniform(0.1, 1.0)
        return (cls(lambda t: c + [np.cos(w * t), np.sin(w * t)], 0.3, rng.uniform(0.2, 2.0)),
                rng.uniform(-1, 1, (n, 2)))

    def sigma(self, p: FloatArray) -> FloatArray:
        return np.asarray(p, dtype=np.float64).reshape(-1).copy()

    def jacobian(self, p: FloatArray) -> FloatArray:
        return np.eye(2 * len(p))

    def sigma_tilde(self, p: FloatArray, t: float = 0.0) -> FloatArray:
        return np.asarray((self._point(t).sigma_d[None, :] - p).reshape(-1))

    def _scaled_error(self, p: FloatArray, t: float, m: int) -> tuple[FloatArray, FloatArray]:
        r, rate = self._point(t)
        err = np.asarray((r[None, :] - p).reshape(-1))
        return np.tile(rate, len(p)) + self.Lambda * err, err

    def velocity(self, p: FloatArray, t: float = 0.0, damping: Damping | None = None) -> FloatArray:
        rhs, _ = self._scaled_error(p, t, 2 * len(p))
        if damping is not None:      # J = I: every singular value is 1
            rhs = rhs * damping.factor(1.0)
        return rhs

    def project(self, p: FloatArray, w: FloatArray) -> FloatArray:
        return np.zeros_like(w)

    def rank(self, p: FloatArray) -> int:
        return 2 * len(p)

    def robot_errors(self, sigma_tilde: FloatArray, active: tuple[ActiveObstacle, ...],
                     n: int) -> FloatArray:
        """Distance beyond the arrival radius of each robot, m."""
        dist = np.hypot(sigma_tilde[0::2], sigma_tilde[1::2])
        return np.asarray(np.maximum(dist - self.arrival_radius, 0.0))

    def log_values(self, t: float) -> dict[str, float]:
        r = self._point(t).sigma_d
        return {"target_x": float(r[0]), "target_y": float(r[1])}
