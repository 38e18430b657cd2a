"""The point robot: a single integrator, p_{k+1} = p_k + dt·v_k (explicit Euler, the discrete CLIK)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import Field

from .. import _kernels
from .. import _validate as val
from ..registry import register_robot
from ..spec import NonNegative, Positive, Strict
from .base import HEADING, POINT, Command, FloatArray, KernelModel, RobotModel


class PointOverrides(Strict):
    """Overrides of the point robot's parameters (unset: the default)."""

    body_radius: NonNegative | None = Field(None, description="Body radius, m.")
    max_speed: Positive | None = Field(None, description="Speed limit, m/s.")


@register_robot
@dataclass(frozen=True)
class PointRobot(RobotModel):
    """A holonomic point of radius ``body_radius`` (m), speed limited to ``max_speed`` (m/s).

    Its heading stays constant. With the physics step equal to the control period, a run is exactly
    the discrete-time CLIK of eq. (4): ``p_{k+1} = p_k + T v_d,k``.
    """

    body_radius: float = 0.04
    max_speed: float = np.inf
    kind = "point"
    Spec = PointOverrides

    @classmethod
    def from_spec(cls, spec: PointOverrides) -> PointRobot:
        return cls(**spec.model_dump(exclude_none=True))

    def __post_init__(self) -> None:
        val.positive_scalar(self.body_radius, "point.body_radius", allow_zero=True)
        if self.max_speed != np.inf:
            val.positive_scalar(self.max_speed, "point.max_speed")

    def control_points(self, poses: FloatArray) -> FloatArray:
        return poses[:, :2]

    def command(self, poses: FloatArray, u: FloatArray) -> Command:
        speed = np.hypot(u[:, 0], u[:, 1])
        sat = speed > self.max_speed
        scale = np.where(sat, self.max_speed / np.where(sat, speed, 1.0), 1.0)
        vel = u * scale[:, None]
        return Command(vel, np.hypot(vel[:, 0], vel[:, 1]), np.zeros(len(u)), None, sat,
                       np.zeros(len(u), dtype=bool))

    def take(self, commands: FloatArray) -> Command:
        """[vx, vy] (n, 2), m/s, as the robots take them: within the top speed (to rounding, so that a
        command this model made comes back the same)."""
        speed = np.hypot(commands[:, 0], commands[:, 1])
        over = speed > self.max_speed * (1.0 + 1e-12)
        if not over.any():
            return Command(commands.copy(), speed, np.zeros(len(speed)), None, over,
                           np.zeros(len(speed), dtype=bool))
        return self.command(np.zeros((len(speed), 3)), commands)

    def kernel_model(self) -> KernelModel:
        return KernelModel(HEADING, 0.0, 0.0, self.max_speed, np.inf, 0.0, 0.0, 0.0, 0.0, POINT)

    def integrate(self, poses: FloatArray, actuators: FloatArray, state: FloatArray,
                  dt: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        out, speed = _kernels.point_paths(val.kernel_array(poses),
                                          val.kernel_array(actuators), float(dt))
        return out, speed, np.zeros_like(speed), actuators[-1].copy()
