"""From a validated Mission to the library's objects: robot model, obstacles, initial poses."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import MissionError
from ..obstacles import Obstacle, ObstacleField
from ..robots import RobotModel
from .schema import Mission, Robots

FloatArray = NDArray[np.float64]


def build_model(robots: Robots) -> RobotModel:
    """The robot model of the mission: its registered preset with the overrides applied."""
    model: RobotModel = robots.build_model()
    return model


def build_obstacles(mission: Mission) -> list[Obstacle]:
    """The mission's static obstacles, each built by its registered shape."""
    return [o.build() for o in mission.obstacles]


def initial_poses(mission: Mission, rng: np.random.Generator) -> FloatArray:
    """Initial poses (n, 3) [x, y, θ] (m, m, rad): given, or drawn in the region at min spacing."""
    init = mission.robots.initial
    n = mission.robots.count
    if init.poses is not None:
        rows = [(p[0], p[1], np.deg2rad(p[2]) if len(p) == 3 else 0.0) for p in init.poses]
        poses = np.array(rows, dtype=np.float64)
        d = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        if n > 1 and d.min() < 2 * build_model(mission.robots).body_radius:
            i, j = np.unravel_index(np.argmin(d), d.shape)
            raise MissionError(f"robots {i} and {j} start overlapping ({d[i, j]:.3f} m apart)",
                               field="robots.initial.poses")
        return poses
    assert init.random is not None
    (x0, y0), (x1, y1) = init.random.region
    pts = np.empty((n, 2))
    placed = 0
    spacing = init.random.min_spacing
    # nobody starts on an obstacle: a centre at least half the spacing from every one, the room a
    # robot has from its neighbours' midpoint
    field = ObstacleField(build_obstacles(mission))
    cells: dict[tuple[int, int], list[int]] = {}     # placed points by cell of side spacing
    for _ in range(200 * n + 1000):     # rejection sampling: uniform among valid placements
        if placed == n:
            break
        q = rng.uniform((x0, y0), (x1, y1))
        cx, cy = int((q[0] - x0) // spacing), int((q[1] - y0) // spacing)
        near = [k for gx in (cx - 1, cx, cx + 1) for gy in (cy - 1, cy, cy + 1)
                for k in cells.get((gx, gy), ())]
        # a point closer than spacing lies in the 3 x 3 cells around q
        if len(field) and field.distances(q[None, :]).min() < 0.5 * spacing:
            continue
        if not near or np.min(np.hypot(*(pts[near] - q).T)) >= spacing:
            pts[placed] = q
            cells.setdefault((cx, cy), []).append(placed)
            placed += 1
    if placed < n:
        raise MissionError(f"could place only {placed} of {n} robots {init.random.min_spacing:g} m "
                           f"apart (and {0.5 * spacing:g} m from the obstacles) in the region; enlarge "
                           "it or lower min_spacing",
                           field="robots.initial.random")
    if init.random.heading_deg is None:
        heading = rng.uniform(-np.pi, np.pi, n)
    else:
        heading = np.full(n, np.deg2rad(init.random.heading_deg))
    return np.column_stack([pts, heading])
