"""Robot models: point (single integrator), unicycle (differential drive) and the Khepera II preset."""

from .base import Command, KernelModel, RobotModel, kernel_model, wrap_angle
from .khepera2 import khepera2
from .point import PointRobot
from .unicycle import Unicycle

__all__ = ["Command", "KernelModel", "PointRobot", "RobotModel", "Unicycle", "kernel_model", "khepera2",
           "wrap_angle"]
