"""The robot-model contract: from NSB point velocities to actuator commands, and exact integration."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Command:
    """What a model sends to its robots for one control period (all arrays (n,) or (n, 2)).

    ``actuators`` (n, 2) is what the plant integrates: wheel speeds [left, right] (m/s) for a
    differential drive, the velocity [vx, vy] (m/s) for a point robot. ``v`` (m/s) and ``omega``
    (rad/s) are the body velocities those actuators give; ``units`` (n, 2) the integer wheel
    commands where the robot takes them (Khepera II SerCom), else None; ``saturated_v`` and
    ``saturated_omega`` (n,) flag the robots whose request was limited.
    """

    actuators: FloatArray
    v: FloatArray
    omega: FloatArray
    units: NDArray[np.int64] | None
    saturated_v: NDArray[np.bool_]
    saturated_omega: NDArray[np.bool_]


#: Heading controllers of :attr:`KernelModel.controller`.
HEADING, POINT_AHEAD, ROBOTARIUM = 0, 1, 2
#: Robot kinds of :attr:`KernelModel.kind`: a differential drive, a holonomic point.
UNICYCLE, POINT = 0, 1


class KernelModel(NamedTuple):
    """A robot model as the compiled simulator reads it: what :meth:`RobotModel.command`,
    :meth:`~RobotModel.integrate` and :meth:`~RobotModel.slowed` compute, as numbers (floats, so
    that the kernels take one record type; codes as above).

    ``controller`` and ``gain`` (1/s), ``look_ahead`` (m) the heading controller's; ``max_speed``
    (m/s) and ``max_turn`` (rad/s) the limits, ``clips`` 1 to clip each, 0 to scale both (not
    ``clip``: a record read in Python would give its ``clip`` method);
    ``wheel_base`` (m); ``unit`` (m/s) and ``max_units`` the wheel units (0 for none); ``kind``."""

    controller: float
    gain: float
    look_ahead: float
    max_speed: float
    max_turn: float
    clips: float
    wheel_base: float
    unit: float
    max_units: float
    kind: float


def kernel_model(model: RobotModel) -> KernelModel | None:
    """``model``'s compiled form, trusted only when the class that gives it also defines the
    ``command`` and ``integrate`` it stands for (a subclass that changes either loses it)."""
    for base in type(model).__mro__:
        if "kernel_model" in base.__dict__:
            if "command" in base.__dict__ and "integrate" in base.__dict__:
                record = model.kernel_model()
                return None if record is None else KernelModel(*(float(x) for x in record))
            return None
    return None


class RobotModel(ABC):
    """A robot kind: poses are (n, 3) arrays ``[x, y, theta]`` (m, m, rad, REP 103)."""

    #: Name in mission files.
    kind: str = "robot"
    #: Radius of the body, m (contacts and clearances are measured from it).
    body_radius: float = 0.0

    @abstractmethod
    def control_points(self, poses: FloatArray) -> FloatArray:
        """The points (n, 2) the NSB controller steers (the centre, or a point ahead)."""

    @abstractmethod
    def command(self, poses: FloatArray, u: FloatArray) -> Command:
        """Turn desired point velocities ``u`` (n, 2) into actuator commands at ``poses``."""

    def kernel_model(self) -> KernelModel | None:
        """The model as the compiled simulator runs it, or None (default: the Python loop runs it)."""
        return None

    def take(self, commands: FloatArray) -> Command:
        """The robots' command from a loop's ``commands`` (n, 2) in the model's own terms (what
        :meth:`nsbcontrol.Controller.commands` returns): as the robots take them, within their limits.
        A model whose robots take no such command raises."""
        from ..errors import ArgumentError

        raise ArgumentError(f"{type(self).__name__}.take", "a robot model that takes commands from a loop",
                            type(self).__name__)

    def stop(self, n: int) -> Command:
        """The all-zero command (robots stopped)."""
        z = np.zeros(n)
        f = np.zeros(n, dtype=bool)
        units = np.zeros((n, 2), dtype=np.int64) if self.has_units else None
        return Command(np.zeros((n, 2)), z, z.copy(), units, f, f.copy())

    has_units: bool = False

    @abstractmethod
    def integrate(self, poses: FloatArray, actuators: FloatArray, state: FloatArray,
                  dt: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Integrate S physics steps of length ``dt`` (s).

        ``actuators`` (S, n, 2) are the commanded actuator values during each step, ``state``
        (n, 2) the actuators' actual values at the start (for models with a lag). Returns the poses
        after each step (S, n, 3), the body speeds v (S, n) and omega (S, n) during each step, and
        the actuator state at the end (n, 2).
        """

    def advance(self, poses: FloatArray, running: Command | None, age: float) -> FloatArray:
        """The poses (n, 3) ``age`` s after ``poses`` were measured, moved on by the ``running``
        command (unchanged without one): where the robots are when the next command takes effect."""
        if running is None or age <= 0.0:
            return poses
        K = 4
        block = np.broadcast_to(running.actuators, (K,) + running.actuators.shape).copy()
        moved: FloatArray = self.integrate(poses, block, running.actuators.copy(), age / K)[0][-1]
        return moved

    def slowed(self, cmd: Command, factor: FloatArray) -> Command:
        """``cmd`` with each robot's linear speed scaled by ``factor`` (n,) and its turn rate kept
        (a point robot: its velocity scaled), as the robots would take it."""
        act = cmd.actuators * factor[:, None]
        return Command(act, cmd.v * factor, cmd.omega.copy(), cmd.units, cmd.saturated_v, cmd.saturated_omega)

    def initial_state(self, n: int) -> FloatArray:
        return np.zeros((n, 2))


def wrap_angle(a: FloatArray) -> FloatArray:
    """Angles wrapped to [−π, π)."""
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)
