"""A run as arrays for plotting, read from its folder (mission.yaml, log.parquet, summary.json)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import NSBError
from ..mission import Mission, load_mission
from ..mission.build import build_model, build_obstacles
from ..obstacles import Obstacle
from ..robots import RobotModel
from ..sim.log import TRUTH_KEY

FloatArray = NDArray[np.float64]


@dataclass
class RunData:
    """Everything the figures need, from the files alone (arrays [step, robot, …], SI units)."""

    folder: Path
    mission: Mission
    summary: dict[str, Any]
    model: RobotModel
    obstacles: list[Obstacle]
    t: FloatArray
    pose: FloatArray
    measured: FloatArray
    v: FloatArray
    omega: FloatArray
    failed: NDArray[np.bool_]
    formation_error: FloatArray
    barycenter_target: FloatArray
    active: list[list[list[str]]]

    @property
    def n(self) -> int:
        return int(self.pose.shape[1])

    @property
    def safety_distance(self) -> float | None:
        for t in self.mission.tasks:
            if t.kind == "obstacle_avoidance":
                return float(t.spec.safety_distance)
        return None

    @property
    def event_times(self) -> list[float]:
        return [float(ph["start"]) for ph in self.summary.get("phases", [])[1:]]

    def barycenter(self) -> FloatArray:
        """Actual barycenter (J, 2) of the working robots' controlled points."""
        pts = np.stack([self.model.control_points(p) for p in self.pose])
        w = (~self.failed).astype(float)
        return np.asarray((pts * w[..., None]).sum(axis=1) / np.maximum(w.sum(axis=1), 1)[:, None])

    @classmethod
    def load(cls, folder: str | Path) -> RunData:
        import pyarrow.parquet as pq

        folder = Path(folder)
        for name in ("mission.yaml", "log.parquet", "summary.json"):
            if not (folder / name).is_file():
                raise NSBError(f"{folder}: not a run folder (no {name})")
        mission = load_mission(folder / "mission.yaml")
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        table = pq.read_table(folder / "log.parquet")
        n = mission.robots.count
        J = table.num_rows // n

        def col(name: str, dtype: Any = np.float64) -> NDArray[Any]:
            arr = table.column(name).to_numpy(zero_copy_only=False)   # nulls become NaN
            return np.asarray(arr, dtype=dtype).reshape(J, n)

        measured = np.stack([col("x_measured"), col("y_measured"), col("theta_measured")], axis=2)
        truth = (table.schema.metadata or {}).get(TRUTH_KEY, b"true") == b"true"
        # without ground truth (a live run) the figures show what was measured
        pose = np.stack([col("x"), col("y"), col("theta")], axis=2) if truth else measured
        active: list[Any] = table.column("active_obstacles").to_pylist()
        return cls(folder, mission, summary, build_model(mission.robots),
                   build_obstacles(mission), col("t")[:, 0], pose, measured, col("v"),
                   col("omega"), col("failed", bool),
                   col("true_formation_error" if truth else "formation_error"),
                   np.stack([col("barycenter_target_x")[:, 0], col("barycenter_target_y")[:, 0]], axis=1),
                   [active[j * n:(j + 1) * n] for j in range(J)])
