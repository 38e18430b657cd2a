"""Every Task subclass in the package: its Jacobian equals a finite-difference derivative of its task
function, and its velocity/projector equal the dense generic ones (found automatically)."""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import nsbcontrol.tasks
from nsbcontrol import formations
from nsbcontrol.linalg import Damping, pinv
from nsbcontrol.obstacles import Circle, Point, Polygon, Polyline, Segment
from nsbcontrol.registry import TASKS, load_plugin
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation, Task

from .cases import random_obstacles

EXAMPLES = Path(__file__).parents[1] / "examples"
#: A plug-in outside the package, registered for mission files: its case is picked up below too.
PLUGIN = load_plugin(str(EXAMPLES / "custom_task.py"))


def _all_task_classes() -> set[type[Task]]:
    """Every concrete Task subclass of the package, and every task registered for missions."""
    for mod in pkgutil.iter_modules(nsbcontrol.tasks.__path__):
        importlib.import_module(f"nsbcontrol.tasks.{mod.name}")
    found: set[type[Task]] = {e.target for e in TASKS if isinstance(e.target, type)}
    todo = list(Task.__subclasses__())
    while todo:
        cls = todo.pop()
        if cls.__module__.startswith("nsbcontrol.") and not getattr(cls, "__abstractmethods__", None):
            found.add(cls)
        todo.extend(cls.__subclasses__())
    return found


def _barycenter(rng: np.random.Generator) -> tuple[Task, np.ndarray]:
    n = int(rng.integers(1, 12))
    return Barycenter(rng.uniform(-1, 1, 2), gain=rng.uniform(0.1, 3, 2)), rng.uniform(-1, 1, (n, 2))


def _formation(rng: np.random.Generator) -> tuple[Task, np.ndarray]:
    n = int(rng.integers(1, 12))
    return (RigidFormation(formations.line(n, 0.3, rng.uniform(-3, 3)), gain=rng.uniform(0.1, 3, 2 * n)),
            rng.uniform(-1, 1, (n, 2)))


def _obstacle(rng: np.random.Generator) -> tuple[Task, np.ndarray]:
    n = int(rng.integers(2, 14))
    obs = random_obstacles(rng, 4, 0.6) + [Point((0.3, 0.3)), Circle((0.1, 0.5), 0.05),
                                           Segment((0, 0), (0.6, 0.1)), Polyline([[0, 0.6], [0.3, 0.4], [0.6, 0.6]]),
                                           Polygon([[0.2, 0.1], [0.4, 0.15], [0.3, 0.3]])]
    task = ObstacleAvoidance(obs, safety_distance=0.25, gain=0.7, avoid_robots=True)
    return task, rng.uniform(0, 0.6, (n, 2))


#: One factory per task class. A new task class without an entry makes test_every_task_has_a_case fail.
FACTORIES: dict[type[Task], Callable[[np.random.Generator], tuple[Task, np.ndarray]]] = {
    Barycenter: _barycenter,
    RigidFormation: _formation,
    ObstacleAvoidance: _obstacle,
}
# a task that ships its own random case (``example(rng)``), as the plug-in does, needs no entry here
FACTORIES.update({cls: cls.example for cls in _all_task_classes() if hasattr(cls, "example")})


def test_every_task_has_a_case() -> None:
    missing = _all_task_classes() - set(FACTORIES)
    assert not missing, f"add a finite-difference case for {sorted(c.__name__ for c in missing)}"


def _fd_jacobian(f: Callable[[np.ndarray], np.ndarray], p: np.ndarray, h: float = 1e-6) -> np.ndarray:
    flat = p.reshape(-1)
    cols = []
    for k in range(flat.size):
        dp = np.zeros_like(flat)
        dp[k] = h
        cols.append((f((flat + dp).reshape(p.shape)) - f((flat - dp).reshape(p.shape))) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("cls", sorted(FACTORIES, key=lambda c: c.__name__), ids=lambda c: c.__name__)
def test_jacobian_matches_finite_differences(cls: type[Task]) -> None:
    rng = np.random.default_rng(11)
    rows = 0
    for _ in range(25):
        task, p = FACTORIES[cls](rng)
        J = task.jacobian(p)
        assert J.shape == (len(task.sigma(p)), 2 * len(p))
        np.testing.assert_allclose(J, _fd_jacobian(task.frozen(p), p), atol=1e-6)
        rows += J.shape[0]
    assert rows > 0, "the cases must exercise at least one task row"


@pytest.mark.parametrize("cls", sorted(FACTORIES, key=lambda c: c.__name__), ids=lambda c: c.__name__)
@pytest.mark.parametrize("damping", [None, Damping(0.3), Damping(0.5, epsilon=0.6)], ids=["plain", "fixed", "variable"])
def test_closed_forms_equal_dense_defaults(cls: type[Task], damping: Damping | None) -> None:
    rng = np.random.default_rng(12)
    for _ in range(20):
        task, p = FACTORIES[cls](rng)
        w = rng.normal(size=2 * len(p))
        t = float(rng.uniform(0, 10))
        dense_v = Task.velocity(task, p, t, damping)
        dense_N = Task.project(task, p, w)
        if task.set_based:
            # nested per vehicle, not one stacked pseudo-inverse: compare with the dense nesting
            dense_v = np.zeros(2 * len(p))
            dense_N = w.copy()
            for lvl in reversed(task.dense_levels(p, t, damping)):
                P = pinv(lvl.J, damping)
                dense_v = P.J_pinv @ lvl.rhs + dense_v - P.exact @ (lvl.J @ dense_v)
                dense_N = dense_N - P.exact @ (lvl.J @ dense_N)
        np.testing.assert_allclose(task.velocity(p, t, damping), dense_v, atol=1e-10)
        np.testing.assert_allclose(task.project(p, w), dense_N, atol=1e-10)
        rows = [lv.J for lv in task.dense_levels(p, t)]
        assert task.rank(p) == (np.linalg.matrix_rank(np.vstack(rows)) if rows else 0)


def test_user_task_needs_only_sigma_and_jacobian() -> None:
    """The example's task, defined by sigma and J alone, works through the dense defaults."""
    LeaderX = PLUGIN.LeaderX
    task = LeaderX(gain=2.0, target=[1.0])
    p = np.array([[0.25, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(task.velocity(p), [1.5, 0, 0, 0])    # 2 · (1 − 0.25)
    np.testing.assert_allclose(task.project(p, np.ones(4)), [0, 1, 1, 1])
    assert task.rank(p) == 1


def test_example_strict_meets_the_middle_level_and_eq6_does_not() -> None:
    """examples/custom_task.py: eq. (6) projects a level only onto the null space of the level
    directly above, so the formation pulls the leader back; the strict scheme meets it."""
    from nsbcontrol import compose, formations
    from nsbcontrol.tasks import Barycenter, RigidFormation

    LeaderX = PLUGIN.LeaderX
    stack = [Barycenter((0.5, 0.5)), LeaderX(gain=1.0, target=[1.2]), RigidFormation(formations.line(3, 0.3))]
    final = {}
    for composition in ("nsb", "strict"):
        p = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0]])
        for _ in range(80):
            p = p + 0.2 * compose(stack, p, composition=composition).velocity
        final[composition] = compose(stack, p, composition=composition)
    for r in final.values():
        assert r.level("barycenter").error_norm < 1e-4                # the top level always holds
    assert final["strict"].level("leader_x").error_norm < 1e-4
    assert final["nsb"].level("leader_x").error_norm > 0.1
