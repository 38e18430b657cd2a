"""Eq. (6) and the strict scheme: fast path against the dense generic path, priorities, invariants."""

from __future__ import annotations

import itertools
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from nsbcontrol import Damping, compose, formations, nsb_velocity
from nsbcontrol.linalg import null_space_projector, pinv
from nsbcontrol.obstacles import Point, Segment
from nsbcontrol.tasks import Barycenter, ObstacleAvoidance, RigidFormation, Task

from .cases import random_case

DAMPINGS = [None, Damping(0.2), Damping(0.4, epsilon=0.5)]


@pytest.mark.parametrize("activation", ["advancing", "distance"])
@pytest.mark.parametrize("damping", DAMPINGS, ids=["plain", "fixed", "variable"])
def test_fast_path_equals_dense_path(activation: str, damping: Damping | None) -> None:
    rng = np.random.default_rng(3)
    active_seen = 0
    for _ in range(60):
        stack, p = random_case(rng, activation=activation)
        t = float(rng.uniform(0, 5))
        fast = compose(stack, p, t, damping=damping)
        dense = compose(stack, p, t, damping=damping, path="dense")
        np.testing.assert_allclose(fast.velocity, dense.velocity, atol=1e-9, rtol=0)
        assert fast.ranks == dense.ranks
        assert [(a.vehicle, a.source, a.index) for a in fast.active_obstacles] == \
               [(a.vehicle, a.source, a.index) for a in dense.active_obstacles]
        for lf, ld in zip(fast.levels, dense.levels, strict=True):
            np.testing.assert_allclose(lf.velocity, ld.velocity, atol=1e-9)
            np.testing.assert_allclose(lf.contribution, ld.contribution, atol=1e-9)
            np.testing.assert_allclose(lf.sigma_tilde, ld.sigma_tilde, atol=1e-12)
        active_seen += len(fast.active_obstacles)
    assert active_seen > 50, "the random cases must exercise obstacle tasks"


def test_kernel_candidates_equal_reference() -> None:
    rng = np.random.default_rng(4)
    for _ in range(80):
        stack, p = random_case(rng)
        oa = stack[0]
        assert isinstance(oa, ObstacleAvoidance)
        fast, ref = oa.candidates(p), oa.reference_candidates(p)
        np.testing.assert_array_equal(fast.ints, ref.ints)
        np.testing.assert_allclose(fast.floats, ref.floats, atol=1e-12)


