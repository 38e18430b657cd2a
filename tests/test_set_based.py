"""Set-based tasks on every composition path: the arena (lower and upper bounds) and obstacle avoidance
(its lower bound σ_o ≥ d); true ranks."""

from __future__ import annotations

import numpy as np
import pytest

from nsbcontrol import compose, formations
from nsbcontrol.linalg import Damping
from nsbcontrol.mission import parse_mission
from nsbcontrol.obstacles import Point
from nsbcontrol.sim import simulate
from nsbcontrol.tasks import Arena, Barycenter, ObstacleAvoidance, RigidFormation

from .cases import random_case


def _arena_case(rng: np.random.Generator, activation: str) -> tuple[list, np.ndarray]:  # type: ignore[type-arg]
    stack, p = random_case(rng, activation=activation)
    lo = p.min(axis=0) + rng.uniform(0.0, 0.15, 2)      # some robots outside, some on the walls
    hi = p.max(axis=0) - rng.uniform(0.0, 0.15, 2)
    hi = np.maximum(hi, lo + 0.05)
    p[rng.random(len(p)) < 0.2] = lo                    # exactly on a corner: at the bound
    arena = Arena(tuple(lo), tuple(hi), gain=float(rng.uniform(0.3, 2.0)), activation=activation)  # type: ignore[arg-type]
    where = int(rng.integers(0, len(stack) + 1))
    return stack[:where] + [arena] + stack[where:], p


@pytest.mark.parametrize("activation", ["advancing", "distance"])
@pytest.mark.parametrize("damping", [None, Damping(0.3)], ids=["plain", "fixed"])
def test_arena_fast_path_equals_dense_path(activation: str, damping: Damping | None) -> None:
    rng = np.random.default_rng(21)
    active = 0
    for _ in range(40):
        stack, p = _arena_case(rng, activation)
        fast = compose(stack, p, 0.5, damping=damping)
        dense = compose(stack, p, 0.5, damping=damping, path="dense")
        np.testing.assert_allclose(fast.velocity, dense.velocity, atol=1e-9, rtol=0)
        assert fast.ranks == dense.ranks
        for lf, ld in zip(fast.levels, dense.levels, strict=True):
            np.testing.assert_allclose(lf.contribution, ld.contribution, atol=1e-9)
        active += fast.level("arena").rank
    assert active > 40, "the cases must put robots on and beyond the walls"


def test_arena_on_top_meets_its_inequalities_on_every_path() -> None:
    """The highest level is never disturbed: a robot beyond a wall comes back at least at λ·violation
    in the distance rule (equality) and never moves further out in the advancing rule."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        n = int(rng.integers(2, 9))
        p = rng.uniform(-0.4, 1.4, (n, 2))
        for activation in ("advancing", "distance"):
            arena = Arena((0.0, 0.0), (1.0, 1.0), gain=0.8, activation=activation)  # type: ignore[arg-type]
            stack = [arena, Barycenter((2.0, -1.0)), RigidFormation(formations.line(n, 0.3))]
            for composition, path in (("nsb", "fast"), ("nsb", "dense"), ("strict", "dense")):
                v = compose(stack, p, composition=composition, path=path).velocity  # type: ignore[arg-type]
                out_low, out_high = p < 0.0, p > 1.0
                # the push back of eq. (5): λ (bound − σ) on the violated coordinates
                want_low = 0.8 * (0.0 - p)
                want_high = 0.8 * (1.0 - p)
                if activation == "distance":
                    np.testing.assert_allclose(v[out_low], want_low[out_low], atol=1e-9)
                    np.testing.assert_allclose(v[out_high], want_high[out_high], atol=1e-9)
                else:
                    assert np.all(v[out_low] >= want_low[out_low] - 1e-9)
                    assert np.all(v[out_high] <= want_high[out_high] + 1e-9)


def test_a_robot_driven_at_a_wall_stops_on_it_and_slides_along() -> None:
    """Barycenter target beyond the wall x = 1: the single point robot ends on the wall (the task
    keeps x ≤ 1 exactly, up to the discrete step), with y at the target's."""
    m = parse_mission({
        "duration": 20.0, "timing": {"physics_step": 0.1, "measurement_period": 0.1, "control_period": 0.1},
        "robots": {"model": "point", "count": 1, "initial": {"poses": [[0.2, 0.1]]}},
        "sensing": {"noise": {"kind": "none"}},
        "tasks": [{"arena": {"min": [0, 0], "max": [1, 1], "gain": 2.0}},
                  {"barycenter": {"target": [3.0, 0.7]}}]})
    x, y = simulate(m).log.pose[-1, 0, :2]
    assert x == pytest.approx(1.0, abs=1e-6) and y == pytest.approx(0.7, abs=1e-3)
    assert simulate(m).log.levels["arena"].set_based


def test_obstacle_avoidance_is_a_set_based_task_with_true_ranks() -> None:
    """One robot inside the safety areas of three points: three candidate rows, rank 2."""
    oa = ObstacleAvoidance([Point((0.1, 0.0)), Point((-0.1, 0.0)), Point((0.0, 0.1))], 0.16,
                           activation="distance")
    p = np.array([[0.0, 0.0]])
    lower, upper = oa.bounds(p, 0.0)
    np.testing.assert_allclose(lower, 0.16)
    np.testing.assert_array_equal(upper, np.inf)
    assert len(oa.dense_levels(p, 0.0)) == 3 and oa.rank(p) == 2
    for path in ("fast", "dense"):
        assert compose([oa, Barycenter((1.0, 0.0))], p, path=path).ranks[0] == 2  # type: ignore[arg-type]
    two_vehicles = np.array([[0.0, 0.0], [0.0, -0.05]])      # robot 1 sees robot 0 and two points
    oa2 = ObstacleAvoidance([Point((0.1, -0.05)), Point((-0.1, -0.05))], 0.16, avoid_robots=True)
    rows = [lv.J for lv in oa2.dense_levels(two_vehicles, 0.0)]
    assert oa2.rank(two_vehicles) == np.linalg.matrix_rank(np.vstack(rows))
