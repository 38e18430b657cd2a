"""The control-rate log of a run: arrays in memory, one row per robot per control step in files."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..compose import CompositionResult
from ..robots import Command
from ..tasks import Barycenter, ObstacleAvoidance, RigidFormation

if TYPE_CHECKING:
    import pyarrow as pa

    from .controller import MissionController

FloatArray = NDArray[np.float64]

#: Schema metadata key of log.parquet: "true" if x, y, theta and true_* hold true poses (a
#: simulation), "false" if only the measured columns exist (a live run).
TRUTH_KEY = b"nsbcontrol.truth"


@dataclass
class Log:
    """Arrays indexed [control step, robot, ...]; errors measured on the controller's input
    (``formation_error``, ``barycenter_error``, ``obstacle_error`` — the largest σ̃_o = d − σ_o of
    the robot's active obstacle tasks, NaN when none is active) and on the true poses
    (``true_…``)."""

    t: FloatArray
    pose: FloatArray
    measured: FloatArray
    u: FloatArray
    v: FloatArray
    omega: FloatArray
    wheels: FloatArray
    units: NDArray[np.int64] | None
    saturated_v: NDArray[np.bool_]
    saturated_omega: NDArray[np.bool_]
    failed: NDArray[np.bool_]
    formation_error: FloatArray
    barycenter_error: FloatArray
    true_formation_error: FloatArray
    true_barycenter_error: FloatArray
    barycenter_target: FloatArray
    obstacle_error: FloatArray
    phase: NDArray[np.int64]
    active_obstacles: list[list[list[str]]]
    truth: bool = True
    """Whether ``pose`` and the ``true_…`` errors hold true poses (a simulation) or stay NaN (a
    live run: only measured poses exist)."""

    @classmethod
    def empty(cls, steps: int, n: int, with_units: bool, truth: bool = True) -> Log:
        nan = np.full((steps, n), np.nan)
        return cls(np.zeros(steps), np.full((steps, n, 3), np.nan), np.zeros((steps, n, 3)),
                   np.zeros((steps, n, 2)), np.zeros((steps, n)), np.zeros((steps, n)),
                   np.zeros((steps, n, 2)),
                   np.zeros((steps, n, 2), dtype=np.int64) if with_units else None,
                   np.zeros((steps, n), bool), np.zeros((steps, n), bool), np.zeros((steps, n), bool),
                   nan, np.full((steps, 2), np.nan), nan.copy(), np.full(steps, np.nan),
                   np.full((steps, 2), np.nan), nan.copy(), np.zeros(steps, dtype=np.int64),
                   [[[] for _ in range(n)] for _ in range(steps)], truth)

    def record(self, j: int, t: float, pose: FloatArray | None, measured: FloatArray, u: FloatArray,
               cmd: Command, failed: NDArray[np.bool_], result: CompositionResult | None,
               ctrl: MissionController, phase: int, true_points: FloatArray | None) -> None:
        self.t[j] = t
        if pose is not None:
            self.pose[j] = pose
        self.measured[j] = measured
        self.u[j] = u
        self.v[j] = np.where(failed, 0.0, cmd.v)
        self.omega[j] = np.where(failed, 0.0, cmd.omega)
        self.wheels[j] = np.where(failed[:, None], 0.0, cmd.actuators)
        if self.units is not None and cmd.units is not None:
            self.units[j] = np.where(failed[:, None], 0, cmd.units)
        self.saturated_v[j] = cmd.saturated_v & ~failed
        self.saturated_omega[j] = cmd.saturated_omega & ~failed
        self.failed[j] = failed
        self.phase[j] = phase
        if result is None:
            return
        act = ctrl.active
        d = None
        for lv, task in zip(result.levels, ctrl.stack(), strict=True):
            if isinstance(task, RigidFormation):
                self.formation_error[j, act] = np.linalg.norm(lv.sigma_tilde.reshape(-1, 2), axis=1)
                if true_points is not None:
                    true = task.sigma_tilde(true_points[act], t).reshape(-1, 2)
                    self.true_formation_error[j, act] = np.linalg.norm(true, axis=1)
            elif isinstance(task, Barycenter):
                self.barycenter_error[j] = lv.sigma_tilde
                self.barycenter_target[j] = task.desired(t).sigma_d
                if true_points is not None:
                    true_b = task.sigma_tilde(true_points[act], t)
                    self.true_barycenter_error[j] = float(np.linalg.norm(true_b))
            elif isinstance(task, ObstacleAvoidance):
                d = task.d
        for a in result.active_obstacles:
            robot = int(act[a.vehicle])
            self.active_obstacles[j][robot].append(
                f"{a.source}:{int(act[a.index]) if a.source == 'robot' else a.index}")
            if d is not None:
                self.obstacle_error[j, robot] = np.fmax(self.obstacle_error[j, robot], d - a.distance)

    def table(self, start: int = 0, stop: int | None = None) -> pa.Table:
        """One row per robot per control step (columns in SI units), steps ``start:stop``."""
        import pyarrow as pa

        if start != 0 or stop is not None:
            return self.rows(start, stop).table()
        J, n = self.v.shape
        cols: dict[str, Any] = {
            "t": np.repeat(self.t, n),
            "robot": np.tile(np.arange(n, dtype=np.int32), J),
            "phase": np.repeat(self.phase, n).astype(np.int32),
            "x": self.pose[..., 0].ravel(), "y": self.pose[..., 1].ravel(),
            "theta": self.pose[..., 2].ravel(),
            "x_measured": self.measured[..., 0].ravel(), "y_measured": self.measured[..., 1].ravel(),
            "theta_measured": self.measured[..., 2].ravel(),
            "u_x": self.u[..., 0].ravel(), "u_y": self.u[..., 1].ravel(),
            "v": self.v.ravel(), "omega": self.omega.ravel(),
            "wheel_left": self.wheels[..., 0].ravel(), "wheel_right": self.wheels[..., 1].ravel(),
        }
        if self.units is not None:
            cols["wheel_left_units"] = self.units[..., 0].ravel().astype(np.int32)
            cols["wheel_right_units"] = self.units[..., 1].ravel().astype(np.int32)
        cols.update({
            "saturated_v": self.saturated_v.ravel(), "saturated_omega": self.saturated_omega.ravel(),
            "failed": self.failed.ravel(),
            "formation_error": self.formation_error.ravel(),
            "barycenter_error_x": np.repeat(self.barycenter_error[:, 0], n),
            "barycenter_error_y": np.repeat(self.barycenter_error[:, 1], n),
            "true_formation_error": self.true_formation_error.ravel(),
            "true_barycenter_error": np.repeat(self.true_barycenter_error, n),
            "obstacle_error": self.obstacle_error.ravel(),
            "barycenter_target_x": np.repeat(self.barycenter_target[:, 0], n),
            "barycenter_target_y": np.repeat(self.barycenter_target[:, 1], n),
        })
        arrays = {k: pa.array(v, mask=np.isnan(v)) if v.dtype.kind == "f" else pa.array(v)
                  for k, v in cols.items()}            # NaN (no such task) is stored as null
        table = pa.table(arrays)
        flat = [items for row in self.active_obstacles for items in row]
        table = table.append_column("active_obstacles", pa.array(flat, type=pa.list_(pa.string())))
        # which pose columns hold true poses: x, y, theta and true_* are empty in a live run
        return table.replace_schema_metadata({TRUTH_KEY: "true" if self.truth else "false"})

    def rows(self, start: int = 0, stop: int | None = None) -> Log:
        """The log of the steps ``start:stop`` (views: for incremental writing, or a run cut short)."""
        rows = slice(start, stop)
        parts: dict[str, Any] = {k: v[rows] if isinstance(v, np.ndarray | list) else v
                                 for k, v in self.__dict__.items()}
        return Log(**parts)