def test_grid_neighbours_and_threads_equal_all_pairs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cell grid (and the threaded kernels) find exactly the candidates of the all-pairs scan."""
    import nsbcontrol._kernels as kernels
    import nsbcontrol.tasks.obstacle_avoidance as oa_mod

    rng = np.random.default_rng(5)
    p = rng.uniform(0, 3, (400, 2))
    p[7] = p[3]                                 # coincident robots
    p[9] = p[8] + [0.12, 0.0]                   # exactly at the safety distance: not a candidate
    task = ObstacleAvoidance([Segment((0.5, 0.5), (2, 2))], safety_distance=0.12, avoid_robots=True)
    assert len(p) >= oa_mod.GRID_MIN_ROBOTS
    grid = task.candidates(p)
    monkeypatch.setattr(kernels, "PARALLEL_MIN", 0)
    threads = task.candidates(p)
    w = rng.normal(0, 0.2, (400, 2))
    on_threads = task.level(p, 0.0, w.reshape(-1)).output
    monkeypatch.setattr(kernels, "PARALLEL_MIN", 10**9)
    monkeypatch.setattr(oa_mod, "GRID_MIN_ROBOTS", 10**9)
    brute = task.candidates(p)
    assert len(brute) > 100
    for got in (grid, threads):
        np.testing.assert_array_equal(got.ints, brute.ints)
        np.testing.assert_array_equal(got.floats, brute.floats)
    np.testing.assert_array_equal(on_threads, task.level(p, 0.0, w.reshape(-1)).output)


@pytest.mark.parametrize("spread", [0.5, 4.0, 1e7])
def test_grid_neighbours_equal_brute_force(spread: float) -> None:
    """Neighbour lists within r on the cell grid, dense or (robots far apart) sorted by key,
    against a direct O(n²) scan; both directions of a pair, nothing twice."""
    import nsbcontrol._kernels as kernels

    rng = np.random.default_rng(int(spread))
    p = rng.uniform(-spread, spread, (600, 2))
    p[:20] = rng.uniform(0, 0.3, (20, 2))      # a dense cluster beside the spread
    p[30] = p[31] + [0.0, 0.1]                  # a pair exactly r apart counts (≤ r)
    r = 0.1
    expected = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1)) <= r
    np.fill_diagonal(expected, False)
    for kernel in (kernels._neighbours_serial, kernels._neighbours_threads):
        ptr, idx = kernel(p, r)
        got = np.zeros_like(expected)
        rows = np.repeat(np.arange(len(p)), np.diff(ptr))
        got[rows, idx] = True
        assert len(idx) == expected.sum()       # no pair listed twice
        assert all(np.all(np.diff(idx[a:b]) > 0) for a, b in itertools.pairwise(ptr))
        np.testing.assert_array_equal(got, expected)
        pairs = kernels.pairs_from_lists(ptr, idx)
        assert len(pairs) == expected.sum() // 2 and np.all(pairs[:, 0] < pairs[:, 1])
    assert len(kernels.neighbours(np.zeros((0, 2)), r)[1]) == 0


@pytest.mark.parametrize("layout", ["square", "wide rows"])
def test_the_banded_cell_sort_of_a_large_team_finds_the_kd_trees_pairs(layout: str) -> None:
    """From BAND_MIN robots on the grid is sorted band by band of rows (bands of one row when a
    row alone has more than BAND_CELLS cells): its neighbour lists, serial and on threads, hold
    exactly scipy's KD-tree pairs, and the obstacle level on them equals the numpy path's."""
    from scipy.spatial import cKDTree

    import nsbcontrol._kernels as kernels

    n = kernels.BAND_MIN + 7000
    rng = np.random.default_rng(11)
    r = 0.16
    if layout == "square":
        p = rng.uniform(0.0, 0.25 * np.sqrt(n), (n, 2))
    else:
        p = rng.uniform((0.0, 0.0), (1.1 * kernels.BAND_CELLS * r, 6.0), (n, 2))
    expected = cKDTree(p).query_pairs(r, output_type="ndarray")
    assert len(expected) > 1000
    for kernel in (kernels._neighbours_serial, kernels._neighbours_threads):
        ptr, idx = kernel(p, r)
        got = kernels.pairs_from_lists(ptr, idx)
        assert len(idx) == 2 * len(got)                     # both directions, nothing twice
        np.testing.assert_array_equal(got, np.unique(np.sort(expected, axis=1), axis=0))
    w = rng.normal(0, 0.2, (n, 2)).reshape(-1)
    obstacles = [Segment((1.0, 1.0), (4.0, 1.5))]
    fast = ObstacleAvoidance(obstacles, safety_distance=r, avoid_robots=True).level(p, 0.0, w).output
    numpy = ObstacleAvoidance(obstacles, safety_distance=r, avoid_robots=True, compiled=False)
    np.testing.assert_allclose(fast, numpy.level(p, 0.0, w).output, rtol=0, atol=1e-12)
    # the fused fold of nsb_velocity (its obstacle level nesting in cell order from CELL_ORDER_MIN
    # robots on) against the composition of the numpy path, over a barycenter's velocity
    assert n >= kernels.CELL_ORDER_MIN
    below = [Barycenter((2.0, 3.0), gain=0.7)]
    fold = nsb_velocity([ObstacleAvoidance(obstacles, safety_distance=r, avoid_robots=True), *below], p)
    ref = compose([numpy, *below], p).velocity
    assert np.abs(fold - np.mean(fold, axis=0)).max() > 0.1         # the avoidance acted
    # the barycenter's mean is summed in order by the fold, pairwise by numpy: its rounding grows
    # with the positions (1.4 km wide rows)
    np.testing.assert_allclose(fold, ref, rtol=0, atol=1e-13 * max(10.0, float(np.abs(p).max())))


def test_contributions_sum_to_velocity() -> None:
    rng = np.random.default_rng(6)
    for composition in ("nsb", "strict"):
        for _ in range(15):
            stack, p = random_case(rng, n=int(rng.integers(1, 9)))
            r = compose(stack, p, composition=composition)  # type: ignore[arg-type]
            np.testing.assert_allclose(sum(lv.contribution for lv in r.levels), r.velocity, atol=1e-10)


def test_top_level_is_met_exactly() -> None:
    """J₁ v = J₁ v₁ for the highest level (eq. 6 never lets lower levels disturb it)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        stack, p = random_case(rng, activation="distance")
        oa = stack[0]
        assert isinstance(oa, ObstacleAvoidance)
        v = nsb_velocity(stack, p).reshape(-1)
        c = oa.reference_candidates(p)
        for k in np.flatnonzero(c.order == 0):           # each vehicle's closest obstacle task
            i = c.vehicle[k]
            np.testing.assert_allclose(c.normal[k] @ v[2 * i:2 * i + 2], oa.lambda_o * (oa.d - c.distance[k]),
                                       atol=1e-12)
            checked += 1
        # without obstacles, barycenter on top is met exactly too
        v2 = nsb_velocity(stack[1:], p).reshape(-1)
        J_b = stack[1].jacobian(p)
        np.testing.assert_allclose(J_b @ v2, J_b @ stack[1].velocity(p), atol=1e-12)
    assert checked > 20


def test_projectors_are_idempotent_and_orthogonal() -> None:
    rng = np.random.default_rng(8)
    nested = 0
    for _ in range(30):
        stack, p = random_case(rng)
        w = rng.normal(size=2 * len(p))
        for task in stack[1:]:
            Nw = task.project(p, w)
            np.testing.assert_allclose(task.project(p, Nw), Nw, atol=1e-12)
            assert abs(Nw @ (w - Nw)) < 1e-10          # orthogonal: removed ⟂ kept
            np.testing.assert_allclose(task.jacobian(p) @ Nw, 0.0, atol=1e-12)
        # obstacle tasks: each candidate's N_o = I − r̂r̂ᵀ is a projector; their nesting per vehicle
        # (a product of non-commuting projectors) is not, but leaves nothing along the closest r̂
        oa = stack[0]
        assert isinstance(oa, ObstacleAvoidance)
        c = oa.reference_candidates(p)
        Nw = oa.project(p, w).reshape(-1, 2)
        for k in range(len(c)):
            r = c.normal[k]
            N1 = np.eye(2) - np.outer(r, r)
            np.testing.assert_allclose(N1 @ N1, N1, atol=1e-14)
            if c.order[k] == 0:
                assert abs(r @ Nw[c.vehicle[k]]) < 1e-12
        nested += int(np.count_nonzero(c.order > 0))
    assert nested > 0


