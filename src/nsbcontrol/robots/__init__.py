"""Robot models: point (single integrator), unicycle (differential drive) and the Khepera II preset."""

from ..errors import NSBError
from .base import Command, KernelModel, RobotModel, kernel_model, wrap_angle
from .khepera2 import khepera2
from .point import PointRobot
from .unicycle import Unicycle

__all__ = ["Command", "KernelModel", "PointRobot", "RobotModel", "Unicycle", "drive", "kernel_model",
           "khepera2", "wrap_angle"]


def drive(model: RobotModel) -> float | None:
    """How ``model``'s robots are built as rigid bodies (``world: mujoco``): the wheel base (m) of a
    differential drive (its actuators are wheel speeds), None for a holonomic base (the point
    model's velocities); NSBError for a model that is neither."""
    if isinstance(model, PointRobot):
        return None
    wheel_base = getattr(model, "wheel_base", None)
    if wheel_base is None:
        raise NSBError(f"the {model.kind!r} robot model is neither a differential drive nor the point "
                       "model, the two that world: mujoco builds (pick world: kinematic)")
    return float(wheel_base)
