"""The simulated world: true poses integrated at the physics step, noisy pose measurements, held commands.

:class:`SimulatedRobots` is both the :class:`~nsbcontrol.robotio.RobotIO` and the
:class:`~nsbcontrol.robotio.Clock` of a simulation: waiting for the next control time integrates the
physics up to it, so the loop driver runs simulations and live runs alike.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotIOError
from ..mission.schema import Mission
from ..robotio import Clock, PoseSample, RobotIO, Trajectory
from ..robots import Command, RobotModel, wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _measure(poses: FloatArray, mission: Mission, rng: np.random.Generator) -> FloatArray:
    noise = mission.sensing.noise
    if noise.kind == "none":
        return poses.copy()
    scale = np.array([noise.position, noise.position, np.deg2rad(noise.heading_deg)])
    if noise.kind == "uniform":
        draw = rng.uniform(-1.0, 1.0, poses.shape)
    else:
        draw = rng.standard_normal(poses.shape)
    out: FloatArray = poses + draw * scale
    out[:, 2] = wrap_angle(out[:, 2])
    return out


class SimulatedRobots(RobotIO, Clock):
    """The simulated world: true poses integrated at the physics step, the newest pose measurement
    (with noise) as input, each command held for a control period after the latency; its clock is
    simulated time (ticks of the physics step)."""

    def __init__(self, mission: Mission, model: RobotModel, poses: FloatArray,
                 noise_rng: np.random.Generator) -> None:
        tm = mission.timing
        self.mission, self.model, self.rng = mission, model, noise_rng
        self.n = len(poses)
        self.dt = tm.physics_step
        self.per_control = round(tm.control_period / self.dt)
        self.per_measure = round(tm.measurement_period / self.dt)
        self.latency = round(tm.command_latency / self.dt)
        self.total = round(mission.duration / self.dt)
        self.tick = 0
        self.true = poses
        self.measured = _measure(poses, mission, noise_rng)
        self.measured_tick = 0
        self.actuators = model.stop(self.n).actuators
        self.pending = self.actuators
        self.state = model.initial_state(self.n)
        self._trajectory: Trajectory | None = None

    def poses(self) -> PoseSample:
        age = (self.tick - self.measured_tick) * self.dt
        return PoseSample(self.measured, np.full(self.n, self.measured_tick * self.dt), np.full(self.n, age))

    def send(self, command: Command, robots: IntArray | None = None) -> None:
        if robots is None:
            self.pending = command.actuators
        else:
            self.pending = self.pending.copy()
            self.pending[robots] = command.actuators[robots]

    def stop(self, robots: IntArray | None = None,
             suspect: frozenset[int] = frozenset()) -> list[RobotIOError]:
        zero = self.model.stop(self.n).actuators
        if robots is None:
            self.pending = zero
        else:
            self.pending = self.pending.copy()
            self.pending[robots] = zero[robots]
        return []

    def truth(self) -> FloatArray:
        return self.true

    def trajectory(self) -> Trajectory | None:
        out, self._trajectory = self._trajectory, None
        return out

    # -- the clock: simulated time ---------------------------------------------------------------
    @property
    def now(self) -> float:
        return self.tick * self.dt

    def start(self) -> None:
        """Time zero is the start of the simulation (nothing to do)."""

    def wait_until(self, t: float) -> bool:
        """Integrate control periods until simulated time reaches ``t`` (or the mission ends)."""
        target = min(round(t / self.dt), self.total)
        t0, parts = self.now, []
        while self.tick < target:
            parts.append(self.advance()[:, :, :2])
        if parts:
            self._trajectory = Trajectory(t0, self.dt, np.concatenate(parts))
        return True

    def _integrate(self, block: FloatArray) -> FloatArray:
        """The true poses (S, n, 3) at the end of each physics step of ``block`` (S, n, 2), the
        actuators commanded at each: the robot model's kinematics."""
        traj, _, _, self.state = self.model.integrate(self.true, block, self.state, self.dt)
        return traj

    def advance(self) -> FloatArray:
        """Integrate one control period (or what is left of the mission); returns the true poses
        at every physics step (S, n, 3)."""
        k0, n = self.tick, self.n
        S = min(self.per_control, self.total - k0)
        block = np.empty((S, n, 2))
        block[: min(self.latency, S)] = self.actuators
        block[min(self.latency, S):] = self.pending
        self.actuators = self.pending
        traj = self._integrate(block)
        last = (k0 + S) // self.per_measure * self.per_measure   # the newest measurement this period
        if last > k0:
            self.measured = _measure(traj[last - k0 - 1], self.mission, self.rng)
            self.measured_tick = last
        self.true = traj[-1]
        self.tick = k0 + S
        return traj