@pytest.mark.parametrize("n", [1, 2, 5, 17])
def test_paper_identities(n: int) -> None:
    """pinv(J_f) = J_f, N_b = J_f, J_b J_fᵀ = 0 (sections III-A, III-B)."""
    rng = np.random.default_rng(n)
    p = rng.uniform(size=(n, 2))
    J_b = Barycenter((0, 0)).jacobian(p)
    J_f = RigidFormation(np.zeros((n, 2))).jacobian(p)
    np.testing.assert_allclose(pinv(J_f).exact, J_f, atol=1e-12)
    np.testing.assert_allclose(null_space_projector(J_b), J_f, atol=1e-12)
    np.testing.assert_allclose(J_b @ J_f.T, 0.0, atol=1e-15)
    np.testing.assert_allclose(pinv(J_b).exact, np.tile(np.eye(2), (n, 1)), atol=1e-12)
    assert pinv(J_f).rank == 2 * n - 2


def test_trap_eq3_is_wrong_for_the_formation_jacobian() -> None:
    """Eq. (3), J⁺ = Jᵀ(JJᵀ)⁻¹, needs full row rank; J_f has rank 2n − 2 < 2n."""
    n = 5
    J_f = RigidFormation(formations.line(n, 0.3)).jacobian(np.zeros((n, 2)))
    JJt = J_f @ J_f.T
    assert np.linalg.matrix_rank(JJt) == 2 * n - 2
    assert np.linalg.cond(JJt) > 1e12
    try:
        eq3 = J_f.T @ np.linalg.inv(JJt)
    except np.linalg.LinAlgError:
        return   # singular: eq. (3) cannot even be evaluated
    assert not np.allclose(eq3, J_f, atol=1e-3)


def test_trap_eq7_layout_differs_from_interleaved() -> None:
    """Eq. (7) is blockdiag(A, A) for all-x-then-all-y; with J_b's interleaved layout it is A ⊗ I₂."""
    n = 4
    A = np.eye(n) - 1.0 / n
    paper_eq7 = np.block([[A, np.zeros((n, n))], [np.zeros((n, n)), A]])
    J_b = Barycenter((0, 0)).jacobian(np.zeros((n, 2)))
    J_f = RigidFormation(np.zeros((n, 2))).jacobian(np.zeros((n, 2)))
    assert np.abs(J_b @ paper_eq7.T).max() > 0.1         # mixing the layouts breaks J_b J_fᵀ = 0
    perm = np.r_[0:2 * n:2, 1:2 * n:2]                    # interleaved → x-block, y-block
    np.testing.assert_allclose(J_f[np.ix_(perm, perm)], paper_eq7)
    np.testing.assert_allclose(J_f, np.kron(A, np.eye(2)))


def test_single_robot_point_obstacle_closed_form() -> None:
    """Robot at (0.1, 0), point obstacle at 0, d = 0.16, λ_o = 0.5: eq. (9) plus the tangential part."""
    p = np.array([[0.1, 0.0]])
    obstacle = [Point((0.0, 0.0))]
    for target, expect_active in (((1.0, 1.0), False), ((-1.0, 1.0), True)):
        v_b = np.array(target) - p[0]     # barycenter gain 1, n = 1
        for activation in ("distance", "advancing"):
            stack = [ObstacleAvoidance(obstacle, 0.16, 0.5, activation=activation),  # type: ignore[arg-type]
                     Barycenter(target)]
            v = nsb_velocity(stack, p)[0]
            active = activation == "distance" or expect_active
            expected = np.array([0.5 * 0.06, v_b[1]]) if active else v_b
            np.testing.assert_allclose(v, expected, atol=1e-14)


def test_two_obstacles_nest_closest_first() -> None:
    """A robot between two point obstacles: the closer one is enforced exactly, the other in its null space."""
    p = np.array([[0.0, 0.0]])
    near, far = Point((0.05, 0.0)), Point((0.0, -0.1))      # σ = 0.05 (r̂ = −x), σ = 0.1 (r̂ = +y)
    stack = [ObstacleAvoidance([far, near], 0.16, 1.0, activation="distance")]
    v = nsb_velocity(stack, p)[0]
    # far: v_far = 0.06 ŷ; near on top: v = 0.11·(−x̂) + (I − x̂x̂ᵀ) v_far
    np.testing.assert_allclose(v, [-0.11, 0.06], atol=1e-14)
    r = compose(stack, p)
    assert [(a.index, a.order) for a in r.active_obstacles] == [(1, 0), (0, 1)]


