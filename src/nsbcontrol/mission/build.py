"""From a validated Mission to the library's objects: robot model, obstacles, initial poses."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..errors import MissionError
from ..obstacles import Obstacle, ObstacleField
from ..robots import RobotModel
from .layouts import generate
from .schema import Mission, Robots

FloatArray = NDArray[np.float64]


def build_model(robots: Robots) -> RobotModel:
    """The robot model of the mission: its registered preset with the overrides applied."""
    model: RobotModel = robots.build_model()
    return model


def resolve_layout(mission: Mission, rng: np.random.Generator) -> Mission:
    """``mission`` with its layout's obstacles drawn from ``rng`` and listed among its own (its
    ``layout`` emptied, so the result repeats the run), and the feasibility check on; a mission
    without a layout as it is."""
    if not mission.layout:
        return mission
    drawn = generate(mission.layout, rng)
    data = mission.model_dump(mode="json")
    data["layout"] = []
    data["obstacles"] = [*data.get("obstacles", []), *drawn]
    data.setdefault("metrics", {})["check_feasibility"] = True
    from .loader import parse_mission  # its errors are MissionErrors naming the field

    return parse_mission(data, f"{mission.name} (its layout drawn)")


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
    spacing = init.random.min_spacing
    # nobody starts on an obstacle: a centre at least half the spacing from every one, the room a
    # robot has from its neighbours' midpoint
    field = ObstacleField(build_obstacles(mission))
    pts: list[tuple[float, float]] = []
    cells: dict[tuple[int, int], list[int]] = {}     # placed points by cell of side spacing
    tries, drawn, used = 200 * n + 1000, 0, 0
    before = rng.bit_generator.state
    # rejection sampling, uniform among valid placements: candidates drawn in batches (the same
    # numbers as one draw each), their obstacle clearance in one call, the spacing one by one
    # (one candidate at a time is Python's pace, which a 10 000-robot start feels)
    while len(pts) < n and drawn < tries:
        batch = rng.uniform((x0, y0), (x1, y1), (min(tries - drawn, max(64, 2 * (n - len(pts)))), 2))
        clear = (field.clearance(batch) >= 0.5 * spacing if len(field)
                 else np.ones(len(batch), dtype=bool))
        for t, (qx, qy) in enumerate(batch.tolist()):
            if not clear[t]:
                continue
            cx, cy = int((qx - x0) // spacing), int((qy - y0) // spacing)
            # a point closer than spacing lies in the 3 x 3 cells around q
            if all(np.hypot(qx - pts[k][0], qy - pts[k][1]) >= spacing
                   for gx in (cx - 1, cx, cx + 1) for gy in (cy - 1, cy, cy + 1)
                   for k in cells.get((gx, gy), ())):
                cells.setdefault((cx, cy), []).append(len(pts))
                pts.append((qx, qy))
                if len(pts) == n:
                    used = drawn + t + 1
                    break
        drawn += len(batch)
    placed = len(pts)
    # the generator where one draw per candidate tried leaves it: the headings come next
    rng.bit_generator.state = before
    rng.uniform((x0, y0), (x1, y1), (used if placed == n else drawn, 2))
    if placed < n:
        raise MissionError(f"could place only {placed} of {n} robots {init.random.min_spacing:g} m "
                           f"apart (and {0.5 * spacing:g} m from the obstacles) in the region; enlarge "
                           "it or lower min_spacing",
                           field="robots.initial.random")
    if init.random.heading_deg is None:
        heading = rng.uniform(-np.pi, np.pi, n)
    else:
        heading = np.full(n, np.deg2rad(init.random.heading_deg))
    return np.column_stack([np.array(pts, dtype=np.float64).reshape(-1, 2), heading])


def run_streams(mission: Mission, rng: np.random.Generator | None) -> list[np.random.Generator]:
    """Independent streams of a run: [initial poses, measurement noise, message losses, layout]
    (spawned in that order, so adding a stream leaves the earlier ones unchanged)."""
    return (np.random.default_rng(mission.seed) if rng is None else rng).spawn(4)
