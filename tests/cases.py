"""Generators of random, seeded NSB cases (robots, obstacles, stacks) shared by the tests, and their polling helper."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from nsbcontrol import formations
from nsbcontrol.obstacles import Circle, Obstacle, Point, Polygon, Polyline, Segment
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation, Task


def random_polygon(rng: np.random.Generator, center: np.ndarray, radius: float,
                   k: int | None = None, convex: bool = False) -> Polygon:
    """A star-shaped simple polygon (convex if asked) around ``center``."""
    k = int(rng.integers(3, 8)) if k is None else k
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    ang += np.linspace(0, 2 * np.pi, k, endpoint=False) - ang  # spread, keeps order
    ang += rng.uniform(-0.3, 0.3, k) * (2 * np.pi / k) / 2
    r = np.full(k, radius) if convex else radius * rng.uniform(0.4, 1.0, k)
    pts = center + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    if rng.random() < 0.5:
        pts = pts[::-1]   # either orientation
    return Polygon(pts)


def random_obstacles(rng: np.random.Generator, count: int, size: float = 1.0) -> list[Obstacle]:
    out: list[Obstacle] = []
    for _ in range(count):
        c = rng.uniform(0, size, 2)
        kind = rng.integers(5)
        if kind == 0:
            out.append(Point(c))
        elif kind == 1:
            out.append(Circle(c, rng.uniform(0.02, 0.1)))
        elif kind == 2:
            out.append(Segment(c, c + rng.uniform(-0.3, 0.3, 2)))
        elif kind == 3:
            out.append(Polyline(c + np.cumsum(rng.uniform(-0.15, 0.15, (int(rng.integers(2, 6)), 2)),
                                              axis=0)))
        else:
            out.append(random_polygon(rng, c, rng.uniform(0.05, 0.2)))
    return out


def random_case(rng: np.random.Generator, n: int | None = None, activation: str = "advancing",
                d: float | None = None) -> tuple[list[Task], np.ndarray]:
    """A paper-like stack with random obstacles and a crowded random platoon."""
    n = int(rng.integers(1, 31)) if n is None else n
    size = max(0.5, 0.15 * np.sqrt(n))
    p = rng.uniform(0, size, (n, 2))
    obs = random_obstacles(rng, int(rng.integers(0, 5)), size)
    d = float(rng.uniform(0.08, 0.3)) if d is None else d
    stack: list[Task] = [
        ObstacleAvoidance(obs, safety_distance=d, gain=float(rng.uniform(0.1, 2.0)),
                          avoid_robots=bool(rng.random() < 0.8), activation=activation),  # type: ignore[arg-type]
        Barycenter(rng.uniform(0, size, 2), gain=float(rng.uniform(0.2, 2.0))),
        RigidFormation(formations.polygon(n, radius=0.3) if n > 1 else np.zeros((1, 2)),
                       gain=rng.uniform(0.2, 2.0, 2 * n) if rng.random() < 0.5 else 1.0),
    ]
    return stack, p


def wait_until(cond: Callable[[], bool], timeout: float = 10.0, poll: float = 0.005) -> bool:
    """Poll a condition until it holds or the timeout passes (waiting on a condition, not a fixed
    sleep standing in for one)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll)
    return cond()