def test_advancing_drops_a_far_obstacle_already_left() -> None:
    """Farthest first: the lower levels already leave the far obstacle fast enough, so only the near one acts."""
    p = np.array([[0.0, 0.0]])
    near, far = Point((0.1, 0.0)), Point((0.0, -0.12))
    stack = [ObstacleAvoidance([near, far], 0.16, 1.0), Barycenter((0.0, 1.0))]   # v_b = (0, 1)
    r = compose(stack, p)
    assert [a.index for a in r.active_obstacles] == [0]            # far dropped: ŷ·v_b = 1 ≥ 0.04
    np.testing.assert_allclose(r.velocity[0], [-0.06, 1.0], atol=1e-14)


def test_strict_meets_the_second_level_where_eq6_does_not() -> None:
    """With [J₁; J₂] of full row rank, the strict scheme meets level 2 exactly; eq. (6) is only sub-optimal."""
    p = np.array([[0.1, 0.0], [1.0, 1.0]])
    stack = [ObstacleAvoidance([Point((0.0, 0.0))], 0.16, 0.5, activation="distance"),
             Barycenter((1.0, 1.5))]
    J_b = stack[1].jacobian(p)
    rhs_b = stack[1].velocity(p)[:2]         # J_b⁺ rhs puts rhs on every robot; J_b of it is rhs
    strict = nsb_velocity(stack, p, composition="strict").reshape(-1)
    nsb = nsb_velocity(stack, p).reshape(-1)
    np.testing.assert_allclose(J_b @ strict, rhs_b, atol=1e-12)
    assert np.linalg.norm(J_b @ nsb - rhs_b) > 1e-3
    # both meet the obstacle task, which is on top
    for v in (strict, nsb):
        np.testing.assert_allclose(v[:2] @ [1.0, 0.0], 0.5 * 0.06, atol=1e-12)


def test_strict_equals_eq6_when_tasks_do_not_conflict() -> None:
    rng = np.random.default_rng(9)
    for _ in range(10):
        n = int(rng.integers(2, 10))
        stack = [Barycenter(rng.uniform(size=2), gain=1.3), RigidFormation(formations.polygon(n, side=0.3), 0.7)]
        p = rng.uniform(size=(n, 2))
        np.testing.assert_allclose(nsb_velocity(stack, p, composition="strict"), nsb_velocity(stack, p), atol=1e-12)


def test_time_varying_target_feeds_forward() -> None:
    """A barycenter target moving on a circle: sigma_d_dot is used (given, or by central differences)."""
    def target(t: float) -> np.ndarray:
        return np.array([np.cos(t), np.sin(t)])

    def rate(t: float) -> np.ndarray:
        return np.array([-np.sin(t), np.cos(t)])

    p = np.array([[np.cos(0.7), np.sin(0.7)]])                     # on target: only feed-forward remains
    for task in (Barycenter(target, target_rate=rate), Barycenter(target)):
        np.testing.assert_allclose(nsb_velocity([task], p, t=0.7)[0], rate(0.7), atol=1e-8)


def test_result_is_read_only() -> None:
    stack, p = random_case(np.random.default_rng(10), n=6)
    r = compose(stack, p)
    with pytest.raises(ValueError):
        r.velocity[0, 0] = 1.0
    with pytest.raises(ValueError):
        r.levels[0].velocity[0, 0] = 1.0
    with pytest.raises(AttributeError):
        r.composition = "strict"  # type: ignore[misc]


def test_ties_order_environment_obstacles_by_listing_then_robots_by_index() -> None:
    """Equal distances: environment obstacles in listing order come first, then other robots."""
    p = np.array([[0.0, 0.0], [0.1, 0.0], [-0.1, 0.0]])          # robot 0 has robots 1 and 2 at 0.1
    obstacles = [Point((0.0, 0.1)), Point((0.0, -0.1))]            # and two obstacles at 0.1
    task = ObstacleAvoidance(obstacles, 0.16, 0.5, avoid_robots=True, activation="distance")
    for c in (task.candidates(p), task.reference_candidates(p)):
        mine = [(int(s), int(i)) for v, s, i in zip(c.vehicle, c.source, c.index, strict=True) if v == 0]
        assert mine == [(0, 0), (0, 1), (1, 1), (1, 2)]
        assert list(c.order[c.vehicle == 0]) == [0, 1, 2, 3]


def test_vehicle_rank_equals_matrix_rank() -> None:
    """The per-vehicle rank shortcut of the obstacle rows against an SVD rank of the stacked rows."""
    from nsbcontrol.tasks.obstacle_avoidance import vehicle_rank

    rng = np.random.default_rng(11)
    for _ in range(200):
        n, c = int(rng.integers(1, 6)), int(rng.integers(0, 9))
        vehicle = rng.integers(0, n, c).astype(np.intp)
        angle = rng.choice([0.0, np.pi, 0.3, 1.2], c)     # repeated and opposite directions
        normal = np.column_stack([np.cos(angle), np.sin(angle)])
        J = np.zeros((c, 2 * n))
        J[np.arange(c), 2 * vehicle] = normal[:, 0]
        J[np.arange(c), 2 * vehicle + 1] = normal[:, 1]
        expected = int(np.linalg.matrix_rank(J)) if c else 0
        assert vehicle_rank(vehicle, normal) == expected


@pytest.mark.parametrize("threads", [False, True])
def test_fused_fold_equals_level_by_level(threads: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """nsb_velocity folds the lowest levels that have a fold op in one compiled pass; compose()
    (which reports every level) applies them one by one: the two agree for any order of the
    paper's tasks, vector gains, a moving target, a turning formation, damping, and on threads."""
    import nsbcontrol._kernels as kernels

    if threads:
        monkeypatch.setattr(kernels, "PARALLEL_MIN", 0)
    rng = np.random.default_rng(21)
    for k in range(80):
        stack, p = random_case(rng, n=int(rng.integers(1, 40)))
        if rng.random() < 0.3:       # a moving target with its feed-forward
            stack[1] = Barycenter(lambda t: np.array([np.cos(t), 0.5 * t]),
                                  gain=rng.uniform(0.2, 2.0, 2),
                                  target_rate=lambda t: np.array([-np.sin(t), 0.5]))
        if rng.random() < 0.4 and len(p) > 1:     # a turning shape: a spin, or a heading of t
            offsets, gain = formations.polygon(len(p), radius=0.3), float(rng.uniform(0.2, 2.0))
            stack[2] = (RigidFormation(offsets, gain=gain, rotation_rate=float(rng.uniform(-1, 1)))
                        if rng.random() < 0.5 else
                        RigidFormation(offsets, gain=gain, orientation=lambda t: (np.sin(t), np.cos(t))))
        order = rng.permutation(3)
        stack = [stack[i] for i in order] + ([Barycenter((0.1, 0.2))] if k % 7 == 0 else [])
        damping = DAMPINGS[k % 3]
        t = float(rng.uniform(0, 5))
        fused = nsb_velocity(stack, p, t, damping=damping)
        np.testing.assert_allclose(fused, compose(stack, p, t, damping=damping).velocity,
                                   atol=1e-12, rtol=0)


def test_a_subclass_that_changes_its_level_is_not_fused() -> None:
    """The fold op of a class describes that class's level: a subclass overriding ``level`` alone
    is composed with its own level."""
    from nsbcontrol.tasks.base import Level

    class Slowed(Barycenter):
        def level(self, p, t, w_below, damping=None):  # type: ignore[no-untyped-def]
            lvl = super().level(p, t, w_below, damping)
            return Level(self, 0.5 * lvl.output, lambda: lvl.details)

    p = np.array([[0.0, 0.0], [1.0, 0.0]])
    plain = nsb_velocity([Barycenter((1.0, 1.0))], p)
    np.testing.assert_allclose(nsb_velocity([Slowed((1.0, 1.0))], p), 0.5 * plain)


def test_a_report_read_later_is_of_the_positions_it_was_composed_at() -> None:
    """compose() defers the report's velocities and contributions; moving the caller's array on
    in place must not change them."""
    rng = np.random.default_rng(9)
    stack, p = random_case(rng, n=6)
    eager = compose(stack, p.copy())
    expected = [(lv.velocity.copy(), lv.contribution.copy(), lv.rank) for lv in eager.levels]
    lazy = compose(stack, p)
    p += 0.3                          # the caller moves on before reading the report
    for lv, (vel, con, rank) in zip(lazy.levels, expected, strict=True):
        np.testing.assert_array_equal(lv.velocity, vel)
        np.testing.assert_array_equal(lv.contribution, con)
        assert lv.rank == rank


def test_repeated_calls_reuse_checks_and_ops_but_never_skip_a_change() -> None:
    """The hot path keeps the last checked stack and each task's constant fold op: the same stack
    and team size skip the checks, while a new team size, a moving target or damping recompute."""
    from nsbcontrol.errors import ArgumentError

    p = np.array([[0.2, 0.3], [0.5, 0.35], [0.8, 0.3], [1.1, 0.4], [1.3, 0.5]])
    stack = [ObstacleAvoidance([Point((0.5, 1.0))], safety_distance=0.16, gain=0.5, avoid_robots=True),
             Barycenter((0.8, 1.5), 1.0), RigidFormation(formations.line(5, 0.3), 1.0)]
    first = nsb_velocity(stack, p)
    np.testing.assert_array_equal(nsb_velocity(stack, p), first)
    with pytest.raises(ArgumentError, match="5 robots"):
        nsb_velocity(stack, p[:4])               # same tasks, another team size: checked again
    damped = nsb_velocity(stack, p, damping=0.3)
    assert not np.allclose(damped, first)
    np.testing.assert_allclose(damped, nsb_velocity(stack, p, damping=0.3, path="dense"), atol=1e-10)
    np.testing.assert_array_equal(nsb_velocity(stack, p), first)        # undamped again: the same
    moving = [stack[0], Barycenter(lambda t: [0.8 + t, 1.5], 1.0), stack[2]]
    assert not np.allclose(nsb_velocity(moving, p, t=1.0), nsb_velocity(moving, p, t=0.0))


def _layouts(rng: np.random.Generator) -> list[tuple[str, np.ndarray, float]]:
    """Teams that stress the fold's cell grid: crowded, spread past the dense grid, robots
    coincident or exactly d apart, a crowd in one cell, and a span of 2^24 cells and more."""
    d = 0.16
    crowd = rng.uniform(0, 3, (300, 2))
    crowd[7] = crowd[3]                              # coincident
    crowd[9] = crowd[8] + [d, 0.0]                   # exactly d apart: not a candidate
    crowd[11] = crowd[10] + [np.nextafter(d, 0.0), 0.0]      # just inside
    spread = rng.uniform(-1e4, 1e4, (400, 2))
    spread[:40] = rng.uniform(0, 0.4, (40, 2))        # a cluster in a team too spread for the dense grid
    heap = np.vstack([rng.uniform(0, 0.02, (60, 2)), rng.uniform(0, 2, (100, 2))])   # 60 in a cell
    wide = rng.uniform(0, 1.0, (80, 2))
    wide[0] = [-9e8, 5e8]                              # 1e9 m across, cells of d capped at 2^24
    # teams of several chunks (a pair across a chunk's start is measured from the later chunk),
    # on the dense grid and on the searched keys of one too spread for it
    chunked = rng.uniform(0, 0.25 * np.sqrt(3000), (3000, 2))
    chunked_spread = rng.uniform(-1e4, 1e4, (3000, 2))
    chunked_spread[:2000] = rng.uniform(0, 10.0, (2000, 2))
    return [("crowd", crowd, d), ("spread", spread, d), ("heap", heap, d), ("wide", wide, d),
            ("tiny d", rng.uniform(0, 1, (50, 2)), 1e-9), ("chunks", chunked, d),
            ("chunks spread", chunked_spread, d)]


@pytest.mark.parametrize("threads", [False, True])
def test_the_folds_own_grid_equals_the_listed_neighbours_bit_for_bit(
        threads: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The fold reads robot neighbours off its own cell grid; the level-by-level path nests the
    candidates of the neighbour lists (or of every pair). On the layouts that stress the grid the
    obstacle level gives the same bits, from w = 0 and on top of the lower levels, and so does
    the control step of nsb_velocity."""
    import importlib

    import nsbcontrol._kernels as kernels
    from nsbcontrol.compose import _packed, fold_args

    compose_mod = importlib.import_module("nsbcontrol.compose")
    if threads:
        monkeypatch.setattr(kernels, "PARALLEL_MIN", 0)
    rng = np.random.default_rng(31)
    for name, p, d in _layouts(rng):
        n = len(p)
        oa = ObstacleAvoidance([Segment((0.2, 0.2), (1.0, 1.5)), Point((0.5, 0.1))], safety_distance=d,
                               gain=0.7, avoid_robots=True)
        stack = [oa, Barycenter((0.5, 0.5), 1.0), RigidFormation(formations.polygon(n, radius=1.0), 1.0)]
        for levels in (stack[:1], stack):
            top, args = fold_args(levels, p, 0.0, None)
            assert top == 0 and args is not None
            w = kernels.fold(p, *_packed(args))
            below = kernels.fold(p, *_packed(fold_args(levels[1:], p, 0.0, None)[1])) \
                if len(levels) > 1 else np.zeros((n, 2))
            ptr, idx = kernels.neighbours(p, d)
            pk = oa._packed
            ints, _, listed = kernels.avoid(p, below, d, oa.lambda_o, 0.7, True, pk.shapes, pk.params,
                                            pk.edges, True, ptr, idx, False)
            _, _, every = kernels.avoid(p, below, d, oa.lambda_o, 0.7, True, pk.shapes, pk.params,
                                        pk.edges, True, ptr, idx, True) if n <= 400 else (0, 0, listed)
            assert (ints[:, 1] == 1).sum() > 0 or name in ("wide", "tiny d"), name
            np.testing.assert_array_equal(w, listed, err_msg=name)
            np.testing.assert_array_equal(w, every, err_msg=name)
        # the control step (on threads: the threaded fold's compiled entry) gives the same bits
        for _ in range(3):
            np.testing.assert_array_equal(nsb_velocity(stack, p), w, err_msg=name)
        assert compose_mod._HOT[0] is compose_mod._CHECKED[0], f"{name}: the control step was not taken"


def test_the_control_step_equals_the_checked_path() -> None:
    """A repeated nsb_velocity call (same stack, same team size) takes one compiled dispatch with
    no Python checks; it gives what compose() gives level by level, for teams of 1 to 300 robots
    (all pairs and the grid), moving targets and turning formations; and a call it does not
    cover (another team size, damping, a list of lists) takes the checked path."""
    import importlib

    compose_mod = importlib.import_module("nsbcontrol.compose")
    rng = np.random.default_rng(32)
    hot = 0
    for k in range(40):
        n = int(rng.choice([1, 5, 31, 32, 120, 300]))
        stack, p = random_case(rng, n=n)
        if k % 4 == 1:
            stack[1] = Barycenter(lambda t: np.array([np.cos(t), 0.5 * t]), gain=1.0,
                                  target_rate=lambda t: np.array([-np.sin(t), 0.5]))
        if k % 4 == 2 and n > 1:
            stack[2] = RigidFormation(formations.polygon(n, radius=0.3), gain=0.8, rotation_rate=0.4)
        t = float(rng.uniform(0, 5))
        first = nsb_velocity(stack, p, t)
        step = compose_mod._control_step(stack, p, t)
        expected = compose(stack, p, t).velocity
        if step is not None:
            hot += 1
            np.testing.assert_array_equal(step, first)
            np.testing.assert_array_equal(nsb_velocity(stack, p, t), first)
        np.testing.assert_allclose(first, expected, atol=1e-12, rtol=0)
        assert compose_mod._control_step(stack, p.tolist(), t) is None
        assert compose_mod._control_step(stack, p.astype(np.float32), t) is None
        assert compose_mod._control_step(stack, np.asfortranarray(np.vstack([p, p])), t) is None
        np.testing.assert_allclose(nsb_velocity(stack, p.tolist(), t), expected, atol=1e-12, rtol=0)
        # float64 in a descriptor of its own (metadata): equal, not the same object; composed alike
        tagged = p.view(np.dtype(np.float64, metadata={"unit": "m"}))
        assert tagged.dtype == np.float64 and compose_mod._control_step(stack, tagged, t) is None
        np.testing.assert_allclose(nsb_velocity(stack, tagged, t), expected, atol=1e-12, rtol=0)
    assert hot >= 25, "the compact random stacks must take the control step"


def test_a_stack_changed_in_place_is_checked_and_composed_anew() -> None:
    """The control step knows the last stack by the identity of its tasks: the same list with a
    task replaced, the tasks reordered, one added or removed composes the list as it now is."""
    import importlib

    compose_mod = importlib.import_module("nsbcontrol.compose")
    p = np.random.default_rng(12).uniform(0.0, 0.6, (9, 2))
    stack: list[Task] = [
        ObstacleAvoidance([Segment([0.0, 0.3], [0.6, 0.3])], safety_distance=0.2, gain=1.0,
                          avoid_robots=True),
        Barycenter([1.0, 1.0], gain=0.5),
        RigidFormation(formations.polygon(9, radius=0.3), gain=1.0)]
    nsb_velocity(stack, p)
    np.testing.assert_allclose(nsb_velocity(stack, p), compose(stack, p, path="dense").velocity,
                               atol=1e-12, rtol=0)
    assert compose_mod._HOT[0] is compose_mod._CHECKED[0], "the stack must take the control step"
    changes = [
        lambda s: s.__setitem__(1, Barycenter([2.0, -1.0], gain=0.7)),
        lambda s: s.__setitem__(2, RigidFormation(formations.polygon(9, radius=0.5), gain=1.3)),
        lambda s: s.reverse(),
        lambda s: s.pop(0),
        lambda s: s.insert(0, ObstacleAvoidance([Point([0.1, 0.1])], safety_distance=0.3, gain=1.0)),
        lambda s: s.append(Barycenter([0.0, 0.0], gain=0.2)),
    ]
    for change in changes:
        before = nsb_velocity(stack, p)
        change(stack)
        got = nsb_velocity(stack, p)
        assert not np.array_equal(got, before)
        np.testing.assert_allclose(got, compose(stack, p, path="dense").velocity, atol=1e-12, rtol=0)
        assert compose_mod._CHECKED[0] == tuple(stack)


def test_the_stack_matcher_tests_identity_in_order() -> None:
    """:func:`_matcher` (written out for short stacks) answers as an identity test in order does,
    for stacks of 0 to 6 objects against sequences of every length, with equal objects that are
    not the same ones."""
    import importlib

    compose_mod = importlib.import_module("nsbcontrol.compose")
    rng = np.random.default_rng(5)
    pool = [object() for _ in range(4)] + [np.float64(1.0), np.float64(1.0)]
    for _ in range(400):
        ys = tuple(pool[k] for k in rng.integers(0, len(pool), int(rng.integers(0, 7))))
        xs = list(ys) if rng.random() < 0.4 else [pool[k] for k in rng.integers(0, len(pool),
                                                                           int(rng.integers(0, 7)))]
        expected = len(xs) == len(ys) and all(x is y for x, y in zip(xs, ys, strict=False))
        assert compose_mod._matcher(ys)(xs) is expected
        assert compose_mod._matcher(ys)(tuple(xs)) is expected


def _odd_layouts(p: np.ndarray) -> dict[str, np.ndarray]:
    """``p`` with the same values in the layouts and flags numba types apart from a plain array."""
    read_only = p.copy()
    read_only.flags.writeable = False
    raw = np.zeros(p.nbytes + 1, np.uint8)
    unaligned = np.ndarray(p.shape, np.float64, raw, offset=1)
    unaligned[...] = p
    return {"read-only": read_only, "Fortran order": np.asfortranarray(p),
            "strided": np.repeat(p, 2, axis=0)[::2], "unaligned": unaligned,
            "big-endian": p.astype(">f8")}


def test_positions_in_any_layout_take_the_kernels_compiled_for_plain_arrays() -> None:
    """numba compiles a kernel again for every layout or flag of an array it has not met: a
    read-only or Fortran-ordered positions array (``xy.T`` of a (2, n) one) stalled the first
    call for about 40 s and left another entry in the cache. The library's entry points make
    such arrays plain at the edge: the same velocities, distances and candidates, and not one
    kernel gains a specialization."""
    from numba.core.dispatcher import Dispatcher

    from nsbcontrol import _kernels
    from nsbcontrol.obstacles import ObstacleField
    from nsbcontrol.sim.batched import kernels as _batch

    def specializations() -> dict[str, int]:
        return {f"{mod.__name__}.{name}": len(obj.signatures) for mod in (_kernels, _batch)
                for name, obj in vars(mod).items() if isinstance(obj, Dispatcher)}

    rng = np.random.default_rng(41)
    for n in (6, 80):       # all pairs and the cell grid
        stack, p = random_case(rng, n=n)
        avoid = ObstacleAvoidance([Point([0.3, 0.2]), Segment([0.0, 0.5], [0.6, 0.5])],
                                  safety_distance=0.2, gain=1.0, avoid_robots=True)
        stack[0] = avoid
        field = ObstacleField(avoid.obstacles)

        def outputs(q: np.ndarray, stack: list[Task] = stack, avoid: ObstacleAvoidance = avoid,
                    field: ObstacleField = field) -> list[np.ndarray]:
            c = avoid.candidates(q)
            return [nsb_velocity(stack, q), nsb_velocity(stack, q), compose(stack, q).velocity,
                    field.distances(q), *field.distances_normals(q), c.ints, c.floats]

        plain = outputs(p)
        before = specializations()
        for layout, q in _odd_layouts(p).items():
            np.testing.assert_array_equal(q, p)
            for got, want in zip(outputs(q), plain, strict=True):
                np.testing.assert_array_equal(got, want, err_msg=layout)
            assert specializations() == before, f"{layout} positions compiled a kernel again"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 2e9])
def test_the_control_step_reports_a_bad_position_as_the_checked_path_does(bad: float) -> None:
    """The control step checks nothing in Python: a NaN, an infinity or a coordinate beyond
    POSITION_LIMIT found by its kernel sends the call to the checked path, which names it."""
    from nsbcontrol._validate import POSITION_LIMIT
    from nsbcontrol.errors import ArgumentError

    rng = np.random.default_rng(33)
    for n in (5, 200):
        stack, p = random_case(rng, n=n)
        nsb_velocity(stack, p)
        q = p.copy()
        q[n - 2, 1] = bad
        expected = "finite values" if not np.isfinite(bad) else f"coordinates within ±{POSITION_LIMIT:g} m"
        with pytest.raises(ArgumentError, match=re.escape(f"positions: expected {expected}") +
                           rf".*index \({n - 2}, 1\)"):
            nsb_velocity(stack, q)
        q[n - 2, 1] = POSITION_LIMIT                 # at the limit: composed
        assert np.isfinite(nsb_velocity(stack, q)).all()


def test_an_op_is_fixed_only_if_the_task_gives_it_at_every_time() -> None:
    """The control step keeps a stack's fold arguments when every op says it is fixed: those
    ops are the same object at any time and positions of the team's size; a moving target, a
    turning shape or damping give ops that are not fixed. A stack reordered is checked anew."""
    rng = np.random.default_rng(34)
    p, q = rng.uniform(0, 2, (40, 2)), rng.uniform(0, 2, (40, 2))
    fixed = [ObstacleAvoidance([Point((0.5, 1.0))], safety_distance=0.16, avoid_robots=True),
             Barycenter((0.8, 1.5), 1.0), RigidFormation(formations.line(40, 0.3), 1.0)]
    for task in fixed:
        op = task.fold_op(p, 0.0)
        assert op is not None and op.fixed and task.fold_op(q, 7.3) is op
        damped = task.fold_op(p, 0.0, Damping(0.2))
        assert damped is not None and not damped.fixed
    moving = [Barycenter(lambda t: [0.8 + t, 1.5], 1.0),
              RigidFormation(formations.line(40, 0.3), 1.0, rotation_rate=0.3)]
    for task in moving:
        op = task.fold_op(p, 1.0)
        assert op is not None and not op.fixed
    first = nsb_velocity(fixed, p)
    np.testing.assert_array_equal(nsb_velocity(fixed, p), first)
    swapped = [fixed[2], fixed[0], fixed[1]]       # the formation above the obstacles
    np.testing.assert_allclose(nsb_velocity(swapped, p), compose(swapped, p).velocity, atol=1e-12, rtol=0)
    np.testing.assert_allclose(nsb_velocity(swapped, p), compose(swapped, p).velocity, atol=1e-12, rtol=0)
    assert not np.allclose(nsb_velocity(swapped, p), first)


def test_on_disk_tells_a_kernel_in_numbas_cache_from_one_never_compiled(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What lets `nsb study` skip loading the kernels in its own process: a cached kernel is on disk
    once called (for this source: a changed file makes it stale), not before; a plain function never."""
    import importlib

    import nsbcontrol._kernels as kernels

    source = "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return {} * x\n"
    (tmp_path / "cached_twice.py").write_text(source.format(2))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("cached_twice")
    monkeypatch.setitem(sys.modules, "cached_twice", module)       # gone again after the test
    assert not kernels.on_disk(module.twice)
    assert module.twice(3.0) == 6.0
    assert kernels.on_disk(module.twice)
    assert not kernels.on_disk(module.twice, lambda x: x)
    (tmp_path / "cached_twice.py").write_text(source.format(30))       # another size: another stamp
    fresh = importlib.reload(module)
    assert not kernels.on_disk(fresh.twice)
